"""metrics.py on synthetic images whose answers are computed here independently."""

import math

import numpy as np
import pytest
from phong_approx.core import models
from phong_pipeline.compare import metrics, prediction

H, W = 32, 48


def _pair():
    ref = np.zeros((H, W, 3), np.float32)
    ref[:, :, 1] = 0.25
    test = ref.copy()
    # 5 pixels off by 0.2 in one channel, 3 off by 0.005 (under the fail threshold), one by 0.6 in two
    for i in range(5):
        test[3 + i, 10, 0] += 0.2
    for i in range(3):
        test[20, 5 + i, 2] += 0.005
    test[30, 40, 1] += 0.6
    test[30, 40, 2] += 0.6
    return ref, test


def test_compare_known_values():
    ref, test = _pair()
    m = metrics.compare(ref, test)
    n_values = H * W * 3
    total = 5 * 0.2 + 3 * 0.005 + 2 * 0.6
    sq = 5 * 0.2**2 + 3 * 0.005**2 + 2 * 0.6**2
    assert m["mean_abs"] == pytest.approx(total / n_values, rel=1e-4)
    assert m["rmse"] == pytest.approx(math.sqrt(sq / n_values), rel=1e-4)
    assert m["psnr"] == pytest.approx(20 * math.log10(1 / math.sqrt(sq / n_values)), rel=1e-4)
    assert m["max_abs"] == pytest.approx(0.6, rel=1e-5)
    assert (m["max_x"], m["max_y"]) == (40, 30)
    # 6 pixels have a channel off by more than 0.01; OpenImageIO's own count agrees
    assert m["fail_fraction"] == pytest.approx(6 / (H * W))
    assert m["n_fail"] == 6
    # OpenImageIO counts every pixel over the warn threshold, failing ones included: 5 + 3 + 1
    assert metrics.WARN_THRESHOLD < 0.005
    assert m["n_warn"] == 9
    assert metrics.compare(ref, test, warnthresh=0.1)["n_warn"] == 6  # the 0.2 and 0.6 pixels only
    # p99 over the per-pixel max error: 9 of 1536 pixels nonzero (< 1 %), so p99 is 0
    assert m["p99_abs"] == 0.0


def test_p99_when_many_pixels_err():
    ref = np.zeros((10, 10, 3), np.float32)
    test = ref.copy()
    test.reshape(-1, 3)[:, 0] = np.arange(100, dtype=np.float32) / 100.0  # errors 0.00 .. 0.99
    m = metrics.compare(ref, test)
    assert m["p99_abs"] == pytest.approx(np.percentile(np.arange(100) / 100.0, 99), abs=1e-6)
    assert m["fail_fraction"] == pytest.approx(98 / 100)  # 0.02 .. 0.99 exceed 0.01


def test_identical_images():
    ref, _ = _pair()
    m = metrics.compare(ref, ref)
    assert m["mean_abs"] == 0 and m["max_abs"] == 0 and m["fail_fraction"] == 0
    assert m["psnr"] is None  # infinite: no error at all
    f = metrics.flip(ref, ref, hdr=True)
    assert f["flip_mean"] == pytest.approx(0, abs=1e-7) and f["flip_median"] == pytest.approx(0, abs=1e-7)


def test_size_mismatch_is_an_error():
    with pytest.raises(ValueError, match="sizes differ"):
        metrics.compare(np.zeros((4, 5, 3)), np.zeros((5, 4, 3)))


def test_weighted_median():
    # weights = values: 1+1+1+1+10 = 14, half = 7; the cumulative sum passes 7 at the value 10
    assert metrics.weighted_median(np.array([1, 10, 1, 1, 1.0])) == 10
    assert metrics.weighted_median(np.array([3.0, 3.0, 3.0])) == 3
    assert metrics.weighted_median(np.zeros(5)) == 0


def test_flip_grows_with_the_error():
    rng = np.random.default_rng(1)
    ref = rng.uniform(0.1, 0.8, (H, W, 3)).astype(np.float32)
    small = ref + 0.01
    big = ref + 0.2
    for hdr in (True, False):
        a = metrics.flip(ref, small, hdr)
        b = metrics.flip(ref, big, hdr)
        assert 0 < a["flip_mean"] < b["flip_mean"] <= 1
        assert a["map"].shape == (H, W)
        assert b["flip_median"] >= b["flip_mean"] * 0.5


def test_srgb_transfer():
    v = metrics.linear_to_srgb(np.array([0.0, 0.002, 0.5, 1.0, 2.0]))
    assert v[1] == pytest.approx(0.002 * 12.92, rel=1e-5)
    assert v[2] == pytest.approx(1.055 * 0.5 ** (1 / 2.4) - 0.055, rel=1e-5)
    assert v[3] == pytest.approx(1.0) and v[4] == pytest.approx(1.0)


