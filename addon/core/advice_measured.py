"""Choose Methods measured in the scene: each material's error split out of per-method renders (no bpy).

The extension's "Choose Methods for This Scene", when Measured is on, renders the scene's camera view
once per method in Cycles (the specular term alone, ambient and diffuse set to 0 in a copy of the
file) plus once with every material painted its id (:func:`phong_approx.core.contract.material_id`).
This module turns those images into the advice:

* :func:`split_errors` gives for each material its pixel count and, per method, the largest
  |method − exact| over its pixels (the largest channel; the unit is the linear value of the
  specular pass, as ``phong-approx advise`` measures it);
* :func:`measured_rows` is :func:`phong_approx.core.advice.material_rows` with those errors in place
  of the model's: a material with fewer than ``min_pixels`` pixels in the view gets no choice and
  the reason (it cannot be judged there).

POV-Ray does not take part: the baseline (exact against POV-Ray) is not checked per material here;
Compare with POV-Ray does that for the whole view.
"""

from __future__ import annotations

import numpy as np

from . import advice

MIN_PIXELS = 16


class TooSmall(ValueError):
    """A material with too few pixels in the view to judge; the message says how many."""


def split_errors(ids: np.ndarray, renders: dict[str, np.ndarray], material_ids: dict[str, int]) -> dict:
    """{material: {"pixels": k, "errors": {method: max abs}}}.

    ``ids``: (H, W) or (H, W, C) of the id render (channel 0; values are whole numbers, 0 the
    background); ``renders``: {method: (H, W, ≥3) specular render}, which must hold ``exact``;
    ``material_ids``: {material name: its id}. A material without pixels has ``errors`` {}."""
    if "exact" not in renders:
        raise ValueError("the renders must hold exact")
    ids = np.asarray(ids)
    ids = np.rint(ids[..., 0] if ids.ndim == 3 else ids).astype(np.int64)
    imgs = {m: np.asarray(img, dtype=np.float64)[..., :3] for m, img in renders.items()}
    for m, img in imgs.items():
        if img.shape[:2] != ids.shape:
            raise ValueError(f"render of {m} is {img.shape[:2]}, the id render {ids.shape}")
    diffs = {m: np.max(np.abs(img - imgs["exact"]), axis=-1) for m, img in imgs.items()}
    out = {}
    for name, mid in material_ids.items():
        mask = ids == int(mid)
        k = int(np.count_nonzero(mask))
        out[name] = {"pixels": k, "errors": {m: float(np.max(d[mask])) for m, d in diffs.items()} if k else {}}
    return out


def error_at_for(split: dict, name: str, min_pixels: int = MIN_PIXELS):
    """An ``error_at(method, n)`` for :func:`advice.material_rows`: the measured error of ``name``
    (n is the material's own, already in the renders); :class:`TooSmall` when it has too few pixels."""
    entry = split.get(name) or {"pixels": 0, "errors": {}}

    def error_at(method: str, _n: float) -> float:
        if entry["pixels"] < min_pixels:
            raise TooSmall(f"{entry['pixels']} pixel(s) in the view, too small to judge (fewer than {min_pixels})")
        if method not in entry["errors"]:
            raise ValueError(f"{method} was not rendered")
        return entry["errors"][method]

    return error_at


def measured_rows(materials, cost: dict[str, float], max_error: float, split: dict,
                  min_pixels: int = MIN_PIXELS) -> list[dict]:
    """:func:`advice.material_rows`' rows, each material by its measured errors (``split``), each
    row also with ``pixels``; a material too small to judge keeps its method with the reason."""
    rows = []
    for name, n, current in materials:
        got = advice.material_rows([(name, n, current)], cost, max_error, error_at=error_at_for(split, name, min_pixels))
        for r in got:
            r["pixels"] = int((split.get(name) or {}).get("pixels", 0))
        rows += got
    return rows
