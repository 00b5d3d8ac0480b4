"""Compare with POV-Ray and the POV-Ray export, from the installed zip (bpy 5.0 and 4.2 LTS), against
the pipeline's own beauty record of the same user file (`phong-approx run --blend`).

The scenario (tests/blender/scenario_compare.py) runs in a child process per Blender version; the
pipeline runs once, on the file the 5.0 scenario made, at the same size and method.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from addon_helpers import ROOT, run_scenario
from phong_approx.core import compare_metrics, palette
from phong_pipeline.compare import metrics
from phong_pipeline.workers import povray

sys.path.insert(0, str(ROOT / "scripts"))
import build_addon  # noqa: E402

TIERS = {"blender"}  # every test here builds the zip with Blender's validator (tests/tiers.py)

VERSIONS = ["5.0", "4.2"]
METHOD = "refit-3"
SIZE = (64, 36)  # the file's 128×72 at 50 %
FIGURES = ("mean_abs", "max_abs", "p99_abs", "fail_fraction")


@pytest.fixture(scope="module")
def addon_zip(tmp_path_factory):
    return build_addon.build(tmp_path_factory.mktemp("dist"), validate=True)


_runs: dict = {}


def scenario(version, tmp_path_factory, addon_zip):
    if version not in _runs:
        out = tmp_path_factory.mktemp(f"compare-{version}")
        run_scenario(version, "scenario_compare.py", ["--zip", str(addon_zip), "--out", str(out)],
                     tmp_path_factory.mktemp(f"res-compare-{version}"))
        _runs[version] = out
    return _runs[version]


def facts(out):
    return json.loads((out / "compare.json").read_text())


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory, addon_zip):
    """The pipeline's beauty record of the 5.0 scenario's user file, same method and size."""
    user = scenario("5.0", tmp_path_factory, addon_zip) / "user.blend"
    out = tmp_path_factory.mktemp("pipeline")
    subprocess.run([str(ROOT / ".venv" / "bin" / "phong-approx"), "run", "--blend", str(user), "--methods", METHOD,
                    "--resolution", f"{SIZE[0]}x{SIZE[1]}", "--out", str(out), "--jobs", "1", "--quiet",
                    "--no-report", "--cache", str(out / "cache")], check=True, capture_output=True, timeout=600)
    recs = json.loads((out / "results.json").read_text())
    recs = recs["records"] if isinstance(recs, dict) else recs
    return next(r for r in recs if r["method"] == METHOD and r["pass"] == "beauty")


@pytest.mark.parametrize("version", VERSIONS)
def test_compare_gives_the_pipelines_figures(version, tmp_path_factory, addon_zip, pipeline):
    out = scenario(version, tmp_path_factory, addon_zip)
    f = facts(out)
    res = f["result"]
    assert {"mean_abs", "max_abs", "p99_abs", "fail_fraction", "flip_mean", "method", "width", "height",
            "povray_s", "blender_s"} <= set(res)
    assert (res["method"], res["width"], res["height"]) == (METHOD, *SIZE)
    assert f["images"] == {n: list(SIZE) for n in ("Phong Approx: POV-Ray", "Phong Approx: Blender",
                                                    "Phong Approx: Error")}
    assert res["mean_abs"] > 1e-5  # refit-3 is not exact: a real difference is measured
    for k in FIGURES:
        assert res[k] == pytest.approx(pipeline[k], rel=0.01, abs=1e-6), k
    if version == "5.0":  # flip_evaluator is in this venv
        assert res["flip_mean"] == pytest.approx(pipeline["flip_mean"], rel=0.01, abs=1e-6)
    else:  # .venv-bpy42 has only bpy and numpy, like Blender's own Python
        assert res["flip_mean"] is None and "flip_evaluator" in res["flip_note"]
    assert res["povray_s"] > 0 and res["blender_s"] > 0 and res["confined"]
    # the node-fed roughness is named in a warning
    assert any("'Blue'" in w and "Roughness" in w for w in res["warnings"])
    # the second run (the preferences' method, refit-3) reuses the same three images
    assert f["second"]["same_datablocks"] and len(f["second"]["images"]) == 3
    assert f["second"]["result"]["method"] == METHOD


@pytest.mark.parametrize("version", VERSIONS)
def test_panel_and_menus_show_the_button_and_the_figures(version, tmp_path_factory, addon_zip):
    f = facts(scenario(version, tmp_path_factory, addon_zip))
    assert ["operator", "phong_approx.compare_povray", ""] in f["panel_before"]
    assert ["label", f"Method: {METHOD} (preferences)"] in f["panel_before"]
    assert ["operator", "phong_approx.compare_povray", ""] in f["menus"]  # Render menu: F3 finds it
    assert ["operator", "phong_approx.export_povray", "POV-Ray for Phong Approx (.pov)"] in f["menus"]
    labels = [i[1] for i in f["panel_after"] if i[0] == "label"]
    assert f"{METHOD} vs POV-Ray, {SIZE[0]}×{SIZE[1]}" in labels
    assert f"Mean |error|: {f['result']['mean_abs']:.4g}" in labels
    flip = f["result"]["flip_mean"]
    assert (f"FLIP (mean): {flip:.4g}" if flip is not None else "FLIP (mean): n/a (no flip_evaluator)") in labels
    # the error image's scale: the gain and the error at the top of the palette
    assert "Error image: |error| × 10: black = 0, pale yellow ≥ 0.1" in labels
    assert any("Blue" in t for t in labels)


@pytest.mark.parametrize("version", VERSIONS)
def test_images_are_the_renders_and_the_heatmap(version, tmp_path_factory, addon_zip):
    out = scenario(version, tmp_path_factory, addon_zip)
    pov, bl, err = (np.load(out / f"{n}.npy") for n in ("povray", "blender", "error"))
    res = facts(out)["result"]
    # the stored figures are those of the images the user sees
    assert compare_metrics.compare(pov, bl)["mean_abs"] == pytest.approx(res["mean_abs"], rel=1e-6)
    heat = palette.ramp(compare_metrics.abs_error(pov, bl) * 10.0)
    assert np.abs(err - heat).max() <= 1e-6  # the preferences' gain (10) through the one palette
    assert res["heatmap_gain"] == 10.0 and res["heatmap_top"] == pytest.approx(0.1)
    img = facts(out)["error_image"]
    assert res["legend"] == palette.legend(10.0) and img["legend"] == res["legend"] and img["gain"] == 10.0
    assert ["label", res["legend"]] in img["panel"]  # the Image Editor's sidebar states the scale
    assert (err.max(axis=-1) > 0).mean() > 0.01 and pov.max() > 0.1  # the error shows (inferno is dark low down)


@pytest.mark.parametrize("version", VERSIONS)
def test_users_file_is_unchanged(version, tmp_path_factory, addon_zip):
    f = facts(scenario(version, tmp_path_factory, addon_zip))
    before = f["before"]
    assert before["slots"]["Flat cube"][0][1] == "Phong Approx Green"  # the user's own PA material
    assert before["slots"]["Sharp-edged cylinder"] == []  # no material: the render gave it one, on the copy
    assert f["after"] == before and f["final"] == before


@pytest.mark.parametrize("version", VERSIONS)
def test_povray_missing_is_an_error_naming_the_preference(version, tmp_path_factory, addon_zip):
    f = facts(scenario(version, tmp_path_factory, addon_zip))
    assert f["missing"] is not None and "POV-Ray" in f["missing"] and "POV-Ray Path" in f["missing"]
    assert f["missing_images"] == []


@pytest.mark.parametrize("version", VERSIONS)
def test_unconfined_povray_is_refused_unless_allowed(version, tmp_path_factory, addon_zip):
    """Without bubblewrap (a PATH without it): refused by default, before anything runs, naming the
    preference, and the panel says so before the run; allowed in the preferences (the control), it
    runs unconfined and says so before and after."""
    f = facts(scenario(version, tmp_path_factory, addon_zip))
    r = f["refused"]
    assert r["error"] is not None and "refused" in r["error"] and "Allow Unconfined POV-Ray" in r["error"], r
    assert "bubblewrap" in r["error"] and r["result_kept"] and r["tmp"] == [], r
    assert any("Compare refused" in str(item) for item in r["panel"]), r["panel"]
    u = f["unconfined"]
    assert any("will run unconfined" in str(item) for item in u["panel_before"]), u["panel_before"]
    assert u["confined"] is False and "POV-Ray runs unconfined" in u["warnings"][0], u
    assert any("unconfined" in str(item) for item in u["panel"]), u["panel"]
    # with bubblewrap, the panel warns of nothing before the run
    assert not any("will run unconfined" in str(i) or "refused" in str(i) for i in f["panel_confined"] + f["panel_before"])
    assert f["result"]["confined"] is True and not any("unconfined" in w for w in f["result"]["warnings"])


@pytest.mark.parametrize("version", VERSIONS)
def test_cancelled_runs_leave_nothing(version, tmp_path_factory, addon_zip):
    f = facts(scenario(version, tmp_path_factory, addon_zip))
    for when in ("blender", "povray"):
        c = f["cancel"][when]
        assert c["running_at_cancel"], when  # the process was really stopped, not waited for
        assert c["returncode"] is not None and c["returncode"] < 0
        assert c["state"] == "cancelled" and not c["tmp_exists"] and c["images"] == [] and not c["prop"]


@pytest.mark.parametrize("version", VERSIONS)
def test_export_is_a_job_povray_renders(version, tmp_path_factory, addon_zip):
    out = scenario(version, tmp_path_factory, addon_zip)
    f = facts(out)
    assert {"beauty.pov", "beauty.ini", "beauty.json", "specular.pov", "specular.ini", "README.txt",
            ".povray/3.7/povray.conf"} <= set(f["export"])
    folder = out / "export" / "shot_povray"
    conf = (folder / ".povray" / "3.7" / "povray.conf").read_text()
    assert str(folder.resolve()) in conf
    # the conf does not claim a confinement Debian's POV-Ray does not apply
    assert "NOT a confinement" in conf and "confined to this job folder" not in conf
    assert "not confined by .povray/3.7/povray.conf" in (folder / "README.txt").read_text()
    r = povray.render(folder / "beauty.ini")
    assert r["ok"], r["message"]
    img = povray.load_image(r["image"])
    assert img.shape == (SIZE[1], SIZE[0], 3)
    # the same picture the comparison's POV-Ray image holds
    assert np.abs(img - np.load(out / "povray.npy")).max() <= 1e-6


def test_numpy_figures_equal_openimageio(tmp_path_factory, addon_zip):
    """The metrics both comparison paths compute (core.compare_metrics, numpy) are OpenImageIO's
    ImageBufAlgo.compare where it has them, on the extension's own renders and synthetic pairs."""
    out = scenario("5.0", tmp_path_factory, addon_zip)
    rng = np.random.default_rng(7)
    pairs = [(np.load(out / "povray.npy"), np.load(out / "blender.npy"))]
    a = rng.random((9, 13, 3), dtype=np.float32)
    pairs.append((a, a + rng.normal(0, 0.02, a.shape).astype(np.float32)))
    pairs.append((a[..., :1], (a[..., :1] * 1.5)))  # one channel, repeated
    pairs.append((a * 3, a * 3 + 0.25))  # values over 1: PSNR's peak is the images' largest value
    for ref, test in pairs:
        ours = compare_metrics.compare(ref, test)
        assert metrics.compare(ref, test) == ours  # the pipeline's path: the same definitions
        r = metrics.oiio.ImageBufAlgo.compare(metrics.oiio.ImageBuf(compare_metrics.rgb(ref)),
                                              metrics.oiio.ImageBuf(compare_metrics.rgb(test)),
                                              compare_metrics.FAIL_THRESHOLD, compare_metrics.WARN_THRESHOLD)
        theirs = {"mean_abs": r.meanerror, "rmse": r.rms_error, "max_abs": r.maxerror, "psnr": r.PSNR,
                  "max_x": r.maxx, "max_y": r.maxy, "max_c": r.maxc, "n_fail": r.nfail, "n_warn": r.nwarn}
        for k, v in theirs.items():
            assert ours[k] == pytest.approx(v, rel=1e-6, abs=1e-9), k
        assert ours["fail_fraction"] == r.nfail / ours["pixels"]
    # a positive control: the figures see a one-pixel change
    ref, test = pairs[0]
    bad = test.copy()
    bad[3, 5, 1] += 0.5
    assert compare_metrics.compare(ref, bad)["max_abs"] > 0.49
    assert compare_metrics.compare(ref, bad)["fail_fraction"] > compare_metrics.compare(ref, test)["fail_fraction"]
    with pytest.raises(ValueError, match="sizes differ"):
        compare_metrics.compare(ref, test[:-1])


