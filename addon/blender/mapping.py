"""Plain (bpy-free) mappings between Blender's material and light settings and POV-Ray's finish.

Kept apart from bpy so that they have plain unit tests and the exporter can share them.
"""

from __future__ import annotations

DEFAULT_AMBIENT = 0.1
DEFAULT_DIFFUSE = 0.6
DEFAULT_PHONG = 1.0

PHONG_SIZE_MIN = 1.0
PHONG_SIZE_MAX = 10000.0

PREVIEW_MODES = ("approximation", "exact", "heatmap")


def roughness_to_phong_size(roughness: float) -> float:
    """Principled roughness r → POV-Ray phong_size n.

    With α = r² (Blender's perceptual roughness squared), the Blinn-Phong exponent matching a
    GGX/Beckmann lobe is the classic n_B = 2/α² − 2 (Walter et al. 2007); Phong's exponent on
    R·L is about a quarter of it, because the angle between R and L is about twice the angle
    between N and H. Hence n = (2/r⁴ − 2)/4 = (1/r⁴ − 1)/2, clamped to [1, 10000].
    Examples: r = 0.5 (Blender's default) → 7.5; r = 0.3 → 61.2; r = 0.2 → 312; r ≤ 0.084 → 10000.
    """
    r = min(max(float(roughness), 0.0), 1.0)
    if r <= 0.0:
        return PHONG_SIZE_MAX
    n = (1.0 / r**4 - 1.0) / 2.0
    return min(max(n, PHONG_SIZE_MIN), PHONG_SIZE_MAX)


def phong_size_to_roughness(n: float) -> float:
    """Inverse of :func:`roughness_to_phong_size` on its unclamped range (n ≥ 1 → r ≤ 0.76)."""
    n = min(max(float(n), PHONG_SIZE_MIN), PHONG_SIZE_MAX)
    return (1.0 / (2.0 * n + 1.0)) ** 0.25


def preview_value(mode: str) -> float:
    """The material-level preview switch: 0 approximation, 1 exact, 2 heatmap."""
    try:
        return float(PREVIEW_MODES.index(mode))
    except ValueError:
        raise ValueError(f"unknown preview mode {mode!r}; known: {', '.join(PREVIEW_MODES)}") from None


def preview_mode(value: float) -> str:
    k = int(round(value))
    return PREVIEW_MODES[min(max(k, 0), len(PREVIEW_MODES) - 1)]
