"""The outside tools that check and measure the exports: the C compiler, glslang, SPIRV-Tools.

Each wrapper names the Debian package to install when its tool is missing, and raises
:class:`ToolError` with the tool's own message when it rejects its input.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from . import c as c_lang
from . import common, glsl, hlsl

CFLAGS = ("-std=c99", "-O2", "-Wall", "-Werror")
PACKAGES = {"cc": "gcc", "glslangValidator": "glslang-tools", "spirv-opt": "spirv-tools",
            "spirv-dis": "spirv-tools", "spirv-val": "spirv-tools"}


class ToolError(RuntimeError):
    """An outside tool is missing or rejected its input (the message says which and why)."""


def tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise ToolError(f"{name} is not on PATH: install Debian's {PACKAGES.get(name, name)} (scripts/setup.sh does)")
    return path


def run(cmd, what: str, timeout=300, **kw) -> subprocess.CompletedProcess:
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)
    if p.returncode != 0:
        raise ToolError(f"{what} failed (exit {p.returncode}):\n{(p.stdout + p.stderr).strip()[-4000:]}")
    return p


def compile_c(source: str, exe: Path, flags=CFLAGS) -> Path:
    src = exe.with_suffix(".c")
    src.write_text(source)
    run([tool("cc"), *flags, "-o", str(exe), str(src), "-lm"], f"cc {' '.join(flags)} {src.name}")
    return exe


def c_eval_main(methods) -> str:
    calls = "\n".join(f"    for (long i = 0; i < count; ++i) out[i] = {common.function_name(m.id)}(t[i], n[i]);\n"
                      "    fwrite(out, sizeof(float), (size_t)count, stdout);" for m in methods)
    return f"""
#include <stdio.h>
#include <stdlib.h>
int main(void)
{{
    long count;
    if (fread(&count, sizeof count, 1, stdin) != 1) return 2;
    float *t = malloc(sizeof(float) * (size_t)count), *n = malloc(sizeof(float) * (size_t)count);
    float *out = malloc(sizeof(float) * (size_t)count);
    if (!t || !n || !out) return 3;
    if (fread(t, sizeof(float), (size_t)count, stdin) != (size_t)count) return 2;
    if (fread(n, sizeof(float), (size_t)count, stdin) != (size_t)count) return 2;
{calls}
    free(t); free(n); free(out);
    return 0;
}}
"""


def float32_inputs(t, n) -> tuple[np.ndarray, np.ndarray]:
    t = np.ascontiguousarray(t, dtype=np.float32).ravel()
    n = np.ascontiguousarray(n, dtype=np.float32).ravel()
    if t.shape != n.shape:
        raise ValueError("t and n must have the same number of values")
    return t, n


def run_evaluator(exe: Path, methods, t, n, what: str) -> dict[str, np.ndarray]:
    """Run a compiled evaluator (``c_eval_main``'s protocol: count, t[], n[] in; each method's values out)."""
    payload = np.int64(t.size).tobytes() + t.tobytes() + n.tobytes()
    p = subprocess.run([str(exe)], input=payload, capture_output=True, timeout=300)
    if p.returncode != 0:
        raise ToolError(f"the compiled {what} evaluator exited {p.returncode}")
    vals = np.frombuffer(p.stdout, dtype=np.float32).reshape(len(methods), t.size)
    return {m.id: vals[i].copy() for i, m in enumerate(methods)}


def c_eval(methods, t, n, max_errors=None) -> dict[str, np.ndarray]:
    """Every method's exported C function at float32 (t, n), compiled with CFLAGS and run."""
    methods = common.resolve(methods)
    t, n = float32_inputs(t, n)
    src = c_lang.export(methods, max_errors or dict.fromkeys((m.id for m in methods), None)) + c_eval_main(methods)
    with tempfile.TemporaryDirectory(prefix="phong-c-") as d:
        return run_evaluator(compile_c(src, Path(d) / "eval"), methods, t, n, "C")


def shader_using_all(lang: str, methods, max_errors=None, version: int = 330) -> str:
    """A fragment shader that includes the export and calls every function (so none is dropped)."""
    methods = common.resolve(methods)
    errs = max_errors or dict.fromkeys((m.id for m in methods), None)
    calls = " + ".join(f"{common.function_name(m.id)}(c, k)" for m in methods)
    if lang == "glsl":
        return (f"#version {version}\n" + glsl.export(methods, errs)
                + "in vec2 uv;\nout vec4 colour;\n"
                + f"void main()\n{{\n    float c = uv.x, k = uv.y;\n    float s = {calls};\n"
                  "    colour = vec4(s, s, s, 1.0);\n}\n")
    if lang == "hlsl":
        return (hlsl.export(methods, errs)
                + f"float4 main(float2 uv : TEXCOORD0) : SV_Target\n{{\n    float c = uv.x, k = uv.y;\n"
                  f"    float s = {calls};\n    return float4(s, s, s, 1.0);\n}}\n")
    raise ValueError(lang)


