"""`phong-approx cost` runs end to end on tiny sizes (real GL, real cc, real SPIR-V tools, real Cycles)
and gives the documented structure with sane values; the cost-versus-error chart and its Pareto front.
No timing is asserted: the figures are a benchmark's, not a test's."""

import json
import math
import re
import subprocess
from pathlib import Path

import pytest
from phong_approx.core import models
from phong_pipeline.bench import cost_gpu_timing
from phong_pipeline.client import report
from phong_pipeline.study import analysis

TIERS = {"blender", "toolchain"}  # every test here (tests/tiers.py)

REPO = Path(__file__).resolve().parents[1]
EXE = REPO / ".venv" / "bin" / "phong-approx"
TINY = ["--evaluations", "65536", "--repeats", "5", "--cycles-size", "24", "--cycles-lights", "2",
        "--cycles-repeats", "1"]


@pytest.fixture(scope="module")
def cost(tmp_path_factory):
    out = tmp_path_factory.mktemp("cost")
    p = subprocess.run([str(EXE), "cost", "--json", "--out", str(out), *TINY], capture_output=True, text=True,
                       timeout=900)
    assert p.returncode == 0, p.stderr[-4000:]
    return json.loads(p.stdout), out


def test_cost_json_structure_and_values(cost):
    res, out = cost
    assert json.loads((out / "cost.json").read_text()) == res
    assert isinstance(res["device"], str) and res["device"]
    ids = [r["id"] for r in res["methods"]]
    assert ids == list(models.METHODS)  # all ten, exact first
    for r in res["methods"]:
        for k in ("glsl_ns", "c_ns"):
            assert math.isfinite(r[k]) and 0 < r[k] < 1e4, (r["id"], k, r[k])
            assert len(r["repeats"][k]) == 5
        assert r["cycles_render_cpu_s"] > 0 and math.isfinite(r["cycles_s"])
        assert isinstance(r["spirv_ops"], int) and r["spirv_ops"] > 0
        assert 0 <= r["spirv_transcendental"] <= r["spirv_ops"]
        assert set(r["ratio_to_exact"]) == {"glsl_ns", "c_ns", "spirv_ops", "cycles_s"}
        assert r["ratio_to_exact"]["glsl_ns"] == pytest.approx(r["glsl_ns"] / res["methods"][0]["glsl_ns"])
        assert r["max_abs_error"] == pytest.approx(analysis.max_abs_error(r["id"])[0])
    by = {r["id"]: r for r in res["methods"]}
    assert all(v == 1.0 for v in by["exact"]["ratio_to_exact"].values() if v is not None)
    # the SPIR-V counts follow the programs: one transcendental per log2/exp2/pow/sqrt/cos/acos op
    for mid, r in by.items():
        want = sum(models.OP_KIND[o.op] in ("log2", "exp2", "pow", "sqrt", "trig") for o in models.get(mid).ops)
        assert r["spirv_transcendental"] == want, mid
    assert by["schlick"]["spirv_division"] == 1 and by["exact"]["spirv_division"] == 0
    # more segments, more instructions; the bare pow is 2 instructions (max and pow)
    assert by["refit-2"]["spirv_ops"] < by["refit-3"]["spirv_ops"] < by["refit-4"]["spirv_ops"]
    assert by["exact"]["unguarded"]["spirv_ops"] == 2
    assert (out / "cost_error.png").stat().st_size > 10_000
    # the GPU instruction-set cost is part of the full cost (tests/test_cuda.py checks its figures)
    if cost_gpu_timing.device()[0] is None:  # no CUDA device here: no timing, and the reason
        assert res["gpu_timing"] is None and re.search(r"libcuda|no (usable )?CUDA device|reports no device",
                                                       res["gpu_timing_reason"]), res["gpu_timing_reason"]
    else:  # a machine with a GPU: every method timed
        assert res["gpu_timing_reason"] is None and res["gpu_timing"]
    for r in res["methods"]:
        assert r["ours"] is models.get(r["id"]).ours
        assert set(r["gpu_isa"]) == set(res["gpu_isa"]["targets"]) >= {"sm_75", "sm_86", "sm_89", "sm_90"}
        assert all(set(v) == {"fast_math", "ieee"} for v in r["gpu_isa"].values())
    labels = [label for label, _ in report.cost_panels(res)]
    assert len(labels) == 4 + len(res["gpu_isa"]["targets"]) and "sm_90 SASS cycles (fast math)" in labels


def test_cost_bad_options():
    p = subprocess.run([str(EXE), "cost", "--methods", "nope"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "nope" in p.stderr and "--methods" in p.stderr
    p = subprocess.run([str(EXE), "cost", "--repeats", "0"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "--repeats" in p.stderr


def test_pareto_front():
    pts = [("exact", 1.0, 0.0), ("a", 0.5, 0.1), ("b", 0.6, 0.2), ("c", 0.4, 0.3), ("d", 0.5, 0.1)]
    # b is beaten by a (cheaper and better); a and d tie, so neither beats the other
    assert report.pareto_front(pts) == ["exact", "a", "c", "d"]


def test_report_entry_for_the_cost_chart(cost, tmp_path):
    # write_report adds this entry to its plots (the template shows every plot) when out/cost.json exists
    _res, out = cost
    entry = report.cost_plot(tmp_path / "plots", out / "cost.json")
    assert [e["file"] for e in entry] == ["cost_error.png"] and "Pareto" in entry[0]["caption"]
    assert (tmp_path / "plots" / "cost_error.png").stat().st_size > 10_000
    # without a cost.json there is no such chart, and a broken one is a warning, not a failure
    assert report.cost_plot(tmp_path, tmp_path / "cost.json") == []
    (tmp_path / "cost.json").write_text("{not json")
    assert report.cost_plot(tmp_path, tmp_path / "cost.json") == []
