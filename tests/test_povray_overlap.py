"""POV-Ray's passes overlap (issue 23): a POV-Ray task leaves its worker's thread while POV-Ray
waits, up to $PHONG_APPROX_POVRAY_IN_FLIGHT processes per worker, and the images stay those of one
job at a time, bit for bit. Real runs (bpy, POV-Ray in bubblewrap, a real embedded Dask cluster),
with --no-bounds: the scheduling that overlaps them beyond --jobs (bounded, the default, is
tests/test_batch_bounds.py's)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from phong_approx.core import export_pov, pov_mesh, povray_run
from phong_pipeline.commands.run import busy_time
from phong_pipeline.workers import povray as render_povray

from tests.pipeline import synthetic
from tests.run.cli import results, run, run_env

SCENES = ["spheres", "torus", "two-lights"]
# one worker with one thread: any two POV-Rays at once are a task that left the thread
ARGS = ["--scenes", *SCENES, "--methods", "exact", "--resolution", "64x36", "--jobs", "1", "--quiet", "--no-bounds"]


def _pixels(png: Path) -> np.ndarray:
    buf = oiio.ImageBuf(str(png))
    px = buf.get_pixels(oiio.UINT16)
    assert px is not None and px.size, f"{png}: {oiio.geterror()}"
    return px


def _povray_entries(cache: Path) -> list[dict]:
    out = []
    for m in sorted((cache / "povray").glob("*/*/manifest.json")):
        meta = json.loads(m.read_text())
        out.append({**meta, "dir": m.parent})
    return out


def _most_at_once(spans) -> int:
    """The largest number of the ``(start, end)`` intervals running at one moment."""
    events = sorted([(a, 1) for a, _ in spans] + [(b, -1) for _, b in spans], key=lambda e: (e[0], e[1]))
    most = now = 0
    for _, step in events:
        now += step
        most = max(most, now)
    return most


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The suite run as shipped, and again with one POV-Ray at a time per worker (the control)."""
    tmp = tmp_path_factory.mktemp("overlap")
    env = run_env(tmp)
    p = run([*ARGS, "--out", str(tmp / "many"), "--cache", str(tmp / "many-cache")], env=env)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    # the control reuses the first run's scenes and extractions (two extractions of one file differ
    # in the last digits of some normals: Blender's own run-to-run noise), so that its POV-Ray jobs
    # are the same SDL, and renders only the POV-Ray passes
    shutil.copytree(tmp / "many-cache", tmp / "one-cache")
    shutil.rmtree(tmp / "one-cache" / "povray")
    env1 = dict(env, PHONG_APPROX_POVRAY_IN_FLIGHT="1")
    p = run([*ARGS, "--out", str(tmp / "one"), "--cache", str(tmp / "one-cache")], env=env1)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    return {"tmp": tmp, "many": _povray_entries(tmp / "many-cache"), "one": _povray_entries(tmp / "one-cache"),
            "results": results(tmp / "many")}


def _runs(entries) -> list:
    """The POV-Ray runs behind cache entries: one ``(start, end)`` per run (a run's passes share it)."""
    return sorted({tuple(e["span"]) for e in entries})


def _processes(entries) -> list:
    """:func:`_runs` and the second runs of further exposures (a pass far below its bound)."""
    return sorted({tuple(sp) for e in entries for sp in (e["span"], e.get("exposure_span")) if sp})


def test_passes_run_at_once_beyond_the_workers_threads(two_runs):
    many, one = two_runs["many"], two_runs["one"]
    assert len(many) == len(one) == 3 * len(SCENES)  # beauty, specular, id
    assert all(e["confined"] for e in many + one)  # the confinement is the same
    # more POV-Rays at once than the worker has threads: the tasks left their thread
    assert _most_at_once(_processes(many)) > 1
    # the control: one at a time, as the tasks ran before
    assert _most_at_once(_processes(one)) == 1
    prov = two_runs["results"]["provenance"]
    stage = prov["povray_stage"]
    assert stage["busy_s"] == pytest.approx(busy_time(_processes(many)))
    assert stage["busy_s"] < sum(e["seconds"] for e in many)
    # the tasks held their thread for some of the time (export, image conversion): that they left it while
    # POV-Ray ran is the overlap above, seen in the processes' spans (an order of events, not a duration)
    assert stage["thread_s"] > 0
    control = results(two_runs["tmp"] / "one")["provenance"]["povray_stage"]
    assert control["thread_s"] > 0


