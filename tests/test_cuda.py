"""The CUDA export and the GPU instruction-set cost, with NVIDIA's real compiler (its PyPI wheels; no GPU):
the header compiles for sm_75/86/89/90 with and without -use_fast_math and as host C++ (g++ and nvcc's
host pass), and there equals `eval`; `cost --gpu-isa --json` covers every method × target × mode, its
MUFU counts equal an independent compile of the exported header, its harness subtraction is exact on
programs of known size; the timing kernels compile; and our cubic-pow4 and cubic-pow8 beat exact on sm_90."""

import collections
import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from phong_approx.core import models
from phong_pipeline.bench import cost_gpu_isa, cost_gpu_timing
from phong_pipeline.shader_export import common, cuda, cuda_tools, tools
from test_shader_export import PROBE_N, PROBE_T, SAFE_PROBES, grid

TIERS = {"toolchain"}  # every test here (tests/tiers.py)

REPO = Path(__file__).resolve().parents[1]
EXE = REPO / ".venv" / "bin" / "phong-approx"
TARGETS = ("sm_75", "sm_86", "sm_89", "sm_90")


def _own_kernels(methods) -> str:
    """Not cost_gpu_isa's harness: one kernel per method with scalar arguments (a different shape)."""
    src = cuda.export(methods)
    for m in methods:
        fn = common.function_name(m.id)
        src += f'extern "C" __global__ void own_{fn}(float t, float n, float* o) {{ o[threadIdx.x] = {fn}(t, n * threadIdx.x); }}\n'
    return src


@pytest.fixture(scope="module")
def own_sass(tmp_path_factory):
    """{mode: {arch: {function: [opcodes]}}} of _own_kernels for the four targets, both modes."""
    d = tmp_path_factory.mktemp("own")
    methods = list(models.METHODS.values())
    return {mode: cost_gpu_isa.parse_sass(cuda_tools.sass(cuda_tools.fatbin(_own_kernels(methods), TARGETS, mode,
                                                                             d / f"{mode}.fatbin")))
            for mode in cuda_tools.MODES}


def test_cuda_header_compiles_for_every_target_in_both_modes(own_sass):
    for mode in ("fast_math", "ieee"):
        assert sorted(own_sass[mode]) == sorted(TARGETS)
        for arch in TARGETS:
            assert {f"own_{common.function_name(m)}" for m in models.METHODS} <= set(own_sass[mode][arch])
    # the header's own shape: __host__ __device__ under nvcc, one function per method
    src = cuda.export()
    assert src.count("PHONG_APPROX_FN float phong_approx_") == len(models.METHODS) + src.count("PHONG_APPROX_FN float phong_approx_safe_")
    assert "#define PHONG_APPROX_FN __host__ __device__ static inline" in src
    # fast math really is another maths mode: exact's powf is two MUFU and no branch in it, branches without it
    ex = {mode: collections.Counter(map(cost_gpu_isa.base, own_sass[mode]["sm_90"]["own_phong_approx_exact"]))
          for mode in own_sass}
    assert ex["fast_math"]["MUFU"] == 2 and ex["fast_math"]["BRA"] == 0
    assert ex["ieee"]["BRA"] > 0 and sum(ex["ieee"].values()) > 3 * sum(ex["fast_math"].values())


@pytest.mark.parametrize("compiler", ["g++", "nvcc"])
def test_cuda_functions_on_the_host_equal_eval(compiler):
    t, n = grid()
    got = cuda_tools.host_eval(None, t, n, compiler)
    c = tools.c_eval(None, t, n)
    for m in models.METHODS:
        want = models.evaluate(m, t, n, np.float32)
        ref = models.evaluate(m, t.astype(np.float64), n.astype(np.float64))
        assert np.array_equal(got[m], c[m]), m  # the same source as the C export: bit-equal to it
        assert np.max(np.abs(got[m] - ref)) <= 1e-6, (m, float(np.max(np.abs(got[m] - ref))))
        assert np.max(np.abs(got[m] - want)) <= 1e-6, m
    # the safe semantics where they decide (log2 of <= 0, division by 0, ...): numpy's values
    probes = cuda_tools.host_eval(SAFE_PROBES, PROBE_T, PROBE_N, compiler)
    for m in SAFE_PROBES:
        np.testing.assert_array_equal(probes[m.id], models.evaluate(m, PROBE_T, PROBE_N, np.float32), err_msg=m.id)


def test_cuda_host_eval_sees_a_wrong_coefficient():
    """Positive control for the comparison above: one refit coefficient off by 1e-4 is caught."""
    t, n = grid()
    good = models.get("refit-3")
    ops = tuple(models.Op(o.out, o.op, tuple(a * (1 + 1e-4) if a == 0.3464465 else a for a in o.args)) for o in good.ops)
    bad = models.Method("refit-3", good.title, ops, good.output)
    assert ops != good.ops
    got = cuda_tools.host_eval([bad], t, n)["refit-3"]
    assert np.max(np.abs(got - models.evaluate(good, t.astype(np.float64), n.astype(np.float64)))) > 1e-6


