"""The per-light predicted error (prediction.predicted_error) on hand-made AOVs, without Blender."""

from __future__ import annotations

import numpy as np
import pytest
from phong_approx.core import models
from phong_pipeline.compare import prediction
from phong_pipeline.workers import aov_files


def _aovs():
    rng = np.random.default_rng(0)
    h, w = 6, 7
    t = rng.uniform(-0.3, 1.0, (2, h, w))
    n = rng.choice([0.5, 1.0, 20.0, 300.0], (h, w))
    x = models.x_of(t, n)
    k = rng.uniform(0, 1, (2, h, w, 3))
    k[1, :2] = 0  # light 1 behind the surface there
    return {"x": x.astype(np.float32), "t": t.astype(np.float32), "K": k.astype(np.float32),
            "n": n.astype(np.float32)}


@pytest.mark.parametrize("method", list(models.METHODS))
def test_predicted_error_is_the_sum_over_lights(method):
    a = _aovs()
    t, n, k = (a[key].astype(np.float64) for key in ("t", "n", "K"))
    want = np.abs(sum(k[i] * (models.evaluate(method, t[i], n) - models.evaluate("exact", t[i], n))[..., None]
                      for i in range(2)))
    got = prediction.predicted_error(method, a)
    # 2^x with x rounded to float32 (the AOV) against max(t, 0)^n: equal to ~1e-8
    assert got["predicted_mean_abs"] == pytest.approx(float(want.mean()), rel=1e-4, abs=1e-7)
    assert got["predicted_max_abs"] == pytest.approx(float(want.max()), rel=1e-4, abs=1e-6)
    assert "2 lights" in got["predicted_basis"]
    if method == "exact":
        assert got["predicted_max_abs"] < 1e-6
    else:  # every approximation is visibly off (cubic-pow4, the most accurate, by ~8e-5; exact ~1e-8)
        assert got["predicted_mean_abs"] > 1e-5
    # the Blender pass it predicts: Σ K·S
    spec = sum(k[i] * models.evaluate(method, t[i], n)[..., None] for i in range(2))
    assert prediction.predicted_error(method, a, spec)["predicted_vs_blender_max_abs"] < 1e-6


def test_no_light_predicts_nothing():
    a = _aovs()
    a = {"x": a["x"][:0], "t": a["t"][:0], "K": a["K"][:0], "n": a["n"]}
    got = prediction.predicted_error("schlick", a)
    assert got["predicted_mean_abs"] == 0.0 and "0 lights" in got["predicted_basis"]


def test_prediction_record_from_files(tmp_path):
    a = _aovs()
    L = a["x"].shape[0]
    aov_files.write_channels(tmp_path / "x.exr", [f"x.{i}" for i in range(L)], list(a["x"]))
    aov_files.write_channels(tmp_path / "t.exr", [f"t.{i}" for i in range(L)], list(a["t"]))
    aov_files.write_channels(tmp_path / "K.exr", [f"K.{i}.{c}" for i in range(L) for c in "RGB"],
                             [a["K"][i][..., j] for i in range(L) for j in range(3)])
    aov_files.write_channels(tmp_path / "n.exr", ["n"], [a["n"]])
    back = aov_files.read_light_aovs(tmp_path)
    for key in a:
        assert np.array_equal(back[key], a[key]), key
    t, n, k = (a[key].astype(np.float64) for key in ("t", "n", "K"))
    for m in ("exact", "schlick"):
        spec = sum(k[i] * models.evaluate(m, t[i], n)[..., None] for i in range(L)).astype(np.float32)
        aov_files.write_channels(tmp_path / m / "specular.exr", list("RGB"), [spec[..., c] for c in range(3)])
    rec = prediction.prediction_record("schlick", tmp_path, tmp_path / "schlick", tmp_path / "exact")
    assert rec["predicted_mean_abs"] == pytest.approx(rec["blender_vs_exact_mean_abs"], rel=1e-4)
    assert sorted(rec["predicted_by_n"]["n"]) == sorted({float(v) for v in np.unique(a["n"])})
    assert sum(rec["predicted_by_n"]["count"]) == a["n"].size
    (tmp_path / "t.exr").unlink()
    with pytest.raises(OSError, match="t.exr"):
        aov_files.read_light_aovs(tmp_path)