def test_images_are_those_of_one_job_at_a_time_bit_for_bit(two_runs, tmp_path):
    one = {(e["scene"], e["pass"]): e for e in two_runs["one"]}
    for e in two_runs["many"]:
        png = e["dir"] / f"{e['pass']}.png"
        got = _pixels(png)
        alone = one[(e["scene"], e["pass"])]
        assert (e["dir"] / e["pov"]).read_bytes() == (alone["dir"] / e["pov"]).read_bytes()  # the same job
        assert np.array_equal(got, _pixels(alone["dir"] / png.name)), (e["scene"], e["pass"])
        # the same job alone, in a folder of its own: the same 16-bit values
        job = tmp_path / f"{e['scene']}-{e['pass']}"
        shutil.copytree(e["dir"], job)
        r = render_povray.render(job / e["ini"], pass_name=e["pass"])
        assert r["ok"] and r["confined"], r["message"]
        assert np.array_equal(got, _pixels(r["image"])), (e["scene"], e["pass"])
    assert any(_pixels(e["dir"] / f"{e['pass']}.png").any() for e in two_runs["many"])  # not all black
    # the comparison sees a difference where there is one: the same job anti-aliased
    e = next(e for e in two_runs["many"] if e["scene"] == "spheres" and e["pass"] == "beauty")
    job = tmp_path / "aa"
    shutil.copytree(e["dir"], job)
    ini = job / e["ini"]
    ini.write_text(ini.read_text().replace("Antialias=Off", "Antialias=On\nAntialias_Threshold=0.0"))
    r = render_povray.render(ini, pass_name="beauty")
    assert r["ok"] and not np.array_equal(_pixels(e["dir"] / "beauty.png"), _pixels(r["image"]))


def test_a_scenes_passes_are_one_povray_run(two_runs):
    """One POV-Ray process per scene renders its three passes (a frame each): their entries share
    the run's span, and each pass's share of its time adds up to the run's."""
    many = two_runs["many"]
    by_scene: dict = {}
    for e in many:
        by_scene.setdefault(e["scene"], []).append(e)
    assert sorted(by_scene) == sorted(SCENES)
    for scene, es in by_scene.items():
        assert sorted(e["pass"] for e in es) == ["beauty", "id", "specular"], scene
        assert len(_runs(es)) == 1, scene  # one process
        assert all(e["passes"] == ["beauty", "id", "specular"] for e in es), scene
        # with the further exposures of a pass far below its bound (stages.povray), a second run
        run_s = sum(sp[1] - sp[0] for sp in (es[0]["span"], es[0].get("exposure_span")) if sp)
        assert sum(e["seconds"] for e in es) == pytest.approx(run_s, rel=0.2, abs=0.05), scene
        assert all((e["dir"] / "passes.ini").is_file() and (e["dir"] / f"{e['pass']}.ini").is_file() for e in es)
    assert len(_runs(many)) == len(SCENES)  # the control of the count: three runs, not nine
    assert two_runs["results"]["provenance"]["counts"]["povray"]["rendered"] == 3 * len(SCENES)


def test_a_waves_runs_start_once_all_its_jobs_are_exported(two_runs):
    """The runs of one wave (every scene here: 3 < 12 per worker) start after the last of its jobs
    was exported (the mechanism and its control: tests/test_bpy_turns.py)."""
    many = two_runs["many"]
    assert all(e["exported"] <= e["span"][0] for e in many + two_runs["one"])
    assert min(e["span"][0] for e in many) >= max(e["exported"] for e in many)


