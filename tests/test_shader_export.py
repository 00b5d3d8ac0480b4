"""`phong-approx export`: the four languages compile or validate with the outside tools, and the C and
GLSL functions give the numpy evaluator's values (C compiled and run; GLSL on Mesa's llvmpipe
through EGL; MaterialX's own generated GLSL in the same harness)."""

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from phong_approx.core import models
from phong_pipeline import shader_export
from phong_pipeline.shader_export import common, gl, mtlx, precision, tools

REPO = Path(__file__).resolve().parents[1]
EXE = REPO / ".venv" / "bin" / "phong-approx"
IDS = list(models.METHODS)


def grid(size=64):
    """The node-group proof's (cos γ, n) grid (tests/blender/render_specular_grid.py), float32:
    cos = 1 − 1.25·s² (1 down to −0.25), n = 2^(11·r − 1) (0.5 to 1024)."""
    f32 = np.float32
    s = np.arange(size, dtype=f32) / f32(size - 1)
    cos = f32(1.0) - (s * s) * f32(1.25)
    n = np.exp2(np.arange(size, dtype=f32) / f32(size - 1) * f32(11.0) + f32(-1.0)).astype(f32)
    t, nn = np.meshgrid(cos, n)
    return t.ravel(), nn.ravel()


def ref64(m, t, n):
    return models.evaluate(m, t.astype(np.float64), n.astype(np.float64))


# single-op programs where the safe semantics decide the result (log2 of ≤ 0, division by 0, sqrt of
# a negative, acos out of [-1, 1], pow of a negative or zero base), for every language
SAFE_PROBES = [models.Method(f"probe-{op}", op, (models.Op("y", op, ("t", "n")[: models.OP_ARITY[op]]),), "y")
               for op in ("log2", "div", "sqrt", "acos", "pow")]
PROBE_T = np.array([-2.0, -1.5, -1.0, -0.0, 0.0, 0.25, 1.0, 1.5, 3.0, -3.0, 0.0, -2.0], dtype=np.float32)
PROBE_N = np.array([2.0, 0.5, 3.0, 1.0, 0.0, 0.0, 0.0, -1.0, 2.5, 3.0, -2.0, -1.0], dtype=np.float32)


@pytest.fixture(scope="module")
def ctx():
    c = gl.context()
    yield c
    c.release()


def test_one_function_per_method_with_title_reference_and_error():
    errs = common.max_errors(list(models.METHODS.values()))
    for lang in ("c", "glsl", "hlsl"):
        src = shader_export.export(lang)
        assert src.isascii()
        names = re.findall(r"^(?:static inline )?float (phong_approx_\w+)\(float cos_gamma, float n\)$", src, re.M)
        assert names == [common.function_name(m) for m in IDS], lang
        for m in models.METHODS.values():
            assert f"{common.ascii_text(m.title)} ({m.id})" in src
            assert f"Reference: {common.ascii_text(m.reference)}" in src
            assert f": {errs[m.id]:.4g} */" in src, (lang, m.id)
    assert not re.search(r"^\s*#version", shader_export.export("glsl"), re.M)
    assert common.function_name("refit-3") == "phong_approx_refit_3"
    with pytest.raises(ValueError):
        common.function_name("x; system()")


def test_c_compiles_with_werror_and_equals_numpy():
    t, n = grid()
    got = tools.c_eval(None, t, n)
    assert list(got) == IDS
    worst = {m: float(np.abs(got[m] - ref64(m, t, n)).max()) for m in IDS}
    print("\nC: max |C − numpy float64|:", worst)
    assert max(worst.values()) <= 1e-6, worst
    # bit-equal to numpy's float32 evaluation where no libm transcendental is involved
    for m in ("schlick", "lyon"):
        assert np.array_equal(got[m], models.evaluate(m, t, n, dtype=np.float32)), m


def test_c_rejects_a_warning():
    # the -Werror build is real: an unused variable in a generated file would fail it
    with pytest.raises(tools.ToolError, match="Werror|unused"):
        tools.compile_c(shader_export.export("c", ["exact"]) + "int main(void) { int unused; return 0; }\n",
                        Path("/tmp") / "phong_werror_probe")


