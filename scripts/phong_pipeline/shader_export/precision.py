"""How far a GLSL implementation may be from the numpy value: the built-ins' allowed error, propagated.

GLSL does not round its transcendental built-ins correctly; its spec (4.60, section 4.7.1) bounds
them, e.g. ``log2`` to an absolute 2^-21 on [0.5, 2] and ``cos`` to an absolute 2^-11 on [-pi, pi],
and llvmpipe uses that freedom. x = n*log2(cos gamma) (eq. (2)) multiplies log2's error by n, so
for large n a conforming driver may differ from numpy by far more than a float32 rounding. This
module computes, from a method's ``Op`` program, the bound a conforming implementation keeps to:
for each transcendental op, how far the output moves (float64) when that op's value moves by its
allowed error either way, summed, plus float32 rounding: of the result, and of every rounding op
(add, sub, mul, fma: one ulp of its value either way, propagated the same way, since a later op can
amplify it: cubic-pow4's two squarings multiply the relative rounding error of p by 4; one ulp also
covers a driver contracting a * b + c into one fma). ``acos`` is held to the
same absolute 2^-11 as ``cos`` (the spec lets it inherit its error from ``atan``'s, which is looser). The tests hold the GL
results to that bound and show that it still catches a wrong coefficient.
"""

from __future__ import annotations

import numpy as np
from phong_approx.core import models

ULP1 = 2.0**-23  # ulp of 1.0 in float32
ROUNDING = ("add", "sub", "mul", "fma")  # the exact ops (max, min, lt, select, clamp) do not round


def _ulp(v) -> np.ndarray:
    v = np.abs(np.asarray(v, dtype=np.float64))
    return np.maximum(np.spacing(v.astype(np.float32)).astype(np.float64), 2.0**-149)


def _op_bound(op: str, args: list, value) -> np.ndarray | None:
    """Allowed absolute error of one built-in (GLSL 4.60 precision table), or None when exact."""
    if op == "log2":
        a = np.maximum(np.abs(args[0]), 1e-300)
        return np.where((a >= 0.5) & (a <= 2.0), 2.0**-21, 3 * _ulp(value))
    if op == "exp2":
        return (3 + 2 * np.abs(args[0])) * _ulp(value)
    if op == "pow":  # inherited from exp2(b * log2(a))
        a = np.maximum(np.abs(args[0]), 1e-300)
        e = args[1] * np.log2(a)
        log_err = np.where((a >= 0.5) & (a <= 2.0), 2.0**-21, 3 * _ulp(np.log2(a)))
        return np.abs(value) * np.log(2.0) * np.abs(args[1]) * log_err + (3 + 2 * np.abs(e)) * _ulp(value)
    if op in ("cos", "acos"):
        return np.full(np.shape(value), 2.0**-11)
    if op in ("sqrt", "div"):
        return 5 * _ulp(value)
    return None


def _values(m: models.Method, t, n, name: str | None = None, delta=0.0) -> dict:
    """Every value of the program in float64 with the models' own op semantics (``models.apply_op``),
    with ``delta`` (per point) added to the value of op ``name``."""
    env = {"t": t, "n": n}
    for o in m.ops:
        args = [env[a] if isinstance(a, str) else np.float64(a) for a in o.args]
        v = np.asarray(models.apply_op(o.op, args, np.float64), dtype=np.float64)
        env[o.out] = v + delta if o.out == name else v
    return env


def allowed_error(method_id, t, n) -> np.ndarray:
    """Per point, the largest |GLSL - numpy| a conforming GL implementation may give."""
    m = method_id if isinstance(method_id, models.Method) else models.get(method_id)
    t, n = np.broadcast_arrays(np.asarray(t, dtype=np.float64), np.asarray(n, dtype=np.float64))
    env = _values(m, t, n)
    out = env[m.output]
    bound = 4 * _ulp(out) + 2 * ULP1  # the arithmetic's own float32 rounding
    for o in m.ops:
        args = [env[a] if isinstance(a, str) else a for a in o.args]
        b = _op_bound(o.op, args, env[o.out])
        if b is None and o.op in ROUNDING and o.out != m.output:
            b = _ulp(env[o.out])
        if b is None:
            continue
        # how far the output moves when this op's value moves by its allowed error, either way
        hi = _values(m, t, n, o.out, b)[m.output]
        lo = _values(m, t, n, o.out, -b)[m.output]
        bound = bound + np.maximum(np.abs(hi - out), np.abs(lo - out))
    return bound
