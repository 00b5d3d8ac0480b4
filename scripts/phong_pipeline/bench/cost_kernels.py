"""The measuring kernels of `phong-approx cost`, built from the exports: C timing, SPIR-V counting.

* C: each method's exported function in an auto-vectorisable loop (``restrict`` arrays, no
  branches in the loop body) over a 4096-point chunk that stays in cache, called through a function
  pointer so nothing is hoisted out of the repeats; timed with ``clock_gettime``, round-robin over
  the methods. Inputs as in the GLSL kernel: n log-spaced over [1, 1000], cos gamma in [0.5, 1].
* SPIR-V: a compute kernel ``c[i] = f(a[i], b[i])`` per method, compiled by glslang, optimised by
  ``spirv-opt -O``; the method's instructions are those of its kernel less those of the same kernel
  around ``a + b`` (minus that one add), so loads, stores and indexing are not counted.
"""

from __future__ import annotations

import json
import subprocess
import tempfile
from pathlib import Path

from ..shader_export import c as c_lang
from ..shader_export import common, glsl, tools

CHUNK = 4096

_C_MAIN = """
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#define CHUNK {chunk}
typedef void (*kernel_fn)(const float *restrict, const float *restrict, float *restrict, int);
{kernels}
static double now(void)
{{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}}
static float t_in[CHUNK], n_in[CHUNK], v_out[CHUNK];
int main(int argc, char **argv)
{{
    if (argc != 3) return 2;
    long iters = atol(argv[1]);
    int repeats = atoi(argv[2]);
    kernel_fn ks[] = {{ {table} }};
    const char *names[] = {{ {names} }};
    int nk = (int)(sizeof ks / sizeof ks[0]);
    volatile float sink = 0.0f;
    for (int i = 0; i < CHUNK; ++i) {{
        t_in[i] = 0.5f + 0.5f * (float)(i % 977) / 977.0f;
        n_in[i] = exp2f((float)(i & 1023) * (9.965784f / 1023.0f));
    }}
    for (int k = 0; k < nk; ++k) ks[k](t_in, n_in, v_out, CHUNK);  /* warm-up */
    for (int r = 0; r < repeats; ++r)
        for (int k = 0; k < nk; ++k) {{
            double t0 = now();
            for (long it = 0; it < iters; ++it) {{
                ks[k](t_in, n_in, v_out, CHUNK);
                sink += v_out[it % CHUNK];
            }}
            double ns = (now() - t0) * 1e9 / ((double)iters * CHUNK);
            printf("%s %d %.6f\\n", names[k], r, ns);
        }}
    return sink != sink;  /* a NaN sum fails the run */
}}
"""


def c_bench_source(methods, safe: bool = True) -> str:
    kernels, table, names = [], [], []
    for i, m in enumerate(methods):
        fn = common.function_name(m.id)
        kernels.append(f"static void kernel_{i}(const float *restrict t, const float *restrict n, "
                       f"float *restrict out, int count)\n{{\n    for (int i = 0; i < count; ++i) "
                       f"out[i] = {fn}(t[i], n[i]);\n}}")
        table.append(f"kernel_{i}")
        names.append(json.dumps(m.id))  # ids are checked: [a-z0-9-]
    head = "#define _POSIX_C_SOURCE 199309L\n"
    return head + c_lang.export(methods, dict.fromkeys((m.id for m in methods), None), safe) + _C_MAIN.format(
        chunk=CHUNK, kernels="\n".join(kernels), table=", ".join(table), names=", ".join(names))


def c_times(methods, evaluations: int, repeats: int, safe: bool = True) -> dict[str, list[float]]:
    """ns per evaluation of each method's C function at -O2, one figure per repeat."""
    methods = common.resolve(methods)
    iters = max(1, -(-evaluations // CHUNK))
    with tempfile.TemporaryDirectory(prefix="phong-cost-c-") as d:
        exe = tools.compile_c(c_bench_source(methods, safe), Path(d) / "bench")
        p = subprocess.run([str(exe), str(iters), str(repeats)], capture_output=True, text=True, timeout=1800)
    if p.returncode != 0:
        raise tools.ToolError(f"the C benchmark exited {p.returncode} (a non-finite result?)")
    out: dict[str, list[float]] = {m.id: [] for m in methods}
    for line in p.stdout.splitlines():
        name, _r, ns = line.split()
        out[name].append(float(ns))
    return out


_SPIRV_KERNEL = """#version 450
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer A {{ float a[]; }};
layout(std430, binding = 1) readonly buffer B {{ float b[]; }};
layout(std430, binding = 2) writeonly buffer C {{ float c[]; }};
{functions}
void main()
{{
    uint i = gl_GlobalInvocationID.x;
    c[i] = {call}(a[i], b[i]);
}}
"""
_BASELINE = "float phong_approx_baseline(float cos_gamma, float n) { return cos_gamma + n; }\n"


def _kernel_counts(functions: str, call: str, d: Path, name: str) -> dict:
    spv = tools.glslang(_SPIRV_KERNEL.format(functions=functions, call=call), "comp", out_spv=d / f"{name}.spv")
    return tools.spirv_function_counts(tools.spirv_opt(spv, d / f"{name}.opt.spv"))


def spirv_counts(methods, safe: bool = True) -> dict[str, dict]:
    """Per method: SPIR-V instructions after ``spirv-opt -O`` (total, transcendental, division)."""
    methods = common.resolve(methods)
    out = {}
    with tempfile.TemporaryDirectory(prefix="phong-cost-spv-") as d:
        d = Path(d)
        base = _kernel_counts(_BASELINE, "phong_approx_baseline", d, "baseline")
        harness = base["total"] - 1  # everything but the one add
        for m in methods:
            src = glsl.export([m], {m.id: None}, safe)
            k = _kernel_counts(src, common.function_name(m.id), d, m.id.replace("-", "_"))
            out[m.id] = {"total": k["total"] - harness, "transcendental": k["transcendental"],
                         "division": k["division"]}
    return out