def test_povray_waves_are_the_plans_povray_tasks_in_order():
    from phong_pipeline.client import executor
    from phong_pipeline.client.plan import TaskSpec

    tasks = [TaskSpec(st, [f"{st}{i}"], "x:y", (), None, f"{st}{i}") for i in range(5) for st in ("extract", "povray")]
    pov = [t for t in tasks if t.stage == "povray"]
    assert executor.povray_waves(tasks, 2) == [pov[0:2], pov[2:4], pov[4:5]]
    assert executor.povray_waves(tasks, 12) == [pov]
    assert executor.povray_waves(tasks, 0) == [[t] for t in pov]
    assert executor.povray_waves([t for t in tasks if t.stage == "extract"], 12) == []


def test_anti_aliased_passes_run_apart_from_the_id_pass(tmp_path):
    """--antialias: the id pass (never anti-aliased: its ids must decode) is a run of its own."""
    env = run_env(tmp_path)
    args = ["--scenes", "spheres", "--methods", "exact", "--resolution", "32x18", "--jobs", "1", "--quiet",
            "--antialias", "--no-report"]
    p = run([*args, "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache")], env=env)
    # anti-aliased, the two renderers' edges differ (its baseline may fail): the runs are what counts
    assert p.returncode in (0, 1) and (tmp_path / "out" / "results.json").is_file(), p.stdout[-2000:] + p.stderr[-2000:]
    es = {e["pass"]: e for e in _povray_entries(tmp_path / "cache")}
    assert sorted(es) == ["beauty", "id", "specular"]
    assert es["beauty"]["span"] == es["specular"]["span"] != es["id"]["span"]
    assert es["beauty"]["passes"] == ["beauty", "specular"] and es["id"]["passes"] == ["id"]
    assert "Antialias=On" in (es["beauty"]["dir"] / "passes.ini").read_text()
    assert "Antialias=Off" in (es["id"]["dir"] / "id.ini").read_text()


@pytest.mark.povray
def test_one_run_renders_every_pass_as_it_renders_alone(tmp_path):
    """write_passes' job: frame i of the one run is pass i, bit for bit what its own job renders
    alone; the frames are told apart (a run that swapped passes would fail)."""
    data = synthetic.quad_scene()
    passes = ["beauty", "specular", "id"]
    job = export_pov.write_passes(data, tmp_path / "all", passes, 24, 16)
    assert job["images"] == {"beauty": "frame1.png", "specular": "frame2.png", "id": "frame3.png"}
    r = render_povray.render(job["ini"])
    assert r["ok"] and r["confined"], r["message"]
    assert [im.name for im in r["images"]] == ["frame1.png", "frame2.png", "frame3.png"]
    alone = {}
    for p in passes:
        one = export_pov.write_pov(data, tmp_path / p, p, 24, 16)
        assert one["pov"].read_bytes() == job["passes"][p]["pov"].read_bytes()  # the same SDL
        got = render_povray.render(one["ini"], pass_name=p)
        assert got["ok"], got["message"]
        alone[p] = _pixels(got["image"])
    for p in passes:
        frame = _pixels(tmp_path / "all" / job["images"][p])
        assert np.array_equal(frame, alone[p]), p
        assert all(not np.array_equal(frame, alone[q]) for q in passes if q != p), p


def test_job_images_follow_povrays_frame_names(tmp_path):
    ini = tmp_path / "a.ini"
    ini.write_text("Output_File_Name=x.png\n")
    assert povray_run.job_images(ini) == [tmp_path / "x.png"]
    ini.write_text("Output_File_Name=frame.png\nInitial_Frame=1\nFinal_Frame=12\n")
    names = [p.name for p in povray_run.job_images(ini)]
    assert names[0] == "frame01.png" and names[-1] == "frame12.png" and len(names) == 12
    ini.write_text("Input_File_Name=a.pov\n")
    assert povray_run.job_images(ini) == [tmp_path / "a.png"]