def glslang(source: str, stage: str, out_spv: Path | None = None, hlsl_front_end=False,
            glsl_version: int | None = None) -> Path | None:
    """Compile with glslangValidator (``-D``: its HLSL front end); to SPIR-V when ``out_spv`` is given."""
    suffix = {"frag": ".frag", "comp": ".comp"}[stage]
    with tempfile.TemporaryDirectory(prefix="phong-glslang-") as d:
        src = Path(d) / ("shader.hlsl" if hlsl_front_end else f"shader{suffix}")
        src.write_text(source)
        cmd = [tool("glslangValidator"), "-S", stage]
        if hlsl_front_end:
            cmd += ["-D", "-e", "main"]
        if out_spv is not None:
            cmd += ["-V", "--target-env", "vulkan1.0", "-o", str(out_spv)]
        elif hlsl_front_end:
            cmd += ["-V", "-o", str(Path(d) / "out.spv")]  # the HLSL front end needs a target
        run(cmd + [str(src)], f"glslangValidator on the {'HLSL' if hlsl_front_end else 'GLSL'} export")
    return out_spv


def hlsl_spirv(methods, call: str, max_errors=None) -> bytes:
    """The HLSL export around a compute entry point (gl.HLSL_EVAL_MAIN) calling ``call``, compiled by
    glslang's HLSL front end to SPIR-V: the module gl.evaluate_spirv runs."""
    from . import gl

    methods = common.resolve(methods)
    src = hlsl.export(methods, max_errors or dict.fromkeys((m.id for m in methods), None))
    src += gl.HLSL_EVAL_MAIN.format(local=gl.LOCAL, call=call)
    with tempfile.TemporaryDirectory(prefix="phong-hlsl-") as d:
        src_path, spv = Path(d) / "eval.hlsl", Path(d) / "eval.spv"
        src_path.write_text(src)
        run([tool("glslangValidator"), "-D", "-e", "main", "-S", "comp", "-V", "-o", str(spv), str(src_path)],
             "glslangValidator -D on the HLSL export")
        return spv.read_bytes()


def spirv_opt(spv: Path, out: Path) -> Path:
    run([tool("spirv-opt"), "-O", str(spv), "-o", str(out)], "spirv-opt -O")
    run([tool("spirv-val"), str(out)], "spirv-val")
    return out


# GLSL.std.450 extended instructions that are transcendental (special-function units on GPUs)
TRANSCENDENTAL = {"Exp", "Exp2", "Log", "Log2", "Pow", "Sqrt", "InverseSqrt", "Sin", "Cos", "Tan", "Asin", "Acos",
                  "Atan", "Atan2", "Sinh", "Cosh", "Tanh", "Asinh", "Acosh", "Atanh"}
# instructions that are not computation: declarations, structure, memory
_NOT_COUNTED = re.compile(r"^(OpFunction|OpFunctionEnd|OpFunctionParameter|OpLabel|OpReturn|OpReturnValue|"
                          r"OpVariable|OpLoad|OpStore|OpAccessChain|OpInBoundsAccessChain|OpBranch|OpSelectionMerge|"
                          r"OpLine|OpNoLine)$")


def spirv_function_counts(spv: Path) -> dict:
    """Instructions inside the function bodies of a SPIR-V module, by kind (after spirv-dis)."""
    p = run([tool("spirv-dis"), "--raw-id", str(spv)], "spirv-dis")
    total = trans = division = 0
    inside = False
    for line in p.stdout.splitlines():
        s = line.split(";")[0].strip()
        if not s:
            continue
        words = s.split()
        op = words[2] if len(words) > 2 and words[1] == "=" else words[0]
        if op == "OpFunction":
            inside = True
        if inside and not _NOT_COUNTED.match(op):
            total += 1
            if op == "OpExtInst" and len(words) > 5 and words[5] in TRANSCENDENTAL:
                trans += 1
            if op == "OpFDiv":
                division += 1
        if op == "OpFunctionEnd":
            inside = False
    return {"total": total, "transcendental": trans, "division": division}
