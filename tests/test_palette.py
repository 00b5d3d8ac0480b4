"""The one error palette (addon/core/palette.py): the add-on's ramp, its Compare image, the report's heatmaps.

The Blender side (the material's ColorRamp rendered in Cycles, the Compare error image) is checked
against :func:`palette.ramp` in tests/test_addon_blender.py and tests/test_addon_compare.py; here the
palette itself and the pipeline's heatmaps, which must be the same ramp as Blender displays it.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import colormaps
from phong_approx.core import palette
from phong_pipeline.compare import metrics


def test_the_palette_is_inferno_black_to_pale_yellow():
    v = np.linspace(0, 1, 256)
    shown = palette.linear_to_srgb(palette.ramp(v))
    want = colormaps["inferno"](v)[:, :3]
    assert np.abs(shown - want).max() < 5 / 255  # 32 stops, interpolated in linear light as Blender does
    assert palette.colour(0.0) == (0.0, 0.0, 0.0, 1.0)  # no error: black, like the background
    assert palette.colour(7.0) == palette.colour(1.0) == pytest.approx((*palette.STOPS[-1][1][:3], 1.0))
    assert len(palette.STOPS) <= 32  # Blender's ColorRamp holds at most 32 elements
    grey = shown @ np.array([0.2126, 0.7152, 0.0722])
    assert np.all(np.diff(grey) > 0)  # monotone in lightness: readable in grey


def test_the_rainbow_ramp_it_replaces_is_not_it():
    """Positive control: the add-on's old black-blue-cyan-green-yellow-red ramp fails the check above."""
    pos = np.linspace(0, 1, 6)
    cols = np.array([[0, 0, 0], [0, 0, 1], [0, 1, 1], [0, 1, 0], [1, 1, 0], [1, 0, 0]], float)
    v = np.linspace(0, 1, 256)
    old = np.stack([np.interp(v, pos, cols[:, k]) for k in range(3)], -1)
    assert np.abs(old - colormaps["inferno"](v)[:, :3]).max() > 0.5
    assert not np.all(np.diff(old @ np.array([0.2126, 0.7152, 0.0722])) > 0)


def test_report_heatmaps_are_the_addons_ramp_as_displayed(tmp_path):
    """A heatmap PNG read back = Blender's ColorRamp value for the same error, sRGB-encoded (8 bits)."""
    err = np.linspace(0, 0.2, 64 * 8, dtype=np.float32).reshape(8, 64)
    for gain in metrics.HEATMAP_GAINS:
        p = metrics.write_colour_map(tmp_path / f"h{gain}.png", err * gain)
        png = metrics.read_image(p)[..., :3]
        want = palette.linear_to_srgb(palette.ramp(err * gain))
        # the PNG's 256 entries quantise v to 1/255 and the colour to 8 bits
        assert np.abs(png - want).max() <= 3 / 255, gain
    assert np.array_equal(metrics.false_colour(np.array([0.0, 1.0])), palette.lut8()[[0, 255]])
    assert palette.value_at_top(10) == pytest.approx(0.1) and palette.value_at_top(0) == float("inf")
    assert palette.legend(1000) == "|error| × 1000: black = 0, pale yellow ≥ 0.001"


def test_flip_maps_keep_flips_own_colour_map():
    assert metrics.FLIP_PALETTE == "magma" and not np.array_equal(metrics.colour_lut("magma"), palette.lut8())
