"""`phong-approx choose`: the cheapest method within an error budget by the project's own cost table,
exact at 0; the llvmpipe/c figures come from a `cost` result; bad input is a message and exit 2."""

import json
import subprocess
from pathlib import Path

import pytest
from phong_approx.core import advice, models
from phong_pipeline.bench import cost_gpu_isa
from phong_pipeline.commands import choose as cmd_choose
from phong_pipeline.study import analysis

REPO = Path(__file__).resolve().parents[1]
EXE = REPO / ".venv" / "bin" / "phong-approx"


def _choose(*args):
    p = subprocess.run([str(EXE), "choose", *args], capture_output=True, text=True, timeout=600)
    return p.returncode, p.stdout, p.stderr


@pytest.fixture(scope="module")
def errors():
    return {m: analysis.max_abs_error(m)[0] for m in models.METHODS}


@pytest.mark.toolchain
def test_choose_on_sm90_is_the_cheapest_within_the_budget(errors):
    # choose's default mode (fast_math) alone: each `choose --target sm_90` compiles every method with nvcc
    cyc = {m: a["sm_90"]["fast_math"]["cycles"]
           for m, a in cost_gpu_isa.measure(list(models.METHODS.values()), ["sm_90"], ["fast_math"])["methods"].items()}
    chosen = {}
    for budget in (0.0, 1e-4, 1e-3, 0.2, 1.0):
        ok = [m for m in models.METHODS if errors[m] <= budget]
        want = min(ok, key=lambda m: (cyc[m], errors[m]))
        rc, out, err = _choose("--max-error", str(budget), "--target", "sm_90", "--json")
        assert rc == 0, err
        res = chosen[budget] = json.loads(out)
        assert set(res) >= {"method", "max_abs_error", "cost", "ratio_to_exact", "target"}
        assert res["method"] == want and res["target"] == "sm_90" and res["cost"] == cyc[want], (budget, res)
        assert res["ratio_to_exact"] == pytest.approx(cyc[want] / cyc["exact"])
        assert res["max_abs_error"] == pytest.approx(errors[want]) and res["max_abs_error"] <= budget
    # the answers themselves, as docs/cost.md gives them: exact at 0, ours at 1e-3, ...
    assert chosen[0.0]["method"] == "exact"
    assert chosen[1e-3]["method"] == "cubic-pow4"
    assert chosen[1e-4]["method"] == "cubic-pow8"


def _table(tmp_path, device, values):
    rows = [{"id": m, "glsl_ns": v, "c_ns": 10 * v} for m, v in values.items()]
    f = tmp_path / "cost.json"
    f.write_text(json.dumps({"device": device, "methods": rows}))
    return f


def test_choose_from_a_cost_table(tmp_path, errors):
    # a made-up table: refit-2 cheapest of all, schlick cheaper than exact; cubic-pow4 not in the table
    vals = {m: 2.0 for m in models.METHODS if m != "cubic-pow4"}
    vals.update({"exact": 1.5, "refit-2": 0.5, "schlick": 1.0, "lyon": 0.4})
    f = _table(tmp_path, "llvmpipe (LLVM 15.0.6, 256 bits)", vals)
    res = cmd_choose.choose(0.02, "llvmpipe", cost_file=str(f))
    assert res["method"] == "refit-2" and res["cost"] == 0.5 and res["ratio_to_exact"] == pytest.approx(0.5 / 1.5)
    assert res["not_in_table"] == ["cubic-pow4"]
    assert cmd_choose.choose(0.0, "c", cost_file=str(f))["method"] == "exact"
    assert cmd_choose.choose(1.0, "c", cost_file=str(f))["method"] == "lyon"  # error 0.34, 4 ns
    assert cmd_choose.choose(0.25, "c", cost_file=str(f))["method"] == "refit-2"  # lyon (0.34) is out
    # the shipped, measured table is the default
    rc, out, err = _choose("--max-error", "0.01", "--target", "llvmpipe", "--json")
    assert rc == 0, err
    res = json.loads(out)
    shipped = {r["id"]: r for r in json.loads(advice.COST_TABLE.read_text())["methods"]}
    ok = [m for m in shipped if "glsl_ns" in shipped[m] and errors[m] <= 0.01]  # cubic-pow8 has GPU figures only
    assert res["method"] == min(ok, key=lambda m: (shipped[m]["glsl_ns"], errors[m]))


def test_choose_on_a_gpu_target_from_a_cost_table(tmp_path, errors):
    # made-up SASS figures: schlick the cheapest of all, refit-2 next, exact dearest; ieee the other way round
    fast = {m: 20.0 for m in models.METHODS}
    fast.update({"exact": 30.0, "schlick": 5.0, "refit-2": 8.0})
    rows = [{"id": m, "gpu_isa": {"sm_90": {"fast_math": {"cycles": v}, "ieee": {"cycles": 100.0 - v}}}}
            for m, v in fast.items()]
    f = tmp_path / "cost.json"
    f.write_text(json.dumps({"device": "x", "methods": rows}))
    for budget, mode, costs in ((1.0, "fast_math", fast), (0.05, "fast_math", fast), (0.05, "ieee", None)):
        costs = costs or {m: 100.0 - v for m, v in fast.items()}
        want = min((m for m in costs if errors[m] <= budget), key=lambda m: (costs[m], errors[m]))
        res = cmd_choose.choose(budget, "sm_90", mode, cost_file=str(f))
        assert res["method"] == want and res["cost"] == costs[want], (budget, mode, res)
        assert res["ratio_to_exact"] == pytest.approx(costs[want] / costs["exact"]) and mode in res["source"]
    assert cmd_choose.choose(1.0, "sm_90", cost_file=str(f))["method"] == "schlick"  # error 0.2: within 1
    assert cmd_choose.choose(0.05, "sm_90", cost_file=str(f))["method"] == "refit-2"  # schlick is out
    with pytest.raises(cmd_choose.UsageError, match="no figure for exact on sm_86"):
        cmd_choose.choose(1.0, "sm_86", cost_file=str(f))


def test_choose_bad_input(tmp_path):
    f = _table(tmp_path, "NVIDIA GeForce RTX 4090/PCIe/SSE2", {m: 1.0 for m in models.METHODS})
    for args, words in ((["--max-error", "-1", "--target", "sm_90"], "--max-error"),
                        (["--max-error", "nan", "--target", "sm_90"], "--max-error"),
                        (["--max-error", "0.1", "--target", "vulkan"], "--target 'vulkan'"),
                        (["--max-error", "0.1", "--target", "sm_91"], "does not compile for it"),
                        (["--max-error", "0.1", "--target", "c", "--cost", str(tmp_path / "none.json")], "no such file"),
                        (["--max-error", "0.1", "--target", "llvmpipe", "--cost", str(f)], "not llvmpipe")):
        rc, _out, err = _choose(*args)
        assert rc == 2 and words in err, (args, err)
    (tmp_path / "bad.json").write_text("{not json")
    rc, _out, err = _choose("--max-error", "0.1", "--target", "c", "--cost", str(tmp_path / "bad.json"))
    assert rc == 2 and "bad.json" in err and "not a `phong-approx cost` result" in err
