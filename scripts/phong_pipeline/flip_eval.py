"""NVIDIA FLIP (flip_evaluator) at its real cost: computed only where the two images differ.

Where the time went (measured on this 2-core machine, 1280×720 beauty pairs of the built-in
scenes, flip-evaluator 1.7): HDR-FLIP is one LDR-FLIP pass per exposure (2 to 4 exposures with our
lit-median range), each ~1.3–1.6 s of CPU for the whole frame, and the beauty comparison adds
LDR-FLIP on the sRGB pair: 3 to 5 full-frame passes per comparison. Conversions (sRGB, the
weighted median, the map's PNG) are ~0.3 s together; FLIP's OpenMP threads save no CPU here and
cost ~15–20 ms per call to start on a busy machine.

What is cheaper without changing a value: FLIP's error at a pixel depends only on the two images
within FLIP's filter radius R of it (R = 10 px at FLIP's default 67 pixels per degree: the
spatial filter's ⌈3·√(0.04 / 2π²)·ppd⌉ = 10, the feature filter's ⌈3·½·0.082·ppd⌉ = 9), and is 0
where the two agree on that whole neighbourhood (identical filtered values give colour and
feature differences of exactly 0). Our scenes have a black background that both renderers leave
at exactly 0, so FLIP is run on crops: the pixels within R of a differing pixel, grouped in bands
of rows, each crop extended by R more (so every pasted pixel sees its full neighbourhood, or the
true image border, which FLIP clamps as before); the rest of the map is 0. The exposure range is
always taken from the whole reference (:func:`phong_pipeline.metrics.hdr_exposures`), the mean is
summed in float32 in FLIP's own order (row by row), so the map and the mean are FLIP's bit for bit
(tests/test_flip_eval.py compares them with ``flip_evaluator.evaluate`` on whole frames).

What cannot be cheaper from outside FLIP: the passes over the lit pixels themselves (the
reference's half of each pass is redone per method; FLIP's API has no way to keep it). Hence the
choice :data:`CHOICES` (``--flip hdr,ldr|ldr|off``), parsed by :func:`parse_choice`.
"""

from __future__ import annotations

import ctypes
import glob
import math
import os

import numpy as np

# FLIP's default pixels per degree: 0.7 m from a 0.7 m wide, 3840-pixel display (FLIP.h, calculatePPD)
PPD = 0.7 * (3840.0 / 0.7) * (math.pi / 180.0)
BAND = 240  # rows per band: fewer, larger crops (each FLIP call has a fixed cost) against a tighter fit
CHOICES = {"hdr,ldr": ("hdr", "ldr"), "ldr": ("ldr",), "off": ()}
DEFAULT_CHOICE = "hdr,ldr"


def parse_choice(text: str) -> tuple:
    """``--flip`` value → the FLIP passes to compute ("hdr", "ldr"); ValueError naming the choices."""
    key = ",".join(p.strip().lower() for p in str(text).split(",") if p.strip())
    if key == "ldr,hdr":
        key = "hdr,ldr"
    if key not in CHOICES:
        raise ValueError(f"--flip {text!r}: choose one of {', '.join(CHOICES)}")
    return CHOICES[key]


def radius(ppd: float = PPD) -> int:
    """FLIP's filter radius in pixels: the larger of its spatial and feature filters' (FLIP.h)."""
    spatial = math.ceil(3.0 * math.sqrt(0.04 / (2.0 * math.pi**2)) * ppd)  # largest b of the CSF Gaussians
    feature = math.ceil(3.0 * 0.5 * 0.082 * ppd)  # 3σ, σ = ½·gw·ppd
    return max(spatial, feature)


_GOMP = None