def test_srgb8_is_the_transfer_function_rounded_bit_for_bit(monkeypatch):
    """The previews' table look-up gives to_uint8(linear_to_srgb(x)) for every float: each code's
    first float and its neighbours, a sweep of a 13th of all floats in [0, 1.5], and the special
    values (negative, −0, NaN, ±inf, above 1)."""
    def ref(x):
        with np.errstate(invalid="ignore"):  # NaN's cast: the reference's own behaviour
            return metrics.to_uint8(metrics.linear_to_srgb(x))

    base, step = metrics.srgb8_tables()
    firsts = step[np.isfinite(step)].view(np.int32)
    near = (firsts[:, None] + np.arange(-3, 4)[None, :]).ravel().astype(np.int32).view(np.float32)
    sweep = np.arange(0, 0x3FC00000, 13, dtype=np.int64).astype(np.int32).view(np.float32)
    special = np.array([np.nan, -np.nan, np.inf, -np.inf, -0.0, -1.0, 2.0, 1e-45, 1.0, 0.0031308, 0.5], np.float32)
    assert len(firsts) > 200  # the code steps inside buckets are there
    for xs in (near, sweep, special):
        assert np.array_equal(metrics.srgb8(xs), ref(xs))
    assert metrics.srgb8(np.float32(1.0)) == 255 and metrics.srgb8(np.float32(0.0)) == 0
    # the control: a table whose steps sit one float late gets the codes' first floats wrong
    monkeypatch.setattr(metrics, "srgb8_tables", lambda: (base, np.nextafter(step, np.float32(np.inf))))
    assert not np.array_equal(metrics.srgb8(near), ref(near))


def test_heatmap_gain():
    ref = np.zeros((2, 2, 3), np.float32)
    test = ref.copy()
    test[0, 0] = 0.001
    test[1, 1] = 0.5
    lut = metrics.colour_lut()  # the error palette
    h1 = metrics.heatmap(ref, test, 1)
    h1000 = metrics.heatmap(ref, test, 1000)
    assert (h1[0, 1] == lut[0]).all()  # no error: the colour map's first entry
    assert (h1000[0, 0] == lut[255]).all()  # 0.001·1000 saturates
    assert (h1000[1, 1] == lut[255]).all()
    assert (h1[1, 1] == lut[128]).all()  # 0.5·1 → the middle


def test_exr_and_png_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    img = rng.uniform(0, 3, (H, W, 3)).astype(np.float32)
    p = metrics.write_exr(tmp_path / "a.exr", img)
    back = metrics.read_image(p)
    assert back.dtype == np.float32 and np.array_equal(back, img)  # float32 EXR is lossless
    metrics.write_preview(tmp_path / "a.png", img * 0.3)
    png = metrics.read_image(tmp_path / "a.png")
    expect = np.round(metrics.linear_to_srgb(img * 0.3) * 255) / 255
    assert np.abs(png - expect).max() <= 1 / 255 + 1e-6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.exr", "a.png"]  # no temp file left
    with pytest.raises(OSError, match="missing.exr"):
        metrics.read_image(tmp_path / "missing.exr")


def _scene(n):
    """A synthetic specular field: t over the frame, K a colour, spec_exact = K·t^n (eq. (1))."""
    t = np.linspace(1.0, 0.3, H * W).reshape(H, W)
    k = np.array([0.8, 0.5, 0.2])
    x = models.x_of(t, n)
    spec_exact = (k * (t**n)[:, :, None]).astype(np.float32)
    return t, k, x, spec_exact


def test_predicted_for_x_methods():
    n = 40.0
    t, k, x, spec_exact = _scene(n)
    for mid in ("paper-log", "paper-quadratic"):
        m = models.get(mid)
        assert prediction.x_only(m)
        pred = prediction.predicted_specular(m, x, spec_exact)
        want = k * models.evaluate(mid, t, n)[:, :, None]
        assert np.abs(pred - want).max() < 1e-5


def test_predicted_needs_n_for_other_methods():
    n = 25.0
    t, k, x, spec_exact = _scene(n)
    m = models.get("schlick")
    assert not prediction.x_only(m) and not prediction.x_only(models.get("exact"))
    assert prediction.predicted_specular(m, x, spec_exact) is None
    pred = prediction.predicted_specular(m, x, spec_exact, n=n)
    want = k * models.evaluate("schlick", t, n)[:, :, None]
    assert np.abs(pred - want).max() < 1e-5
    # the exact method predicts the exact pass itself
    same = prediction.predicted_specular(models.get("exact"), x, spec_exact, n=n)
    assert np.abs(same - spec_exact).max() < 1e-5


def test_error_by_x_bins():
    x = np.array([[-0.5, -0.5, -3.5, -20.0]])
    err = np.array([[1.0, 3.0, 5.0, 100.0]])
    b = prediction.error_by_x(x, err, lo=-4.0, bins=4)
    assert b["x"] == [-3.5, -2.5, -1.5, -0.5]
    assert b["mean_abs"][3] == 2.0 and b["mean_abs"][0] == 5.0 and b["mean_abs"][1] is None
    assert sum(b["count"]) == 3  # x = -20 is outside [-4, 0)