def test_one_exporter_in_the_zip_none_in_scripts(addon_zip):
    with zipfile.ZipFile(addon_zip) as z:
        names = set(z.namelist())
    for required in ("core/export_pov.py", "core/scene_desc.py", "core/povray_run.py", "core/compare_metrics.py",
                     "core/untrusted.py", "core/coverage.py", "blender/scene_data.py", "blender/render_contract.py",
                     "blender/auto_frame.py", "blender/object_id.py", "blender/scene_warnings.py",
                     "blender/compare.py", "blender/compare_job.py", "blender/pov_ops.py", "core/pov_mesh.py",
                     "blender/instances.py"):
        assert required in names
    assert not any(n.startswith(("tests/", "scripts/", "phong_pipeline")) for n in names)
    # the add-on's own code, its licence and the cost table (224 kB): a stray test file, a .blend or a venv would not fit
    assert addon_zip.stat().st_size < 300_000
    pipe = ROOT / "scripts" / "phong_pipeline"
    for moved in ("export_pov", "scene_data", "untrusted", "coverage", "auto_frame", "object_id", "scene_warnings"):
        assert not (pipe / f"{moved}.py").exists(), moved
    for py in pipe.rglob("*.py"):
        text = py.read_text()
        assert "def write_pov(" not in text and "def mesh_arrays(" not in text and "def _bwrap_args(" not in text, py