def test_a_bad_in_flight_value_is_a_usage_error(tmp_path):
    env = dict(run_env(tmp_path), PHONG_APPROX_POVRAY_IN_FLIGHT="many")
    p = run([*ARGS, "--out", str(tmp_path / "out")], env=env)
    assert p.returncode == 2
    assert "PHONG_APPROX_POVRAY_IN_FLIGHT='many'" in p.stderr and "integer ≥ 1" in p.stderr
    assert not (tmp_path / "out" / "results.json").exists()


class _Unconfined(povray_run.PovrayJob):
    def command(self, sandbox, exe):
        return super().command([], exe)


@pytest.mark.povray
def test_a_jobs_cpu_time_is_its_own_process(tmp_path):
    job = export_pov.write_pov(synthetic.quad_scene(), tmp_path / "job", "beauty", 64, 64)
    r = _Unconfined(job["ini"], exe=render_povray.povray_exe()).result()
    assert r["ok"] and not r["confined"]
    logged = sum(float(v) for v in re.findall(r"with\s+([0-9.]+)\s+CPU-seconds total",
                                                                 r["log"].read_text()))
    # wait4's figure is POV-Ray's whole process: at least what its log counts for its phases
    assert r["cpu_s"] > 0 and r["cpu_s"] >= logged
    # confined, the process we wait for is bubblewrap's: POV-Ray's CPU is in its own PID namespace
    c = povray_run.render(job["ini"], exe=render_povray.povray_exe())
    assert c["ok"] and c["confined"] and c["cpu_s"] < r["cpu_s"]


def test_busy_time_is_the_union_of_the_intervals():
    assert busy_time([]) == 0
    assert busy_time([(0, 1), (0.5, 2), (3, 4)]) == pytest.approx(3.0)
    assert busy_time([(0, 10), (1, 2), (3, 4)]) == pytest.approx(10.0)
    assert busy_time([(5, 6), (0, 1)]) == pytest.approx(2.0)


def _rows_numpy_scalars(fmt, arr, per_line=4):
    """The exporter's rows as they were written before (str.format on numpy scalars)."""
    items = [fmt.format(*r) for r in arr]
    return ",\n    ".join(", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line))


def test_faster_mesh_rows_write_the_same_sdl(tmp_path, monkeypatch):
    rng = np.random.default_rng(23)
    draft = synthetic.quad_objects()
    obj = draft["objects"][0]
    # 1000 copies of the quad, moved and scaled over a wide range of magnitudes and signs
    n = 1000
    quad = np.asarray(obj["vertices"], dtype=np.float64)
    offset = rng.standard_normal((n, 1, 3)) * 10.0 ** rng.integers(-6, 6, (n, 1, 1))
    obj["vertices"] = (quad[None] * 10.0 ** rng.integers(-3, 3, (n, 1, 1)) + offset).reshape(-1, 3)
    obj["vertices"][0] = [-0.0, 0.0, 1e-7]
    faces = np.asarray(obj["faces"])
    obj["faces"] = (faces[None] + 4 * np.arange(n)[:, None, None]).reshape(-1, 3)
    for k in ("normal_indices", "material", "smooth"):
        if k in obj:
            obj[k] = np.concatenate([np.asarray(obj[k])] * n)
    data = synthetic.doc(draft)
    written = {}
    for how, rows in (("new", pov_mesh.rows), ("old", _rows_numpy_scalars),
                      ("control", lambda f, a, k=4: _rows_numpy_scalars(f.replace(".9g", ".8g"), a, k))):
        monkeypatch.setattr(pov_mesh, "rows", rows)
        for p in ("beauty", "id"):
            written[how, p] = export_pov.write_pov(data, tmp_path / how / p, p, 16, 16)["pov"].read_bytes()
    for p in ("beauty", "id"):
        assert written["new", p].count(b"<") > 4 * n  # the meshes are there
        assert written["new", p] == written["old", p]
        assert written["control", p] != written["old", p]  # the comparison sees one digit less
