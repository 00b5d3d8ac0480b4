"""`phong-approx run` end to end with the real stages (bpy, povray, OpenImageIO, FLIP, chromium).

Tiny renders (48×32) and a subset of scenes and methods. The runs share one cache folder where
that is the point (unchanged re-run, changed method); the kill test and the failing-job test use
their own, so that they really render.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from phong_pipeline.client import cache

from tests.run import browser
from tests.run.cli import EXE, REPO, results, run, run_env  # noqa: F401

RES = "48x32"
SCENES = ["spheres", "torus"]
METHODS = ["exact", "paper-quadratic", "schlick"]


def counts(out: Path, stage: str) -> dict:
    return results(out)["provenance"]["counts"].get(stage, {"rendered": 0, "cached": 0, "failed": 0})


@pytest.fixture(scope="module")
def shared(tmp_path_factory):
    """One real run of SCENES × METHODS into a shared cache."""
    tmp = tmp_path_factory.mktemp("run")
    cache = tmp / "cache"
    out = tmp / "first"
    args = ["--scenes", *SCENES, "--methods", *METHODS, "--resolution", RES, "--quiet", "--cache", str(cache)]
    p = run([*args, "--out", str(out)])
    return {"tmp": tmp, "cache": cache, "out": out, "args": args, "proc": p}


def test_first_run_outputs(shared):
    p, out = shared["proc"], shared["out"]
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    r = results(out)
    assert r["baseline_ok"] is True
    recs = r["records"]
    assert len(recs) == len(SCENES) * len(METHODS) * 2
    want = {"scene", "method", "pass", "mean_abs", "rmse", "max_abs", "p99_abs", "psnr", "fail_fraction",
            "blender_s", "povray_s", "flip_mean", "flip_median", "predicted_mean_abs", "status", "message"}
    for rec in recs:
        assert want <= set(rec), want - set(rec)
        assert rec["status"] == "ok"
        assert rec["blender_s"] > 0 and rec["povray_s"] > 0
    by = {(x["scene"], x["method"], x["pass"]): x for x in recs}
    for s in SCENES:
        for ps in ("beauty", "specular"):
            assert by[(s, "exact", ps)]["mean_abs"] <= 1e-4
        # an approximation differs from the reference more than exact does
        assert by[(s, "schlick", "specular")]["mean_abs"] > by[(s, "exact", "specular")]["mean_abs"]
    # measured against predicted (per light and per-pixel n, eq. (2)): every record of every method,
    # within 5 % of the Blender-vs-exact error of the same renders (or 1e-7)
    for rec in recs:
        pred, meas = rec["predicted_mean_abs"], rec["blender_vs_exact_mean_abs"]
        assert pred is not None and meas is not None, rec
        assert abs(pred - meas) <= max(0.05 * meas, 1e-7), rec
        assert "per-pixel n" in rec["predicted_basis"]
    assert by[("spheres", "schlick", "specular")]["blender_vs_exact_mean_abs"] > 1e-4  # not trivially 0
    # the terminal summary: baseline first, then the ranking
    assert p.stdout.index("Baseline") < p.stdout.index("Methods ranked")
    assert (out / "results.csv").read_text().count("\n") == len(recs) + 1
    for s in SCENES:
        assert (out / "renders" / s / "povray" / "beauty.exr").is_file()
        assert (out / "renders" / s / "povray" / "specular_srgb.png").is_file()
        assert (out / "renders" / s / "schlick" / "specular.exr").is_file()
        assert (out / "renders" / s / "schlick" / "beauty_srgb.png").is_file()
        assert (out / "heatmaps" / s / "schlick" / "specular_g10.png").is_file()
        # the POV-Ray folder is a runnable job, copied (not linked) so that running it cannot touch the cache
        job = out / "renders" / s / "povray"
        assert list(job.glob("*.pov")) and (job / "beauty.ini").is_file() and (job / "beauty.json").is_file()
        assert (job / "beauty.png").stat().st_nlink == 1 and (job / "beauty.ini").stat().st_nlink == 1
        # results are readable by others as the umask allows (temporary files start as 0600)
        assert (out / "renders" / s / "schlick" / "specular.exr").stat().st_mode & 0o777 == cache.FILE_MODE
    assert (out / "report" / "index.html").is_file()
    prov = r["provenance"]
    assert prov["versions"]["povray"] and prov["versions"]["blender"] and prov["versions"]["openimageio"]
    assert prov["versions"]["flip_evaluator"]
    assert counts(out, "blender")["rendered"] == len(SCENES) * len(METHODS)


def test_unchanged_rerun_renders_nothing_and_threshold_exits_1(shared):
    out = shared["tmp"] / "again"
    p = run([*shared["args"], "--out", str(out), "--fail-mean", "1e-9"])
    assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
    assert "threshold exceeded" in p.stderr and "mean abs" in p.stderr
    for stage, n in (("blender", len(SCENES) * len(METHODS)), ("povray", len(SCENES) * 3),
                     ("compare", len(SCENES) * len(METHODS) * 2)):
        c = counts(out, stage)
        assert c["rendered"] == 0 and c["failed"] == 0 and c["cached"] == n, (stage, c)
    assert results(out)["baseline_ok"] is True
    assert results(out)["thresholds_exceeded"]
    # everything cached: no cluster was started (the first run had the embedded one)
    assert results(out)["provenance"]["cluster"] is None
    first = results(shared["out"])["provenance"]["cluster"]
    assert first["scheduler"] == "embedded LocalCluster" and first["workers"] == os.cpu_count()
    # same numbers as the first run
    a = {(x["scene"], x["method"], x["pass"]): x["mean_abs"] for x in results(shared["out"])["records"]}
    b = {(x["scene"], x["method"], x["pass"]): x["mean_abs"] for x in results(out)["records"]}
    assert a == b


def test_fully_cached_rerun_never_imports_bpy(shared):
    """The client of a run whose results are all cached does not load bpy (nor look for it)."""
    tmp = shared["tmp"] / "no-bpy"
    tmp.mkdir()
    env = run_env(tmp, no_bpy="1")
    # positive control: in this environment a process that imports bpy fails
    p = subprocess.run([str(EXE.with_name("python")), "-c", "import bpy"], capture_output=True, text=True, env=env)
    assert p.returncode != 0 and "PHONG_APPROX_TEST_NO_BPY: bpy looked up" in p.stderr, p.stderr[-2000:]
    p = run([*shared["args"], "--out", str(tmp / "out")], env=env)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert results(tmp / "out")["provenance"]["cluster"] is None
    assert counts(tmp / "out", "compare") == {"rendered": 0, "cached": len(SCENES) * len(METHODS) * 2, "failed": 0}


def test_changed_method_rerenders_only_that_method(shared):
    tmp = shared["tmp"] / "perturbed"
    tmp.mkdir()
    out = tmp / "out"
    p = run([*shared["args"], "--out", str(out)], env=run_env(tmp, perturb="paper-quadratic"))
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert counts(out, "blender") == {"rendered": len(SCENES), "cached": len(SCENES) * (len(METHODS) - 1),
                                      "failed": 0}
    assert counts(out, "povray")["rendered"] == 0
    assert counts(out, "aovs")["rendered"] == 0  # the shared per-light AOVs came from the cache
    assert counts(out, "compare")["rendered"] == len(SCENES) * 2  # paper-quadratic's two passes per scene
    a = {(x["scene"], x["method"], x["pass"]): x["mean_abs"] for x in results(shared["out"])["records"]}
    b = {(x["scene"], x["method"], x["pass"]): x["mean_abs"] for x in results(out)["records"]}
    changed = {k for k in a if a[k] != b[k]}
    assert changed and all(k[1] == "paper-quadratic" for k in changed)


def test_missing_methods_render_together(shared):
    """Three methods the cache lacks: one Cycles render per scene for the three, the rest reused."""
    out = shared["tmp"] / "more"
    more = ["lyon", "romanyuk", "refit-3"]
    p = run([*shared["args"][:-2], "--methods", *METHODS, *more, "--cache", str(shared["cache"]), "--out", str(out)])
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert counts(out, "blender") == {"rendered": len(SCENES) * 3, "cached": len(SCENES) * len(METHODS), "failed": 0}
    prov = results(out)["provenance"]
    assert prov["transfer_bytes"]["blender"]["tasks"] == len(SCENES)  # one render per scene
    assert counts(out, "povray")["rendered"] == 0


def test_report_of_a_real_run_in_chromium(shared):
    html = shared["out"] / "report" / "index.html"
    page = browser.open_page(html, shared["tmp"] / "shot.png")
    assert page["dom_rc"] == 0
    assert 'data-ready="1"' in page["dom"]
    errors = [c for c in page["console"] if "error" in c.lower() or "Uncaught" in c]
    assert not errors, errors
    text = html.read_text()
    assert "https://" not in text and "http://" not in text
    # the viewer's EXR links and pixel data are the run's own renders
    data = json.loads(re.search(r'<script type="application/json" id="report-data">(.*?)</script>', text, re.S).group(1))
    for sv in data["scenes"]:
        assert set(sv["exr"]) == set(sv["px"]) == {"povray", *METHODS} and sv["size"][0] > 0
        for who, by_pass in sv["exr"].items():
            for p, href in by_pass.items():
                exr = (html.parent / href).resolve()
                assert exr == (shared["out"] / "renders" / sv["slug"] / who / f"{p}.exr").resolve() and exr.is_file()
                assert (html.parent / sv["px"][who][p]).is_file()


def test_failing_job_keeps_the_others(tmp_path):
    out = tmp_path / "out"
    p = run(["--scenes", *SCENES, "--methods", "exact", "schlick", "--resolution", "40x30", "--quiet",
             "--out", str(out)], env=run_env(tmp_path, break_pov="torus"))
    assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
    r = results(out)
    bad = [x for x in r["records"] if x["scene"] == "torus"]
    good = [x for x in r["records"] if x["scene"] == "spheres"]
    assert bad and all(x["status"] == "error" for x in bad)
    # POV-Ray's own message, with the scene's name
    assert all("torus" in x["message"] and "POV-Ray" in x["message"] for x in bad)
    assert any("error" in x["message"].lower() for x in bad)
    assert good and all(x["status"] == "ok" and x["mean_abs"] is not None for x in good)
    assert r["baseline_ok"] is False  # no baseline on the broken scene: reported, not hidden
    assert "BASELINE FAILED" in p.stderr
    assert "torus" in (out / "report" / "index.html").read_text()
    assert (out / "renders" / "spheres" / "schlick" / "beauty.exr").is_file()


def _manifests(cache: Path) -> dict:
    return {m: m.stat().st_mtime_ns for m in (cache / "blender").rglob("manifest.json")}


def test_resume_after_kill(tmp_path):
    """Killed after some scenes' renders (one Cycles render per scene for all its methods) are stored."""
    cache = tmp_path / "cache"
    out = tmp_path / "out"
    methods = ["exact", "schlick"]
    scenes = ["spheres", "torus", "suzanne", "two-lights", "closeup", "backlit"]
    args = ["--scenes", *scenes, "--methods", *methods, "--resolution", RES, "--quiet", "--out", str(out),
            "--cache", str(cache), "--jobs", "1"]
    proc = subprocess.Popen([str(EXE), "run", *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=run_env(tmp_path), cwd=REPO, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None and len(_manifests(cache)) < 2:
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the run and its Blender worker, mid-batch
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    seen = _manifests(cache)
    total = len(scenes) * len(methods)
    assert 2 <= len(seen) < total
    assert not (out / "results.json").exists()

    p = run(args, env=run_env(tmp_path))
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    c = counts(out, "blender")
    assert c["cached"] >= len(seen) and c["rendered"] == total - c["cached"] and c["failed"] == 0
    # the finished results were reused as they were, not redone
    for m, mtime in seen.items():
        assert m.stat().st_mtime_ns == mtime
    assert len(results(out)["records"]) == total * 2


def test_usage_errors_exit_2(tmp_path):
    env = run_env(tmp_path)
    p = run(["--scenes", "no-such-scene", "--out", str(tmp_path / "o")], env=env)
    assert p.returncode == 2 and "no-such-scene" in p.stderr
    p = run(["--scenes", "spheres", "--methods", "exact", "cos-wrong", "--out", str(tmp_path / "o")], env=env)
    assert p.returncode == 2 and "cos-wrong" in p.stderr
    bad = tmp_path / "not a scene.blend"
    bad.write_text("hello")
    p = run(["--blend", str(bad), "--out", str(tmp_path / "o")], env=env)
    assert p.returncode == 2 and "not a scene.blend" in p.stderr
    p = run(["--blend", str(tmp_path / "missing.blend"), "--out", str(tmp_path / "o")], env=env)
    assert p.returncode == 2 and "missing.blend" in p.stderr
    p = run(["--scenes", "spheres", "--resolution", "48by32", "--out", str(tmp_path / "o")], env=env)
    assert p.returncode == 2 and "--resolution" in p.stderr
    # POV-Ray missing: a PATH without it
    no_pov = dict(env, PATH=str(tmp_path / "empty-bin"))
    p = run(["--scenes", "spheres", "--out", str(tmp_path / "o")], env=no_pov)
    assert p.returncode == 2 and "POV-Ray" in p.stderr
    assert not (tmp_path / "o" / "results.json").exists()


def _cell(v) -> str:
    return "" if v is None else str(v)


def test_csv_is_results_json_cell_by_cell(shared):
    import csv
    import io

    from phong_pipeline.client import results as res_mod

    r = results(shared["out"])
    rows = list(csv.DictReader(io.StringIO((shared["out"] / "results.csv").read_text())))
    assert [c for c in rows[0]] == list(res_mod.RECORD_FIELDS)
    assert len(rows) == len(r["records"])
    for row, rec in zip(rows, r["records"], strict=True):
        for k in res_mod.RECORD_FIELDS:
            assert row[k] == _cell(rec.get(k)), (k, row[k], rec.get(k))  # every cell, as JSON has it
    # the formula guard, through the same writer: a hostile scene name and message
    hostile = dict(r["records"][0], scene="=HYPERLINK(\"http://x\")", message="+cmd|' /C calc'!A0", method="@SUM(1)")
    back = next(csv.DictReader(io.StringIO(res_mod.csv_text([hostile]))))
    assert back["scene"] == "'" + hostile["scene"] and back["message"] == "'" + hostile["message"]
    assert back["method"] == "'@SUM(1)" and back["mean_abs"] == _cell(hostile["mean_abs"])  # numbers untouched


def test_ranking_is_an_independent_computation(shared):
    r = results(shared["out"])
    mine = {}
    for m in METHODS:
        spec = [x["mean_abs"] for x in r["records"] if x["method"] == m and x["pass"] == "specular"
                and x["status"] == "ok"]
        mine[m] = sum(spec) / len(spec)
    order = sorted(mine, key=mine.get)
    assert [x["method"] for x in r["ranking"]] == order
    for x in r["ranking"]:
        assert x["rank"] == order.index(x["method"]) + 1
        assert x["mean_abs"] == pytest.approx(mine[x["method"]], rel=1e-12)
        beauty = [y["flip_mean"] for y in r["records"] if y["method"] == x["method"] and y["pass"] == "beauty"]
        assert x["flip_mean"] == pytest.approx(sum(beauty) / len(beauty), rel=1e-12)
