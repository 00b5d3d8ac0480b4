"""Lights in the plane of a visible surface: where N·L is rounding noise. Pure numpy.

A point light lying in a plane (four point lights inside a galaxy's disk; a lamp on a table top
modelled as a plane) lights that plane at N·L = 0 exactly, so each renderer's N·L there is its own
float rounding, a tiny number of either sign: the diffuse term is ~0 either way, but both gate the
highlight on N·L (POV-Ray skips a light with N·L below its epsilon, the comparison material's "lit"
likewise), so the phong term of those pixels is all or nothing, by rounding. Those pixels cannot
match and say nothing about the shading: like pixels whose object ids differ (:mod:`.coverage`),
they are left out of the shading figure.

* :func:`min_abs_nl` ``(normal, position, lights)`` → (H, W) min over the (sub-)lights of |N·L|,
  from Cycles' Normal and Position passes (world space, the pixel centre's hit) and the scene
  data's light records (``location``, or ``direction`` for a sun); 1 where no object is hit;
* :func:`in_plane` → the (light, object) pairs where a light lies in the plane of a visible surface:
  at least :data:`MIN_PIXELS` of the object's pixels, and :data:`MIN_SHARE` of them, have
  |N·L| < :data:`EPSILON` for that light (a curved surface's terminator crosses a pixel's centre
  that close only by chance: a few pixels of an object, not a share of it);
* :func:`warning` — the message naming both.

``EPSILON`` is far above the rounding (float32 positions and normals: |N·L| ~ 1e-6 on the plane)
and far below any lit pixel's N·L that matters (the band it removes along a sphere's terminator
is 1e-4 rad wide).
"""

from __future__ import annotations

import numpy as np

from .untrusted import display_name

EPSILON = 1e-4
MIN_PIXELS = 16
MIN_SHARE = 0.01


def light_vectors(lights) -> list:
    """``[(kind, vector)]``: ("point", position) or ("sun", unit direction towards it), per record."""
    out = []
    for li in lights:
        if li.get("location") is not None:
            out.append(("point", np.asarray(li["location"], dtype=np.float64)))
        elif li.get("direction") is not None:
            d = np.asarray(li["direction"], dtype=np.float64)
            out.append(("sun", d / max(np.linalg.norm(d), 1e-300)))
    return out


def abs_nl(normal, position, light) -> np.ndarray:
    """|N·L| (H, W) for one ``light_vectors`` entry."""
    n = np.asarray(normal, dtype=np.float64)
    kind, v = light
    if kind == "sun":
        return np.abs(n @ v)
    to = v - np.asarray(position, dtype=np.float64)
    dist = np.linalg.norm(to, axis=-1)
    return np.abs(np.einsum("hwc,hwc->hw", n, to)) / np.maximum(dist, 1e-300)


def min_abs_nl(normal, position, lights, hit=None) -> np.ndarray:
    """min over ``lights`` (scene data records) of |N·L| per pixel; 1 off the objects (``hit``
    False, default: where the normal is zero) and without lights."""
    n = np.asarray(normal, dtype=np.float64)
    hit = np.linalg.norm(n, axis=-1) > 0.5 if hit is None else np.asarray(hit, dtype=bool)
    out = np.ones(n.shape[:2])
    for lv in light_vectors(lights):
        out = np.minimum(out, abs_nl(n, position, lv))
    return np.where(hit, out, 1.0).astype(np.float32)


def in_plane(normal, position, ids, lights, names: dict) -> list:
    """``[{"light", "object", "pixels", "share"}]``: each (light, object) pair where the light lies in
    the plane of the object's visible surface (module doc). ``ids``: the object id per pixel (0:
    none); ``names``: {object id: name}."""
    ids = np.asarray(ids)
    hit = ids != 0
    per_obj = np.bincount(ids[hit].ravel().astype(np.int64)) if hit.any() else np.zeros(1, np.int64)
    out = []
    for li, lv in zip([li for li in lights if li.get("location") is not None or li.get("direction") is not None],
                      light_vectors(lights), strict=True):
        low = hit & (abs_nl(normal, position, lv) < EPSILON)
        if not low.any():
            continue
        got = np.bincount(ids[low].ravel().astype(np.int64), minlength=per_obj.size)
        for oid in np.nonzero(got >= MIN_PIXELS)[0]:
            share = float(got[oid] / max(per_obj[oid], 1))
            if share >= MIN_SHARE:
                pair = {"light": li.get("name", "?"), "object": names.get(int(oid), f"id {int(oid)}"),
                        "pixels": int(got[oid]), "share": share}
                if not any(p["light"] == pair["light"] and p["object"] == pair["object"] for p in out):
                    out.append(pair)  # an area light's sub-lights: once per light
    return out


def warning(pair: dict) -> str:
    return (f"light {display_name(pair['light'])} lies in the plane of object {display_name(pair['object'])}'s "
            f"surface: N·L there is rounding noise, which the renderers round differently; its "
            f"{pair['pixels']} pixels with |N·L| < {EPSILON:g} are left out of the shading figure")
