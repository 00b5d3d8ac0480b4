"""`phong-approx run`'s options, each seen doing what it says (real runs, tiny renders), and `bench`."""

from __future__ import annotations

import json
import subprocess

import OpenImageIO as oiio
import pytest

from tests.run.cli import EXE, REPO, results, run, run_env

ARGS = ["--scenes", "spheres", "--methods", "exact", "schlick", "--quiet"]


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("opts")
    out = tmp / "base"
    p = run([*ARGS, "--resolution", "48x32", "--out", str(out), "--cache", str(tmp / "cache")])
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    return {"tmp": tmp, "out": out, "cache": tmp / "cache", "results": results(out)}


def _rec(res, method, pass_name):
    return next(r for r in res["records"] if r["method"] == method and r["pass"] == pass_name)


def test_fail_max_and_fail_flip(base):
    sch = _rec(base["results"], "schlick", "specular")
    beauty = _rec(base["results"], "schlick", "beauty")
    common = [*ARGS, "--resolution", "48x32", "--cache", str(base["cache"])]
    # a limit just above every value passes, just below the largest fails: the option reads the value
    worst_max = max(r["max_abs"] for r in base["results"]["records"])
    p = run([*common, "--out", str(base["tmp"] / "m1"), "--fail-max", f"{worst_max * 1.001:.9g}"])
    assert p.returncode == 0, p.stderr[-2000:]
    p = run([*common, "--out", str(base["tmp"] / "m2"), "--fail-max", f"{worst_max * 0.999:.9g}"])
    assert p.returncode == 1 and "max abs" in p.stderr and "--fail-max" in p.stderr
    assert sch["max_abs"] <= worst_max
    p = run([*common, "--out", str(base["tmp"] / "f1"), "--fail-flip", f"{beauty['flip_mean'] * 0.99:.9g}"])
    assert p.returncode == 1 and "HDR-FLIP mean" in p.stderr and "schlick on spheres (beauty)" in p.stderr
    over = results(base["tmp"] / "f1")["thresholds_exceeded"]
    assert over and all("(beauty)" in o for o in over)  # FLIP is a beauty-pass figure only
    p = run([*common, "--out", str(base["tmp"] / "f2"), "--fail-flip", f"{beauty['flip_mean'] * 1.01:.9g}"])
    assert p.returncode == 0


def test_no_report(base):
    out = base["tmp"] / "norep"
    p = run([*ARGS, "--resolution", "48x32", "--cache", str(base["cache"]), "--out", str(out), "--no-report"])
    assert p.returncode == 0
    assert (out / "results.json").is_file() and (out / "results.csv").is_file()
    assert not (out / "report").exists()
    assert (base["out"] / "report" / "index.html").is_file()  # the positive control: without the option


def test_resolution_width_keeps_the_frame_shape(base):
    out = base["tmp"] / "w64"
    p = run([*ARGS, "--resolution", "64", "--cache", str(base["cache"]), "--out", str(out)])
    assert p.returncode == 0, p.stderr[-2000:]
    r = results(out)
    assert r["scenes"][0]["size"] == [64, 36]  # spheres is 640×360
    spec = oiio.ImageInput.open(str(out / "renders" / "spheres" / "schlick" / "beauty.exr")).spec()
    assert (spec.width, spec.height) == (64, 36)
    assert r["baseline_ok"]


def test_antialias_renders_differently(base):
    out = base["tmp"] / "aa"
    p = run([*ARGS, "--resolution", "48x32", "--cache", str(base["cache"]), "--out", str(out), "--antialias"])
    assert p.returncode in (0, 1), p.stderr[-2000:]
    r = results(out)
    assert r["settings"]["antialias"] is True
    # every record measured: a failed one (mean_abs None) must not pass for "renders differently"
    assert r["records"] and all(x["status"] == "ok" and x["mean_abs"] is not None for x in r["records"]), \
        [(x["method"], x["pass"], x["status"], x["message"]) for x in r["records"] if x["status"] != "ok"]
    assert r["provenance"]["counts"]["blender"]["rendered"] == 2  # not the pixel-centre renders from the cache
    assert _rec(r, "schlick", "beauty")["mean_abs"] != _rec(base["results"], "schlick", "beauty")["mean_abs"]


def test_baseline_that_fails_numerically(tmp_path):
    out = tmp_path / "out"
    p = run([*ARGS, "--resolution", "40x30", "--out", str(out)], env=run_env(tmp_path, dim_pov="spheres"))
    assert p.returncode == 1
    assert "BASELINE FAILED" in p.stderr
    r = results(out)
    rows = r["baseline"]["rows"]
    assert rows and all(x["status"] == "ok" for x in rows)  # every job ran: the numbers fail, not a job
    assert any(not x["ok"] and x["mean_abs"] > 1e-4 for x in rows)
    assert r["errors"] == []