def set_threads(n: int) -> bool:
    """Threads of FLIP's OpenMP loops in this thread (omp_set_num_threads of the libgomp the
    flip_evaluator wheel bundles); False when that library is not found. Values do not change."""
    global _GOMP
    if _GOMP is None:
        import flip_evaluator

        libs = os.path.join(os.path.dirname(flip_evaluator.__file__), os.pardir, "flip_evaluator.libs")
        found = sorted(glob.glob(os.path.join(libs, "libgomp*.so*")))
        _GOMP = ctypes.CDLL(found[0]) if found else False
    if not _GOMP:
        return False
    _GOMP.omp_set_num_threads(int(n))
    return True


def _dilate_rows(mask: np.ndarray, r: int) -> np.ndarray:
    """True within r rows of a True (axis 0), by cumulative sums."""
    c = np.concatenate([np.zeros((1,) + mask.shape[1:], np.int64), np.cumsum(mask, axis=0, dtype=np.int64)])
    idx = np.arange(mask.shape[0])
    return (c[np.minimum(idx + r + 1, mask.shape[0])] - c[np.maximum(idx - r, 0)]) > 0


def regions(diff: np.ndarray, r: int, band: int = BAND) -> list[tuple[int, int, int, int]]:
    """Rectangles (y0, y1, x0, x1) covering every pixel within r (a square) of a True of ``diff``:
    per band of rows, the runs of needed columns (runs closer than 2r + 1 merged)."""
    need = _dilate_rows(_dilate_rows(diff, r).T, r).T
    out = []
    for y0 in range(0, diff.shape[0], band):
        blk = need[y0:y0 + band]
        rows = np.flatnonzero(blk.any(axis=1))
        if rows.size == 0:
            continue
        cols = np.flatnonzero(blk.any(axis=0))
        cut = np.flatnonzero(np.diff(cols) > 2 * r + 1)
        for xa, xb in zip(np.r_[cols[0], cols[cut + 1]], np.r_[cols[cut], cols[-1]], strict=True):
            out.append((y0 + int(rows[0]), y0 + int(rows[-1]) + 1, int(xa), int(xb) + 1))
    return out


def mean(fmap: np.ndarray) -> float:
    """FLIP's mean: a float32 sum in row order divided by the pixel count (FLIP.h, evaluate)."""
    return float(np.cumsum(fmap.ravel(), dtype=np.float32)[-1] / np.float32(fmap.size)) if fmap.size else 0.0


def evaluate(ref: np.ndarray, test: np.ndarray, hdr: bool, parameters: dict | None = None,
             prepare=None, margin: int | None = None, rects=None) -> np.ndarray:
    """FLIP's error map (H, W) of a float32 RGB pair, computed on crops (module doc).

    ``ref``/``test``: what FLIP would be given (HDR: linear, ≥ 0; LDR: sRGB in [0, 1]), or, with
    ``prepare`` (a per-pixel function, e.g. the sRGB conversion), what ``prepare`` turns into that,
    applied to the crops only. ``parameters``: FLIP's (HDR: the exposures, which must come from the
    whole reference). ``margin``/``rects``: FLIP's radius and the crops, for the tests.
    """
    import flip_evaluator

    h, w = ref.shape[:2]
    r = radius() if margin is None else int(margin)
    if rects is None:
        rects = regions(np.any(ref != test, axis=2), r)
    fmap = np.zeros((h, w), np.float32)
    mode = "HDR" if hdr else "LDR"
    for y0, y1, x0, x1 in rects:
        ca, cb, cc, cd = max(y0 - r, 0), min(y1 + r, h), max(x0 - r, 0), min(x1 + r, w)
        a, b = ref[ca:cb, cc:cd], test[ca:cb, cc:cd]
        if prepare is not None:
            a, b = prepare(a), prepare(b)
        m, _mean, _p = flip_evaluator.evaluate(np.array(a, dtype=np.float32, order="C"),
                                               np.array(b, dtype=np.float32, order="C"), mode,
                                               inputsRGB=not hdr, applyMagma=False, parameters=dict(parameters or {}))
        fmap[y0:y1, x0:x1] = np.asarray(m, dtype=np.float32).reshape(cb - ca, cd - cc)[y0 - ca:y1 - ca, x0 - cc:x1 - cc]
    return fmap