def test_safe_semantics_in_c_and_glsl(ctx):
    want = {m.id: models.evaluate(m, PROBE_T, PROBE_N, dtype=np.float64) for m in SAFE_PROBES}
    got_c = tools.c_eval(SAFE_PROBES, PROBE_T, PROBE_N)
    got_gl = gl.evaluate_methods(ctx, SAFE_PROBES, PROBE_T, PROBE_N)
    for m in SAFE_PROBES:
        w = want[m.id]
        bound = precision.allowed_error(m, PROBE_T, PROBE_N)  # GLSL's acos may be 1e-4 off, within its spec
        for name, got, tol in (("C", got_c[m.id], 1e-6), ("GLSL", got_gl[m.id], bound)):
            assert np.array_equal(np.isinf(got), np.isinf(w)), (name, m.id, got, w)
            assert np.array_equal(np.sign(got), np.sign(w)), (name, m.id, got, w)
            fin = np.isfinite(w)
            assert not np.isnan(got).any(), (name, m.id, got)
            assert np.all(np.abs(got[fin] - w[fin]) <= (tol if np.isscalar(tol) else tol[fin]) + 1e-5 * np.abs(w[fin])), \
                (name, m.id, got, w)
    # positive control: the bare built-ins (the exports without their guards) do give NaN here
    src = shader_export.glsl.export(SAFE_PROBES, {}, safe=False)
    raw = gl.evaluate(ctx, src, common.function_name("probe-log2"), PROBE_T, PROBE_N)
    assert not np.array_equal(raw, want["probe-log2"].astype(np.float32))


@pytest.mark.toolchain
def test_glsl_compiles_with_glslang_and_matches_numpy_on_llvmpipe(ctx):
    tools.glslang(tools.shader_using_all("glsl", None), "frag")  # GLSL 3.30
    t, n = grid()
    got = gl.evaluate_methods(ctx, None, t, n)
    worst = {}
    for m in IDS:
        err = np.abs(got[m] - ref64(m, t, n))
        tol = precision.allowed_error(m, t, n)
        worst[m] = (float(err.max()), float((err / tol).max()))
        assert np.all(err <= tol), (m, float(err.max()))
        # and where GLSL's built-ins are exact (no transcendental: Schlick, Lyon) to float32 rounding
        if not any(models.OP_KIND[o.op] in ("log2", "exp2", "pow", "trig", "sqrt") for o in models.get(m).ops):
            assert err.max() <= 1e-6, m
    print(f"\nGLSL on {gl.renderer(ctx)}: max |GLSL − numpy| (fraction of the GLSL-spec bound):", worst)


def test_the_glsl_bound_catches_a_wrong_coefficient(ctx):
    # positive control for the tolerance: refit-3 with one coefficient off by 1e-4 fails it
    m = models.get("refit-3")
    ops = tuple(models.Op(o.out, o.op, (o.args[0] + 1e-4, *o.args[1:])) if o.out == "q0a" else o for o in m.ops)
    wrong = models.Method("refit-3-wrong", m.title, ops, m.output)
    t, n = grid()
    got = gl.evaluate_methods(ctx, [wrong], t, n)[wrong.id]
    assert np.any(np.abs(got - ref64("refit-3", t, n)) > precision.allowed_error("refit-3", t, n))


@pytest.mark.toolchain
def test_hlsl_compiles_to_spirv_with_glslang_hlsl_front_end(tmp_path):
    spv = tmp_path / "hlsl.spv"
    src = tools.shader_using_all("hlsl", None)
    out = tools.glslang(src, "frag", out_spv=spv, hlsl_front_end=True)
    assert out.stat().st_size > 1000
    tools.spirv_opt(spv, tmp_path / "opt.spv")
    # the HLSL front end really parses it: a GLSL-only spelling is rejected
    with pytest.raises(tools.ToolError):
        tools.glslang(src.replace("fmod(b, 2.0)", "mod(b, 2.0)"), "frag", hlsl_front_end=True)


@pytest.mark.toolchain
def test_hlsl_through_spirv_matches_numpy_on_llvmpipe(ctx):
    # the HLSL export, compiled by glslang's HLSL front end, run as SPIR-V (GL_ARB_gl_spirv) on the GL device
    t, n = grid()
    worst = {}
    for m in IDS:
        got = gl.evaluate_spirv(ctx, tools.hlsl_spirv([m], common.function_name(m)), t, n)
        err = np.abs(got - ref64(m, t, n))
        worst[m] = float(err.max())
        assert np.all(err <= precision.allowed_error(m, t, n)), (m, worst[m])
    print(f"\nHLSL (SPIR-V) on {gl.renderer(ctx)}: max |HLSL − numpy|:", worst)
    # the safe semantics survive the HLSL spelling too (fmod, asfloat)
    for m in SAFE_PROBES:
        got = gl.evaluate_spirv(ctx, tools.hlsl_spirv([m], common.function_name(m.id)), PROBE_T, PROBE_N)
        w = models.evaluate(m, PROBE_T, PROBE_N)
        assert np.array_equal(np.isinf(got), np.isinf(w)) and not np.isnan(got).any(), (m.id, got, w)
        fin = np.isfinite(w)
        tol = precision.allowed_error(m, PROBE_T, PROBE_N)[fin] + 1e-5 * np.abs(w[fin])
        assert np.all(np.abs(got[fin] - w[fin]) <= tol), (m.id, got, w)


