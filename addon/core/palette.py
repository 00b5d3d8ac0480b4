"""The one error palette: the add-on's heatmap preview, its Compare error image and the report's heatmaps.

Matplotlib's *inferno* (perceptually uniform, readable in grey and by colour-blind readers) sampled
at 32 evenly spaced stops, Blender's ColorRamp limit. The ramp interpolates linearly in linear light
between the stops, as a Blender ColorRamp does, so:

* the add-on's ColorRamp node holds :data:`STOPS` (scene-linear RGBA) and Blender's Standard view
  shows them as the sRGB values below;
* the Compare error image is :func:`ramp` of the scaled error (linear floats, shown the same way);
* the report's heatmaps are palette PNGs whose 256 entries are :func:`lut8` — the same ramp,
  sRGB-encoded, so a pixel reads back as what Blender displays (within 8-bit rounding).

A value v = error × gain maps to the ramp at min(v, 1): black is no error, the top (pale yellow,
:data:`TOP_NAME`) is an error of 1/gain or more (:func:`value_at_top`). Pure numpy; no bpy.
"""

from __future__ import annotations

import numpy as np

TOP_NAME = "pale yellow"
BOTTOM_NAME = "black"

# inferno at k/31, k = 0 … 31, as display (sRGB-encoded) values; the first made exactly black (inferno's
# is 0.0015, 0.0005, 0.0139) so that no error is no colour, as the renders' black background is
SRGB = (
    (0.0, 0.0, 0.0), (0.0140, 0.0112, 0.0719), (0.0423, 0.0281, 0.1411),
    (0.0820, 0.0433, 0.2153), (0.1358, 0.0469, 0.2998), (0.1904, 0.0393, 0.3614),
    (0.2450, 0.0371, 0.4000), (0.2972, 0.0475, 0.4205), (0.3540, 0.0669, 0.4309),
    (0.4039, 0.0856, 0.4332), (0.4537, 0.1038, 0.4305), (0.5035, 0.1216, 0.4234),
    (0.5596, 0.1413, 0.4101), (0.6093, 0.1595, 0.3936), (0.6585, 0.1790, 0.3727),
    (0.7065, 0.2007, 0.3478), (0.7584, 0.2291, 0.3153), (0.8019, 0.2587, 0.2831),
    (0.8420, 0.2929, 0.2486), (0.8780, 0.3321, 0.2123), (0.9130, 0.3816, 0.1698),
    (0.9387, 0.4301, 0.1304), (0.9591, 0.4820, 0.0895), (0.9742, 0.5368, 0.0484),
    (0.9846, 0.6011, 0.0236), (0.9879, 0.6603, 0.0517), (0.9856, 0.7208, 0.1122),
    (0.9775, 0.7823, 0.1859), (0.9625, 0.8515, 0.2855), (0.9487, 0.9105, 0.3953),
    (0.9517, 0.9606, 0.5242), (0.9884, 0.9984, 0.6449),
)


def srgb_to_linear(c):
    """IEC 61966-2-1's decoding (what Blender's Standard view transform undoes)."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c):
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)


# ((position, (r, g, b, a)), …) in scene-linear light: a Blender ColorRamp's elements
STOPS = tuple((k / (len(SRGB) - 1), (*(float(v) for v in srgb_to_linear(c)), 1.0)) for k, c in enumerate(SRGB))


def ramp(values) -> np.ndarray:
    """float32 linear RGB (…, 3) of ``values`` (error × gain; clipped to [0, 1], NaN as 0)."""
    v = np.nan_to_num(np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0), nan=0.0)
    pos = np.array([p for p, _c in STOPS])
    cols = np.array([c[:3] for _p, c in STOPS])
    return np.stack([np.interp(v, pos, cols[:, k]) for k in range(3)], axis=-1).astype(np.float32)


def colour(v: float) -> tuple:
    """One value's linear RGBA (the ColorRamp node's output for Fac = v)."""
    return (*(float(c) for c in ramp(v)), 1.0)


def lut8() -> np.ndarray:
    """(256, 3) uint8 sRGB: entry i is :func:`ramp` (i / 255) as displayed (the report's heatmaps)."""
    return (linear_to_srgb(ramp(np.arange(256) / 255.0)) * 255.0 + 0.5).astype(np.uint8)


def value_at_top(gain: float) -> float:
    """The error shown at the top of the ramp (and everything above it): 1 / gain (inf for gain 0)."""
    return 1.0 / gain if gain > 0 else float("inf")


def legend(gain: float) -> str:
    """One line stating the scale, e.g. "|error| × 10: black = 0, pale yellow ≥ 0.1"."""
    top = value_at_top(gain)
    return f"|error| × {gain:g}: {BOTTOM_NAME} = 0, {TOP_NAME} ≥ {top:.3g}"
