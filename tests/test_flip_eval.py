"""FLIP on crops (phong_pipeline.compare.flip) gives flip_evaluator.evaluate's values on whole frames.

Real pairs: POV-Ray's beauty render against Blender's (the baseline suite's, every scene and the
user files), and the same with a method-like change of the highlights (test × 1.25 where the
reference is bright, which FLIP sees) and a change touching the image border.
"""

from __future__ import annotations

import flip_evaluator
import numpy as np
import pytest
from phong_pipeline.compare import flip as flip_eval
from phong_pipeline.compare import metrics
from phong_pipeline.workers import povray

from tests.pipeline import suite

TOL = 1e-6


def _pairs():
    out, res = suite.baseline_results()
    for name in res["scenes"]:
        ref = metrics.rgb(povray.load_image(out / name / "pov" / "beauty.png"))
        test = metrics.rgb(metrics.read_image(out / name / "blender" / "beauty.exr"))
        yield name, ref, test
        bright = np.max(ref, axis=2) > 0.3
        yield f"{name} (brighter highlights)", ref, np.where(bright[..., None], test * 1.25, test).astype(np.float32)


def _plain(ref, test, hdr):
    """flip_evaluator.evaluate called plainly on the whole frame, with our exposures."""
    if hdr:
        r, t = np.maximum(ref, 0), np.maximum(test, 0)
        params = metrics.hdr_exposures(r)
        fmap, mean, _ = flip_evaluator.evaluate(r.copy(), t.copy(), "HDR", inputsRGB=False, applyMagma=False,
                                                parameters=params)
    else:
        r, t = metrics.linear_to_srgb(ref), metrics.linear_to_srgb(test)
        fmap, mean, _ = flip_evaluator.evaluate(r, t, "LDR", inputsRGB=True, applyMagma=False)
    fmap = np.asarray(fmap, np.float32).reshape(ref.shape[:2])
    return fmap, float(mean), metrics.weighted_median(fmap)


@pytest.fixture(scope="module")
def pairs():
    return list(_pairs())


def test_cropped_flip_equals_plain_flip_on_every_scene(pairs):
    assert len(pairs) >= 16
    cropped_somewhere = False
    for name, ref, test in pairs:
        got = metrics.flip_pair(ref, test)
        for hdr, key, mkey in ((True, "flip", "map"), (False, "flip_ldr", "ldr_map")):
            fmap, mean, median = _plain(ref, test, hdr)
            assert abs(got[f"{key}_mean"] - mean) <= TOL, (name, key, got[f"{key}_mean"], mean)
            assert abs(got[f"{key}_median"] - median) <= TOL, (name, key)
            assert float(np.abs(got[mkey] - fmap).max()) <= TOL, (name, key)
            assert mean > 1e-6, name  # a real difference, not two black frames
        # the single-pass entry point the run uses gives the same
        one = metrics.flip(ref, test, hdr=True)
        assert abs(one["flip_mean"] - got["flip_mean"]) <= TOL
        rects = flip_eval.regions(np.any(ref != test, axis=2), flip_eval.radius())
        area = sum((y1 - y0) * (x1 - x0) for y0, y1, x0, x1 in rects)
        cropped_somewhere |= area < 0.8 * ref.shape[0] * ref.shape[1]
    assert cropped_somewhere  # the crops do leave pixels out on these scenes


def test_a_difference_at_the_border_and_several_crops():
    rng = np.random.default_rng(3)
    ref = np.zeros((300, 420, 3), np.float32)
    ref[0:40, 0:60] = rng.random((40, 60, 3)) * 2.0     # touching two borders
    ref[150:200, 300:420] = rng.random((50, 120, 3))    # touching the right border
    ref[260:280, 100:130] = 0.4                         # a flat patch: edges only
    test = ref * np.float32(1.1)
    test[270, 110] += 0.3
    rects = flip_eval.regions(np.any(ref != test, axis=2), flip_eval.radius(), band=100)
    assert len(rects) >= 3
    got = metrics.flip_pair(ref, test)
    for hdr, key in ((True, "flip"), (False, "flip_ldr")):
        fmap, mean, _median = _plain(ref, test, hdr)
        assert abs(got[f"{key}_mean"] - mean) <= TOL
        assert float(np.abs(got["map" if hdr else "ldr_map"] - fmap).max()) <= TOL


def test_positive_controls_margin_and_coverage(pairs):
    """The margin and the crops matter: smaller ones change the values."""
    name, ref, test = next(p for p in pairs if p[0].startswith("spheres (brighter"))
    params = metrics.hdr_exposures(ref)
    plain, _m, _md = _plain(ref, test, True)
    r = flip_eval.radius()
    assert r == 10  # FLIP 1.7 at 67 pixels per degree
    thin = flip_eval.evaluate(ref, test, True, params, margin=2)
    assert float(np.abs(thin - plain).max()) > 1e-3
    rects = flip_eval.regions(np.any(ref != test, axis=2), r)
    part = flip_eval.evaluate(ref, test, True, params, rects=rects[:-1])
    assert float(np.abs(part - plain).max()) > 1e-3


def test_flip_mean_is_flips_float32_sum():
    rng = np.random.default_rng(1)
    a = rng.random((200, 300, 3), np.float32)
    b = np.clip(a + rng.normal(0, 0.05, a.shape).astype(np.float32), 0, 1)
    fmap, mean, _ = flip_evaluator.evaluate(a, b, "LDR", inputsRGB=False, applyMagma=False)
    fmap = np.asarray(fmap, np.float32).reshape(200, 300)
    assert flip_eval.mean(fmap) == pytest.approx(float(mean), abs=0, rel=0)
    assert abs(float(np.mean(fmap, dtype=np.float64)) - float(mean)) > 0  # a float64 mean is not FLIP's


def test_flip_choice():
    assert flip_eval.parse_choice("hdr,ldr") == ("hdr", "ldr") == flip_eval.parse_choice("LDR, HDR")
    assert flip_eval.parse_choice("ldr") == ("ldr",)
    assert flip_eval.parse_choice("off") == ()
    with pytest.raises(ValueError, match="hdr,ldr, ldr, off"):
        flip_eval.parse_choice("hdr")
    rng = np.random.default_rng(2)
    a = rng.random((40, 50, 3), np.float32)
    got = metrics.flip_pair(a, a * 0.5, passes=("ldr",))
    assert got["flip_mean"] is None and got["map"] is None and got["flip_ldr_mean"] > 0
    assert all(v is None for v in metrics.flip_pair(a, a * 0.5, passes=()).values())


def test_weighted_median_ignores_zeros_as_before():
    v = np.array([0, 0, 0, 0.1, 0.2, 0.7, 0, 0.05])
    s = np.sort(v)
    old = float(s[min(int(np.searchsorted(np.cumsum(s), 0.5 * s.sum(), side="right")), s.size - 1)])
    assert metrics.weighted_median(v) == old == 0.7
    assert metrics.weighted_median(np.zeros(5)) == 0.0
