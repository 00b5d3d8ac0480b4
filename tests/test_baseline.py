"""The baseline: Blender's `exact` method against POV-Ray on every built-in scene and on a user file.

Issue 4: mean absolute difference ≤ 1e-4 and fraction of pixels with any channel off by more than 0.01
≤ 0.002, on both passes (beauty, specular). Everything is rendered by tests/pipeline/baseline_suite.py
(real bpy/Cycles, real povray, real OpenImageIO), all Blender jobs in one batch.
"""

from __future__ import annotations

import pytest
from phong_pipeline.workers import scenes

from tests.pipeline import suite

MEAN_ABS_MAX = 1e-4
FAIL_FRACTION_MAX = 0.002
NAMES = [*scenes.SCENES, "user", "user-ortho"]  # user-ortho: the user file through an orthographic camera


@pytest.mark.parametrize("pass_name", ["beauty", "specular"])
@pytest.mark.parametrize("name", NAMES)
def test_baseline_holds(name, pass_name):
    _out, res = suite.baseline_results()
    sc = res["scenes"][name]
    pov, bl = sc["povray"][pass_name], sc["blender"]
    assert pov["ok"], pov["message"]
    assert bl["ok"], bl["message"]
    b = sc["baseline"][pass_name]
    print(f"{name} {pass_name}: mean_abs {b['mean_abs']:.3g} fail_fraction {b['fail_fraction']:.4g} "
          f"max_abs {b['max_abs']:.3g}")
    # the images show something (two black frames would agree trivially)
    assert b["ref_max"] > 0.05 and b["ref_mean"] > 1e-4
    assert b["test_max"] == pytest.approx(b["ref_max"], abs=0.01)
    assert b["mean_abs"] <= MEAN_ABS_MAX
    assert b["fail_fraction"] <= FAIL_FRACTION_MAX


def test_baseline_covers_the_frame_and_both_renderers():
    _out, res = suite.baseline_results()
    for name in NAMES:
        sc = res["scenes"][name]
        w, h = sc["size"]
        assert w == 160 and h == 90, (name, sc["size"])  # every scene and the user file are 16:9
        assert sc["baseline"]["beauty"]["shape"] == [h, w, 3]
        assert sc["baseline"]["specular"]["channels"] == ["R", "G", "B"]
        assert sc["x_channels"] == ["X"]


def test_user_file_needs_and_survives_rescaling():
    """Principled defaults (phong 1) under two lights exceed 1: the POV-Ray output is scaled and
    multiplied back; the baseline above holds on it, and values above 1 come through."""
    _out, res = suite.baseline_results()
    sc = res["scenes"]["user"]
    assert sc["povray"]["beauty"]["scale"] > 1.0
    assert sc["baseline"]["beauty"]["ref_max"] > 1.0
    assert any("'Blue'" in w for w in sc["warnings"])
