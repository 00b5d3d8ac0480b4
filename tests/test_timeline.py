"""`run --timeline` (and `bench --timeline`): the run's tasks as Dask ran them, in OUT/timeline.json.

The summary is checked against spans written here (unit), and a real run's timeline against the
run's own counts and its length."""

from __future__ import annotations

import json

import pytest
from phong_pipeline.client import executor

from tests.run.cli import results, run, run_env


def test_the_timeline_of_a_task_stream():
    t0 = 100.0
    stream = [
        {"key": "povray-abc-1", "worker": "w1", "startstops": ({"action": "transfer", "start": 100.5, "stop": 101.0},
                                                                {"action": "compute", "start": 101.0, "stop": 104.0})},
        {"key": "povray-def-1", "worker": "w2", "startstops": ({"action": "compute", "start": 102.0, "stop": 105.0},)},
        {"key": "povray-ghi-1", "worker": "w2", "startstops": ({"action": "compute", "start": 107.0, "stop": 108.0},)},
        {"key": "extract-x-1", "worker": "w1", "startstops": ({"action": "compute", "start": 100.0, "stop": 101.0},)},
    ]
    line = executor.timeline(stream, t0, 110.0)
    assert line["seconds"] == 10.0
    assert [t["key"] for t in line["tasks"]] == ["extract-x-1", "povray-abc-1", "povray-def-1", "povray-ghi-1"]
    pov = line["stages"]["povray"]
    # busy: [1, 5] and [7, 8] = 5 s; compute 3 + 3 + 1 = 7 s; the transfer is no compute
    assert pov == {"tasks": 3, "compute_s": 7.0, "busy_s": 5.0, "first_start": 1.0, "last_stop": 8.0}
    assert line["stages"]["extract"] == {"tasks": 1, "compute_s": 1.0, "busy_s": 1.0, "first_start": 0.0,
                                         "last_stop": 1.0}


@pytest.mark.cluster
@pytest.mark.blender
@pytest.mark.povray
def test_a_runs_timeline(tmp_path):
    args = ["--scenes", "spheres", "torus", "--methods", "exact", "--resolution", "32x24", "--quiet", "--no-report"]
    p = run([*args, "--out", str(tmp_path / "out"), "--timeline"], env=run_env(tmp_path))
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    line = json.loads((tmp_path / "out" / "timeline.json").read_text())
    counts = results(tmp_path / "out")["provenance"]["counts"]
    for stage in ("extract", "povray", "blender"):
        assert stage in line["stages"], line["stages"].keys()
    assert line["stages"]["povray"]["tasks"] == 2  # one POV-Ray run per scene
    assert counts["povray"]["rendered"] == 3 * 2  # three passes each
    for t in line["tasks"]:
        assert 0 <= t["start"] <= t["stop"] <= line["seconds"] + 1e-6, t
    for s in line["stages"].values():
        assert s["busy_s"] <= s["compute_s"] + 1e-9 and s["busy_s"] <= s["last_stop"] - s["first_start"] + 1e-9
    # the control: without the option there is none
    p = run([*args, "--out", str(tmp_path / "plain")], env=run_env(tmp_path))
    assert p.returncode == 0 and not (tmp_path / "plain" / "timeline.json").exists()