@pytest.fixture(scope="module")
def isa(tmp_path_factory):
    out = tmp_path_factory.mktemp("isa")
    (out / "cost.json").write_text("{}")  # a full cost result there is not overwritten by --gpu-isa
    p = subprocess.run([str(EXE), "cost", "--gpu-isa", "--json", "--out", str(out)], capture_output=True, text=True,
                       timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    res = json.loads(p.stdout)
    assert json.loads((out / "gpu_isa.json").read_text()) == res and (out / "cost.json").read_text() == "{}"
    assert not (out / "cost_error.png").exists()
    return res


def test_gpu_isa_json_has_every_method_target_and_mode(isa):
    assert set(TARGETS) <= set(isa["gpu_isa"]["targets"]) and isa["gpu_isa"]["modes"] == ["fast_math", "ieee"]
    assert [r["id"] for r in isa["methods"]] == list(models.METHODS)
    assert isa["gpu_timing"] is None and "no timing" in isa["gpu_timing_reason"]
    for r in isa["methods"]:
        assert r["ours"] is models.get(r["id"]).ours
        assert set(r["gpu_isa"]) == set(isa["gpu_isa"]["targets"])
        for arch, modes in r["gpu_isa"].items():
            assert set(modes) == {"fast_math", "ieee"}
            for mode, row in modes.items():
                cls = sum(row[k] for k in ("fp32", "mufu", "integer", "compare_select", "conversion", "branches", "other"))
                assert row["instructions"] == cls > 0, (r["id"], arch, mode)
                # the throughput model, recomputed: fp32 64/128 per clock per SM, MUFU and conversions 16,
                # integer + compare/select 64; one issue slot per instruction; 4 sub-partitions
                fp32 = 2 if arch == "sm_75" else 1
                want = max(row["instructions"], fp32 * row["fp32"], 8 * row["mufu"], 8 * row["conversion"],
                           2 * (row["integer"] + row["compare_select"]))
                assert row["cycles"] == want, (r["id"], arch, mode)
                ex = isa["methods"][0]["gpu_isa"][arch][mode]["cycles"]
                assert row["ratio_to_exact"] == pytest.approx(row["cycles"] / ex)


def test_gpu_isa_mufu_counts_equal_an_independent_compile(isa, own_sass):
    for r in isa["methods"]:
        fn = f"own_{common.function_name(r['id'])}"
        for arch in TARGETS:
            for mode in ("fast_math", "ieee"):
                mufu = sum(1 for o in own_sass[mode][arch][fn] if o.startswith("MUFU"))
                assert r["gpu_isa"][arch][mode]["mufu"] == mufu, (r["id"], arch, mode)
    by = {r["id"]: r["gpu_isa"]["sm_90"]["fast_math"] for r in isa["methods"]}
    assert by["exact"]["mufu"] == 2 and by["lyon"]["mufu"] == 0 and by["refit-2"]["mufu"] == 1


def test_gpu_isa_subtracts_exactly_the_harness():
    """Programs of known size: one add is 1 FADD, add then multiply 2 instructions, on every target."""
    add = models.Method("probe-add", "t + n", (models.Op("y", "add", ("t", "n")),), "y")
    two = models.Method("probe-two", "(t + n)·t", (models.Op("a", "add", ("t", "n")), models.Op("y", "mul", ("a", "t"))), "y")
    res = cost_gpu_isa.measure([models.get("exact"), add, two], TARGETS)["methods"]
    for arch in TARGETS:
        for mode in ("fast_math", "ieee"):
            assert res["probe-add"][arch][mode]["opcodes"] == {"FADD": 1}, (arch, mode)
            assert res["probe-add"][arch][mode]["skeleton_unmatched"] == 0
            assert res["probe-two"][arch][mode]["instructions"] == 2 and res["probe-two"][arch][mode]["fp32"] == 2
    # positive control: without the subtraction the kernel's index, loads and store would be counted
    raw = cost_gpu_isa.parse_sass(cuda_tools.sass(cuda_tools.fatbin(
        cost_gpu_isa.kernels_source([add]), ["sm_90"], "fast_math", Path(__import__("tempfile").mkdtemp()) / "k.fatbin")))
    assert len(raw["sm_90"][cost_gpu_isa.kernel_name("phong_approx_probe_add")]) > 5


def test_ours_cubic_pow4_beats_exact_on_sm90_fast_math(isa):
    """The issue's target: ≤ 0.75× exact's sm_90 fast-math cycles by the bottleneck count (its error
    ≤ 1e-3 is tests/test_fit.py::test_cubic_pow4_target_against_double_pow)."""
    by = {r["id"]: r for r in isa["methods"]}
    ours = by["cubic-pow4"]
    assert ours["ours"] and ours["max_abs_error"] <= 1e-3
    f, ex = ours["gpu_isa"]["sm_90"]["fast_math"], by["exact"]["gpu_isa"]["sm_90"]["fast_math"]
    assert f["mufu"] == 1 and ex["mufu"] == 2 and ex["bottleneck"] == "mufu"
    assert f["cycles"] <= 0.75 * ex["cycles"], (f, ex)
    assert f["cycles"] <= 0.6 * ex["cycles"], (f, ex)  # the stretch target too
    # its clamp is the last multiply's .SAT: no instruction of its own
    assert "FMNMX" not in f["opcodes"] or f["opcodes"]["FMNMX"] == 1, f["opcodes"]
    # and of the accurate methods (≤ 1e-2) it is the cheapest on every target in fast math
    for arch in TARGETS:
        acc = {r["id"]: r["gpu_isa"][arch]["fast_math"]["cycles"] for r in isa["methods"]
               if r["max_abs_error"] <= 1e-2 and r["id"] != "exact"}
        assert min(acc, key=acc.get) == "cubic-pow4", (arch, acc)


def test_ours_cubic_pow8_within_1e4_at_most_0_75_of_exact_on_sm90_fast_math(isa, own_sass):
    """The ≤ 1e-4 method: ≤ 0.75× exact's sm_90 fast-math cycles by the bottleneck count, one MUFU (the
    log2) against pow's two; its error ≤ 1e-4 is tests/test_fit.py::test_cubic_pow8_target_against_double_pow.
    Of the methods within 1e-4 it is the cheapest on every target but exact; cubic-pow4 (cheaper) is not
    within 1e-4."""
    by = {r["id"]: r for r in isa["methods"]}
    ours, ex = by["cubic-pow8"], by["exact"]
    assert ours["ours"] and ours["max_abs_error"] <= 1e-4 < by["cubic-pow4"]["max_abs_error"]
    f, e = ours["gpu_isa"]["sm_90"]["fast_math"], ex["gpu_isa"]["sm_90"]["fast_math"]
    assert f["mufu"] == 1 and e["mufu"] == 2 and e["bottleneck"] == "mufu" and f["bottleneck"] == "issue"
    assert f["cycles"] <= 0.75 * e["cycles"], (f, e)
    # positive control: the bound fails a program two squarings longer (cubic-pow8's ops, then y⁴), compiled
    # and counted the same way
    m8 = models.get("cubic-pow8")
    longer = models.Method("probe-pow32", "cubic-pow8 to the 4th", m8.ops + (
        models.Op("q1", "mul", (m8.output, m8.output)), models.Op("q2", "mul", ("q1", "q1"))), "q2")
    got = cost_gpu_isa.measure([models.get("exact"), longer], ["sm_90"], ["fast_math"])["methods"]
    assert got["exact"]["sm_90"]["fast_math"]["cycles"] == e["cycles"]
    assert got["probe-pow32"]["sm_90"]["fast_math"]["cycles"] == f["cycles"] + 2 > 0.75 * e["cycles"]
    # an independent compile of the header (scalar-argument kernels) has the same MUFU and three squarings
    own = collections.Counter(map(cost_gpu_isa.base, own_sass["fast_math"]["sm_90"]["own_phong_approx_cubic_pow8"]))
    assert own["MUFU"] == 1 and own["FMUL"] >= 4
    # two instructions more than cubic-pow4: its third squaring, and the clamp, which an FFMA with an
    # immediate addend (Horner in x ends with + a0) does not carry as .SAT, so it is an FADD.SAT of its own
    assert f["instructions"] == by["cubic-pow4"]["gpu_isa"]["sm_90"]["fast_math"]["instructions"] + 2
    for arch in TARGETS:
        within = {r["id"]: r["gpu_isa"][arch]["fast_math"]["cycles"] for r in isa["methods"]
                  if r["max_abs_error"] <= 1e-4 and r["id"] != "exact"}
        assert min(within, key=within.get) == "cubic-pow8", (arch, within)


def test_timing_kernels_compile_and_no_gpu_gives_the_reason(tmp_path):
    methods = list(models.METHODS.values())
    src = cost_gpu_timing.timing_source(methods)
    for mode in ("fast_math", "ieee"):
        fns = cost_gpu_isa.parse_sass(cuda_tools.sass(cuda_tools.fatbin(src, TARGETS, mode, tmp_path / f"{mode}.fatbin")))
        for arch in TARGETS:
            names = {cost_gpu_timing.kernel_name(common.function_name(m.id)) for m in methods}
            assert names | {cost_gpu_timing.kernel_name("harness")} <= set(fns[arch])
            # the loop is in the kernel: each method's function is evaluated PER_THREAD times, not folded away
            assert any(o.startswith("MUFU") for o in fns[arch][cost_gpu_timing.kernel_name("phong_approx_exact")])
    cu, arch = cost_gpu_timing.device()
    res, reason = cost_gpu_timing.measure(methods[:2], "fast_math", repeats=3, elements=1 << 24)
    if cu is None:  # this machine: no driver or no device, and the result says so
        assert res is None and re.search(r"libcuda|no (usable )?CUDA device|reports no device", reason), reason
    else:  # a machine with a GPU: the timing runs
        assert reason is None and res["elements"] >= 1 << 24
        assert all(v["ns"] > 0 for v in res["methods"].values())
