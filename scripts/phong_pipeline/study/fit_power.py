"""The fitter behind ``cubic-pow4``: 2^x ≈ p(x)^M, a polynomial raised to a power of two.

The paper's eq. (2) writes cos^n γ = 2^x with x = n·log2 cos γ. A GPU has a hardware log2 and a
hardware 2^x, one MUFU instruction each, and the MUFU pipe is the bottleneck of ``pow`` (8 cycles per
warp-instruction against 1 for a fused multiply-add on sm_90). We keep the one log2 and build 2^x from
fused multiply-adds alone: 2^x = (2^(x/M))^M, where 2^(x/M) is smooth and slow on [−X, 0] so a cubic
p approximates it well, and the M-th power (M = 4) is two squarings. The cubic is in x itself (the
1/M is folded into its coefficients), so the program is

    xc = max(x, −X);  p = 1 + c1·xc + c2·xc² + c3·xc³ (Horner, 3 fused multiply-adds);  y = (p²)²

Constraints, as for the refits: p(0) = 1 (a full highlight at its centre), p(−X) = 0 (exactly 0 beyond
the cut-off, no ring at the edge) and p' ≥ δ on [−X, 0] (monotone). The objective is the max abs error
of p^M against 2^x over all x ≤ 0; below the cut-off it is 2^x itself, at most 2^−X.

|p^M − f^M| = |p − f|·Σ_i p^i f^(M−1−i) with f = 2^(x/M), so for fixed weights w = Σ p^i f^(M−1−i)
(from the previous iterate) minimax of w·|p − f| is a linear programme; a few re-weightings converge
to the true minimax. A bounded scalar search (deterministic) places the cut-off X; then X is rounded to
4 decimals, the LP solved on a denser grid, c2 and c3 rounded to 7 significant digits and c1 recomputed
so that p(−X) = 0 holds to float64 precision.
"""

from __future__ import annotations

import numpy as np

from .fit import COEFF_DIGITS, DERIV_MARGIN, KNOT_DECIMALS, round_sig

SEARCH_GRID = 400
FINAL_GRID = 3000
REWEIGHTS = 8
CHECK_POINTS = 400_001
CUTOFF_RANGE = (6.0, 16.0)


def _lp(power: int, degree: int, cutoff: float, m: int, reweights: int = REWEIGHTS):
    """(grid error, coefficients lowest power first) for p^power ≈ 2^x on [cutoff, 0]."""
    from scipy.optimize import linprog

    x = -cutoff * (1.0 - np.cos(np.linspace(0.0, np.pi, m))) / 2.0  # Chebyshev extrema on [−X, 0]
    j = np.arange(degree + 1)
    a = x[:, None] ** j
    da = np.where(j > 0, j * x[:, None] ** np.maximum(j - 1, 0), 0.0)
    f = np.exp2(x / power)
    p = f.copy()
    nv = degree + 2
    one = np.ones((m, 1))
    a_eq = np.array([np.r_[(0.0 ** j), 0.0], np.r_[(-cutoff) ** j, 0.0]])
    for _ in range(reweights):
        w = sum(p**i * f ** (power - 1 - i) for i in range(power))
        a_ub = np.vstack([np.hstack([w[:, None] * a, -one]), np.hstack([-w[:, None] * a, -one]),
                          np.hstack([-da, 0 * one])])
        b_ub = np.concatenate([w * f, -w * f, np.full(m, -DERIV_MARGIN)])
        res = linprog(np.r_[np.zeros(degree + 1), 1.0], A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=[1.0, 0.0],
                      bounds=[(None, None)] * nv, method="highs")
        if not res.success:
            return np.inf, None
        c = res.x[:-1]
        p = a @ c
    return float(np.max(np.abs(p**power - np.exp2(x)))), c


def evaluate(coeffs, power: int, cutoff: float, x) -> np.ndarray:
    """p(max(x, −X))^power in float64 (the program of models' ``cubic-pow4``, without float32 rounding)."""
    xc = np.maximum(np.asarray(x, dtype=np.float64), -cutoff)
    p = np.polynomial.polynomial.polyval(xc, coeffs)
    return p**power


def verify(coeffs, power: int, cutoff: float, points: int = CHECK_POINTS) -> dict:
    """Max |p^M − 2^x| over all x ≤ 0 (fine grid on [−X, 0]; below, 2^x − p(−X)^M ≤ 2^−X), p(0), p(−X),
    and the least slope of p on [−X, 0] (> 0: monotone)."""
    xs = np.linspace(-cutoff, 0.0, points)
    err = np.abs(evaluate(coeffs, power, cutoff, xs) - np.exp2(xs))
    k = int(np.argmax(err))
    worst, where = float(err[k]), float(xs[k])
    tail = max(2.0**-cutoff, float(evaluate(coeffs, power, cutoff, -cutoff)))
    if tail > worst:
        worst, where = tail, -cutoff
    slope = np.polynomial.polynomial.polyval(xs, np.polynomial.polynomial.polyder(coeffs))
    return {"max_abs_error": worst, "argmax_x": where,
            "value_at_0": float(np.polynomial.polynomial.polyval(0.0, coeffs)),
            "value_at_cutoff": float(np.polynomial.polynomial.polyval(-cutoff, coeffs)),
            "min_slope": float(slope.min())}


def fit(power: int = 4, degree: int = 3) -> dict:
    """The constrained minimax fit (module doc); deterministic. ``{"power", "degree", "cutoff", "coeffs", "check"}``."""
    from scipy.optimize import minimize_scalar

    best = minimize_scalar(lambda cut: _lp(power, degree, cut, SEARCH_GRID, 4)[0], bounds=CUTOFF_RANGE,
                           method="bounded", options={"xatol": 1e-4})
    cutoff = round(float(best.x), KNOT_DECIMALS)
    lp_error, c = _lp(power, degree, cutoff, FINAL_GRID)
    c = [1.0, 0.0] + [round_sig(float(v), COEFF_DIGITS) for v in c[2:]]
    # p(−X) = 0: 1 − c1·X + Σ_{j≥2} c_j (−X)^j = 0
    c[1] = (1.0 + sum(cj * (-cutoff) ** j for j, cj in enumerate(c) if j >= 2)) / cutoff
    return {"power": power, "degree": degree, "cutoff": cutoff, "coeffs": tuple(float(v) for v in c),
            "lp_error": lp_error, "check": verify(c, power, cutoff)}
