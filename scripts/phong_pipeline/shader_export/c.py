"""C99 export: ``static inline float phong_approx_<id>(float cos_gamma, float n)`` in a header.

Float maths only (``log2f``, ``exp2f``, ``powf``, ``fmaxf``…), so an ``-O2`` loop over it can be
vectorised where the compiler can. ``fma`` ops are written ``a * b + c``: in ISO C mode
(``-std=c99``) GCC and Clang do not contract it, so the result is rounded twice exactly as numpy
rounds ``models``' ``fma`` (bit-equal), and no ``fmaf`` libm call (a software routine on x86-64
without ``-mfma``) stops the loop from vectorising. Build with ``-lm``.
"""

from __future__ import annotations

from . import clike

HELPERS = {
    "div": "static inline float phong_approx_safe_div(float a, float b) { return b == 0.0f ? 0.0f : a / b; }",
    "log2": "static inline float phong_approx_safe_log2(float a) { return log2f(a > 0.0f ? a : 1.0f); }",
    "sqrt": "static inline float phong_approx_safe_sqrt(float a) { return sqrtf(fmaxf(a, 0.0f)); }",
    "acos": "static inline float phong_approx_safe_acos(float a) { return acosf(fminf(fmaxf(a, -1.0f), 1.0f)); }",
    # C99's powf already gives numpy's value for a negative base with an integral exponent, 0^0 = 1, 0^-b = inf
    "pow": "static inline float phong_approx_safe_pow(float a, float b)\n"
           "{ return (a < 0.0f && b != floorf(b)) ? 0.0f : powf(a, b); }",
}

DIALECT = clike.Dialect(
    lang="c",
    ops={
        "add": "{0} + {1}", "sub": "{0} - {1}", "mul": "{0} * {1}", "fma": "{0} * {1} + {2}",
        "max": "fmaxf({0}, {1})", "min": "fminf({0}, {1})", "clamp": "fminf(fmaxf({0}, 0.0f), 1.0f)",
        "lt": "({0} < {1}) ? 1.0f : 0.0f", "select": "({0} > 0.5f) ? {1} : {2}",
        "div": "phong_approx_safe_div({0}, {1})", "log2": "phong_approx_safe_log2({0})",
        "exp2": "exp2f({0})", "pow": "phong_approx_safe_pow({0}, {1})",
        "sqrt": "phong_approx_safe_sqrt({0})", "cos": "cosf({0})", "acos": "phong_approx_safe_acos({0})",
    },
    helpers=HELPERS,
    plain={"div": "{0} / {1}", "log2": "log2f({0})", "sqrt": "sqrtf({0})", "acos": "acosf({0})", "pow": "powf({0}, {1})"},
    suffix="f",
    fn_prefix="static inline ",
    file_head="#include <math.h>",
    guard="PHONG_APPROX_H",
    notes=("C99, float maths: cc -std=c99 -O2 ... -lm. fma ops are written a * b + c (ISO C mode does not",
           "contract it), which rounds as numpy does."),
)


def export(methods=None, max_errors=None, safe=True) -> str:
    return clike.file_source(DIALECT, methods, max_errors, safe)