def test_hdr_exposures_match_flip_where_every_pixel_is_lit():
    import flip_evaluator

    rng = np.random.default_rng(3)
    ref = (rng.random((24, 32, 3)) * 4 + 0.01).astype(np.float32)
    _m, _e, auto = flip_evaluator.evaluate(ref, ref, "HDR", inputsRGB=False, applyMagma=False)
    ours = metrics.hdr_exposures(ref)
    assert ours["startExposure"] == pytest.approx(auto["startExposure"], abs=1e-4)
    assert ours["stopExposure"] == pytest.approx(auto["stopExposure"], abs=1e-4)
    assert ours["numExposures"] == auto["numExposures"]


def test_hdr_exposures_ignore_a_black_background():
    rng = np.random.default_rng(4)
    obj = (rng.random((8, 8, 3)) * 0.5 + 0.05).astype(np.float32)
    img = np.zeros((40, 40, 3), np.float32)
    img[:8, :8] = obj  # 4 % of the pixels lit: the whole image's median luminance is 0
    assert metrics.hdr_exposures(img) == pytest.approx(metrics.hdr_exposures(obj))
    assert metrics.hdr_exposures(img)["numExposures"] <= 4
    assert metrics.hdr_exposures(np.zeros((4, 4, 3), np.float32)) == {}


def test_flip_uses_the_lit_pixels_exposures():
    """metrics.flip passes hdr_exposures to FLIP: its result is FLIP's with those parameters, and on a
    black-background image that differs from FLIP's own choice (the positive control)."""
    import flip_evaluator

    rng = np.random.default_rng(5)
    ref = np.zeros((40, 40, 3), np.float32)
    ref[10:22, 12:26] = rng.uniform(0.05, 0.9, (12, 14, 3))
    test = ref * np.float32(1.03)
    test[0, 0] = 1e-6  # a whisper in the black background
    ours = metrics.flip(ref, test, hdr=True)
    params = metrics.hdr_exposures(ref)
    _m, want, _p = flip_evaluator.evaluate(ref, test, "HDR", inputsRGB=False, applyMagma=False,
                                           parameters=params)
    _m, auto, auto_p = flip_evaluator.evaluate(ref, test, "HDR", inputsRGB=False, applyMagma=False)
    assert ours["flip_mean"] == pytest.approx(float(want), rel=1e-6)
    assert auto_p["numExposures"] > params["numExposures"] + 5  # FLIP's own range: many more exposures
    assert abs(float(auto) - float(want)) > 0.05 * float(want)  # … and another answer


def test_metric_registry_is_what_records_ranking_summary_and_report_use():
    """core.compare_metrics.METRICS: each metric once; the pipeline's figures, the records' (CSV)
    columns, the ranking, the summary and the report's tables all follow it."""
    import io

    from phong_approx.core import compare_metrics as cm
    from phong_pipeline.client import report, results

    assert len(cm.NAMES) == len(set(cm.NAMES))
    ref, test = _pair()
    got = metrics.compare(ref, test)
    assert {m.name for m in cm.METRICS if m.fn} <= set(got) and not {m.name for m in cm.METRICS if m.flip} & set(got)
    fields = results.RECORD_FIELDS
    assert [f for f in fields if f in cm.BY_NAME] == list(cm.NAMES)  # every metric a column, in the registry's order
    assert results.csv_text([]).splitlines()[0].split(",")[4:4 + len(cm.NAMES)] == list(cm.NAMES)
    recs = [results.record("s", "m", p, **{k: 0.5 for k in cm.NAMES}, blender_s=1.0) for p in ("beauty", "specular")]
    recs[1]["max_abs"] = 0.75
    row = results.ranking(recs, ["m"])[0]
    assert {x.name for x in cm.RANKED} <= set(row) and row["max_abs"] == 0.75 and row["mean_abs"] == 0.5
    out = io.StringIO()
    res = results.build(recs, ["m"], [], [], {}, {}, {})
    results.print_summary(res, quiet=True, file=out)
    header = next(line for line in out.getvalue().splitlines() if " method " in line)
    assert all(x.label in header for x in cm.RANKED)
    assert report.TABLE_EXTRA and not set(report.TABLE_EXTRA) & set(cm.NAMES)
    # the CI gates (--fail-*, --thresholds keys) are the registry's gated metrics, each "lower is better"
    from phong_pipeline.client import gates

    assert list(gates.METRICS) == [m.name for m in cm.METRICS if m.gate]
    assert all(cm.BY_NAME[k].better == "lower" and g.label == cm.BY_NAME[k].label for k, g in gates.METRICS.items())
    assert all(g is cm.BY_NAME[k] for k, g in gates.METRICS.items())  # one Metric type: the registry's own
    assert {k: g.passes for k, g in gates.METRICS.items()} == {"mean_abs": None, "max_abs": None, "p99_abs": None,
                                                                "flip_mean": ("beauty",)}
    # direction: the worst of a "higher is better" metric is its smallest value
    psnr = cm.BY_NAME["psnr"]
    assert psnr.better == "higher" and results.worst_of([{"psnr": 30.0}, {"psnr": 20.0}], psnr) == 20.0
