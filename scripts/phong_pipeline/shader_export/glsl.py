"""GLSL export: plain ``float phong_approx_<id>(float cos_gamma, float n)`` functions.

No ``#version``: the file is meant to be included (pasted) into any GLSL ≥ 3.30 shader (3.30 for
``uintBitsToFloat``, used for numpy's ``0^-b = inf``). GLSL's ``pow`` is undefined for a negative
base and for ``0^b`` with b ≤ 0, so the safe ``pow`` computes those cases itself.
"""

from __future__ import annotations

from . import clike

POW = """float phong_approx_safe_pow(float a, float b)
{
    /* GLSL's pow is undefined for a < 0 and for 0^b, b <= 0: numpy's values for those */
    float m = (a == 0.0) ? ((b > 0.0) ? 0.0 : uintBitsToFloat(0x7f800000u)) : pow(abs(a), b);
    float s = (a < 0.0) ? ((b != floor(b)) ? 0.0 : ((mod(b, 2.0) != 0.0) ? -1.0 : 1.0)) : 1.0;
    return (b == 0.0) ? 1.0 : s * m;
}"""

HELPERS = {
    "div": "float phong_approx_safe_div(float a, float b) { return (b == 0.0) ? 0.0 : a / b; }",
    "log2": "float phong_approx_safe_log2(float a) { return log2((a > 0.0) ? a : 1.0); }",
    "sqrt": "float phong_approx_safe_sqrt(float a) { return sqrt(max(a, 0.0)); }",
    "acos": "float phong_approx_safe_acos(float a) { return acos(clamp(a, -1.0, 1.0)); }",
    "pow": POW,
}

OPS = {
    "add": "{0} + {1}", "sub": "{0} - {1}", "mul": "{0} * {1}", "fma": "{0} * {1} + {2}",
    "max": "max({0}, {1})", "min": "min({0}, {1})", "clamp": "clamp({0}, 0.0, 1.0)",
    "lt": "({0} < {1}) ? 1.0 : 0.0", "select": "({0} > 0.5) ? {1} : {2}",
    "div": "phong_approx_safe_div({0}, {1})", "log2": "phong_approx_safe_log2({0})",
    "exp2": "exp2({0})", "pow": "phong_approx_safe_pow({0}, {1})",
    "sqrt": "phong_approx_safe_sqrt({0})", "cos": "cos({0})", "acos": "phong_approx_safe_acos({0})",
}

PLAIN = {"div": "{0} / {1}", "log2": "log2({0})", "sqrt": "sqrt({0})", "acos": "acos({0})", "pow": "pow({0}, {1})"}

DIALECT = clike.Dialect(
    lang="glsl", ops=OPS, helpers=HELPERS,
    plain=PLAIN, guard="PHONG_APPROX_GLSL",
    notes=("GLSL >= 3.30, no #version: include it after your own #version line.",),
)


def export(methods=None, max_errors=None, safe=True) -> str:
    return clike.file_source(DIALECT, methods, max_errors, safe)