@pytest.mark.blender
@pytest.mark.povray
@pytest.mark.cluster
def test_bench_json(tmp_path):
    keep = tmp_path / "bench"
    p = subprocess.run([str(EXE), "bench", "--scenes", "spheres", "--methods", "exact", "schlick",
                        "--resolution", "32x24", "--hires-resolution", "64x48", "--hires-scenes", "torus",
                        "--hires-methods", "exact", "--peer", "--timeline", "--out", str(keep), "--json"],
                       capture_output=True,
                       text=True, cwd=REPO, timeout=900, env=run_env(tmp_path))
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    fig = json.loads(p.stdout)
    # the naive peer: one fresh bpy render per (scene, method) and one idiff each, timed beside the run
    peer = fig["peer"]
    assert peer["renders"] == peer["idiffs"] == 2 and peer["jobs"] == fig["jobs"]
    assert peer["vs_pipeline"] == pytest.approx(peer["wall_s"] / fig["total_wall_s"])
    for m in ("exact", "schlick"):  # it rendered what the pipeline renders for that method, bit for bit
        mine = oiio.ImageBuf(str(keep / "peer" / f"spheres-{m}.exr")).get_pixels(oiio.FLOAT)
        run_s = oiio.ImageBuf(str(keep / "all" / "renders" / "spheres" / m / "beauty.exr")).get_pixels(oiio.FLOAT)
        assert mine.shape == run_s.shape and (mine == run_s).all(), m
    assert not (oiio.ImageBuf(str(keep / "peer" / "spheres-exact.exr")).get_pixels(oiio.FLOAT) ==
                oiio.ImageBuf(str(keep / "peer" / "spheres-schlick.exr")).get_pixels(oiio.FLOAT)).all()
    # the POV-Ray stage's busy time (its jobs overlap) against its CPU time
    assert 0 < fig["povray_busy_s"] and fig["povray_cpu_s"] > 0
    assert fig["povray_busy_vs_cpu"] == pytest.approx(fig["povray_busy_s"] / fig["povray_cpu_s"])
    assert 0 < fig["povray_thread_s"] and fig["povray_thread_vs_cpu"] == pytest.approx(fig["povray_thread_s"] / fig["povray_cpu_s"])
    assert fig["first_exit"] == 0 and fig["rerun_exit"] == 0 and fig["baseline_ok"]
    assert fig["povray_jobs"] == 3 and fig["blender_jobs"] == 2  # beauty, specular and the id pass
    assert fig["povray_runs"] == 1  # all three in one POV-Ray run
    # --timeline: the first run's tasks by stage, as Dask ran them (one POV-Ray run, one Cycles render)
    line = fig["timeline"]
    assert line["stages"]["povray"]["tasks"] == 1 and line["stages"]["blender"]["tasks"] == 1
    assert 0 < line["stages"]["povray"]["busy_s"] <= line["seconds"] <= fig["total_wall_s"]
    assert fig["rerun_rendered"] == 0
    assert fig["pure_render_s"] > 0 and fig["total_wall_s"] > fig["rerun_wall_s"] > 0
    assert fig["overhead_ratio"] is not None
    # the side-by-side ratios are figures of real runs, not constants
    assert fig["exact_wall_s"] > 0 and fig["all_vs_exact_wall"] == pytest.approx(fig["total_wall_s"] / fig["exact_wall_s"])
    assert fig["all_vs_exact_blender"] == pytest.approx(fig["blender_cpu_s"] / fig["exact_blender_cpu_s"])
    assert fig["exact_blender_s"] > 0 and fig["exact_blender_cpu_s"] > 0
    h = fig["hires"]
    assert h["resolution"] == "64x48" and h["scenes"] == 1 and h["methods"] == 1
    assert h["compare_vs_render"] == pytest.approx(h["compare_cpu_s"] / h["render_s"])
    assert h["compare_vs_render_cpu"] == pytest.approx(h["compare_cpu_s"] / h["render_cpu_s"])
    assert h["render_cpu_s"] > 0
    assert fig["transfer_bytes"]["povray"]["result_bytes"] > 0 and fig["dask_per_task_s"] > 0


def test_flip_choice(base):
    common = [*ARGS, "--resolution", "48x32", "--cache", str(base["cache"])]
    p = run([*common, "--out", str(base["tmp"] / "off"), "--flip", "off"])
    assert p.returncode == 0, p.stderr[-2000:]
    off = _rec(results(base["tmp"] / "off"), "schlick", "beauty")
    assert off["flip_mean"] is None and off["flip_ldr_mean"] is None and off["mean_abs"] is not None
    p = run([*common, "--out", str(base["tmp"] / "ldr"), "--flip", "ldr"])
    ldr = _rec(results(base["tmp"] / "ldr"), "schlick", "beauty")
    both = _rec(base["results"], "schlick", "beauty")
    assert ldr["flip_mean"] is None and ldr["flip_ldr_mean"] == both["flip_ldr_mean"]  # same LDR-FLIP, no HDR
    assert both["flip_mean"] is not None
    p = run([*common, "--out", str(base["tmp"] / "bad"), "--flip", "hdr+ldr"])
    assert p.returncode == 2 and "--flip" in p.stderr