def test_materialx_validates_and_generates_glsl_and_osl():
    lib = mtlx.stdlib()
    doc = mtlx.document()
    assert mtlx.check(doc, lib) == []
    nds = [nd.getName() for nd in mtlx.own_nodedefs(doc)]
    assert nds == [f"ND_phong_approx_{m.replace('-', '_')}_float" for m in IDS]
    for nd in mtlx.own_nodedefs(doc):
        assert [i.getName() for i in nd.getInputs()] == ["cos_gamma", "n"]
        assert [(o.getName(), o.getType()) for o in nd.getOutputs()] == [("out", "float")]
        assert doc.getNodeGraph(nd.getName().replace("ND_", "NG_", 1)).getNodeDefString() == nd.getName()
    for target in ("glsl", "osl"):
        code = mtlx.generate(doc, target, lib)
        assert list(code) == nds
        for name, src in code.items():
            assert f"void NG_{name[3:]}(float cos_gamma, float n, " in src, (target, name)
    # positive control: a node of no stdlib category is reported (validate() alone accepts it)
    bad = mtlx.document(["exact"])
    bad.getNodeGraphs()[0].addNode("no_such_node", "oops", "float")
    assert any("no_such_node" in p for p in mtlx.check(bad, lib))
    # the exported file reads back as the same document
    import MaterialX as mx

    back = mx.createDocument()
    mx.readFromXmlString(back, shader_export.export("mtlx"))
    assert mtlx.check(back, lib) == []


def mx_glsl_function(pixel_source: str) -> str:
    """The functions of a MaterialX-generated pixel shader, for inclusion in the compute harness:
    its #version, uniforms, stage inputs/outputs and main() removed."""
    assert "VertexData" not in pixel_source  # a float graph reads no geometry
    body = pixel_source[: pixel_source.index("\nvoid main()")]
    keep = [ln for ln in body.splitlines()
            if not re.match(r"^\s*(#version|uniform\s|out\s|in\s|layout\s*\()", ln)]
    return "\n".join(keep) + "\n"


def test_materialx_constants_survive_its_generators_six_decimals():
    # MaterialX's generators print constants as "%f": 2^-100 (eq. (2)'s clamp) would become 0.000000
    assert f"{models.T_MIN:.6f}" == "0.000000" and not mtlx.printable(models.T_MIN)
    consts = {a for m in models.METHODS.values() for o in m.ops for a in o.args if not isinstance(a, str)}
    consts |= {mtlx.LOG2E, mtlx.LN2, mtlx.FLT_MAX}
    assert any(not mtlx.printable(c) for c in consts)
    for c in consts:
        num, den = mtlx.exact_ratio(c)
        assert mtlx.printable(num) and mtlx.printable(den), c
        assert np.float32(num) / np.float32(den) == np.float32(c), c


def test_materialx_generated_glsl_matches_numpy_on_llvmpipe(ctx):
    lib = mtlx.stdlib()
    doc = mtlx.document()
    code = mtlx.generate(doc, "glsl", lib)
    assert "1267650600228229401496703205376.0" in code[mtlx.nodedef_name("refit-3")]  # 2^100: T_MIN = 1 / 2^100
    t, n = grid()
    worst = {}
    for m in IDS:
        nd = mtlx.nodedef_name(m)
        fn = "NG_" + nd[3:]
        funcs = mx_glsl_function(code[nd])
        funcs += f"float call_{fn}(float c, float k) {{ float r; {fn}(c, k, r); return r; }}\n"
        got = gl.evaluate(ctx, funcs, f"call_{fn}", t, n)
        err = np.abs(got - ref64(m, t, n))
        # ln(a)*log2(e) and exp(a*ln 2) stand for log2 and exp2: log2's bound again, and a rounding more
        tol = 2 * precision.allowed_error(m, t, n) + 1e-6
        worst[m] = float(err.max())
        assert np.all(err <= tol), (m, float(err.max()))
    print("\nMaterialX's generated GLSL on llvmpipe, max |GLSL - numpy|:", worst)


def test_cli_export_writes_each_language(tmp_path):
    for lang in shader_export.LANGS:
        p = subprocess.run([str(EXE), "export", "--lang", lang, "--methods", "refit-3", "exact", "--out",
                            str(tmp_path)], capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, p.stderr
        f = tmp_path / shader_export.file_name(lang)
        assert f.read_text() == shader_export.export(lang, ["refit-3", "exact"])
    p = subprocess.run([str(EXE), "export", "--lang", "c"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout == shader_export.export("c")
    p = subprocess.run([str(EXE), "export", "--lang", "c", "--methods", "nope"], capture_output=True, text=True)
    assert p.returncode == 2 and "nope" in p.stderr and "--methods" in p.stderr
    (tmp_path / "file").write_text("")
    p = subprocess.run([str(EXE), "export", "--lang", "c", "--out", str(tmp_path / "file")],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "not a directory" in p.stderr
