"""The fitter behind ``cubic-pow4`` and ``cubic-pow8``: 2^x ≈ p(x)^M, a polynomial raised to a power of two.

The paper's eq. (2) writes cos^n γ = 2^x with x = n·log2 cos γ. A GPU has a hardware log2 and a
hardware 2^x, one MUFU instruction each, and the MUFU pipe is the bottleneck of ``pow`` (8 cycles per
warp-instruction against 1 for a fused multiply-add on sm_90). We keep the one log2 and build 2^x from
fused multiply-adds alone: 2^x = (2^(x/M))^M, where 2^(x/M) is smooth and slow on [−X, 0] so a cubic
p approximates it well, and the M-th power (M = 4, 8) is two or three squarings. p is written in d = x + X (the
1/M folded into its coefficients), with no constant term, so the program is

    d = x + X;  p = clamp(d·(c1 + d·(c2 + c3·d)), 0, 1)  (Horner: 2 FMAs and a multiply);  y = (p²)²

(or the same p expanded in powers of x, ``models.power_poly_ops(..., horner_in="x")``, when X is large).

Constraints, as for the refits: p = 1 at x = 0 (a full highlight at its centre; shipped a hair above,
1 + 2^-20, so that float32 rounding cannot pull it under 1 and the clamp gives exactly 1 there), p = 0
at the cut-off d = 0 and below (p has the sign of d: p(d)/d has no real root, checked), p' ≥ δ on
[0, X] (monotone). The objective is the max abs error of p^M against 2^x over all x ≤ 0; below the
cut-off it is 2^x itself, at most 2^−X.

|p^M − f^M| = |p − f|·Σ_i p^i f^(M−1−i) with f = 2^(x/M), so for fixed weights w = Σ p^i f^(M−1−i)
(from the previous iterate) minimax of w·|p − f| is a linear programme; a few re-weightings converge
to the true minimax. A bounded scalar search (deterministic) over :func:`cutoff_range` places the cut-off
X: the more squarings, the flatter 2^(x/M) over the visible range of x, and the farther out p may reach 0
(X ≈ 3.1·M for the cubic to the 4th, 2.7·M to the 8th). Then X is rounded to
4 decimals, the LP solved on a denser grid, c2 … c_deg rounded to 7 significant digits and c1 recomputed
so that p(X) = 1 + 2^-20 holds to float64 precision.
"""

from __future__ import annotations

import numpy as np

from .fit import COEFF_DIGITS, DERIV_MARGIN, KNOT_DECIMALS, round_sig

SEARCH_GRID = 400
FINAL_GRID = 3000
REWEIGHTS = 8
CHECK_POINTS = 400_001
# where the search looks for the cut-off X, as X / M: p approximates 2^(x/M), so with more squarings the
# same visible range of x (2^x above ~1e-5, x ≥ -17) is a shorter, flatter stretch of p, and p may reach 0
# farther out (cubic-pow4: X = 12.6, X / M = 3.1; cubic-pow8: X = 21.4, X / M = 2.7)
CUTOFF_PER_POWER = (1.5, 4.0)
TOP = 1.0 + 2.0**-20  # p at x = 0, clamped to 1


def power_lp(power: int, degree: int, cutoff: float, m: int, reweights: int = REWEIGHTS):
    """(grid error, coefficients of d^1 … d^degree) for clamp(p(x + X))^power ≈ 2^x on [−X, 0]."""
    from scipy.optimize import linprog

    d = cutoff * (1.0 - np.cos(np.linspace(0.0, np.pi, m))) / 2.0  # Chebyshev extrema on [0, X]
    j = np.arange(1, degree + 1)
    a = d[:, None] ** j
    da = j * d[:, None] ** (j - 1)
    f = np.exp2((d - cutoff) / power)
    p = f.copy()
    one = np.ones((m, 1))
    a_eq = np.array([np.r_[cutoff**j, 0.0]])
    for _ in range(reweights):
        w = sum(p**i * f ** (power - 1 - i) for i in range(power))
        a_ub = np.vstack([np.hstack([w[:, None] * a, -one]), np.hstack([-w[:, None] * a, -one]),
                          np.hstack([-da, 0 * one])])
        b_ub = np.concatenate([w * f, -w * f, np.full(m, -DERIV_MARGIN)])
        res = linprog(np.r_[np.zeros(degree), 1.0], A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=[1.0],
                      bounds=[(None, None)] * (degree + 1), method="highs")
        if not res.success:
            return np.inf, None
        c = res.x[:-1]
        p = a @ c
    return float(np.max(np.abs(np.clip(p, 0, 1) ** power - np.exp2(d - cutoff)))), c


def _p(coeffs, d):
    return np.polynomial.polynomial.polyval(d, (0.0, *coeffs))


def evaluate(coeffs, power: int, cutoff: float, x) -> np.ndarray:
    """clamp(p(x + X), 0, 1)^power in float64 (models' ``cubic-pow4`` program without float32 rounding)."""
    return np.clip(_p(coeffs, np.asarray(x, dtype=np.float64) + cutoff), 0.0, 1.0) ** power


def verify(coeffs, power: int, cutoff: float, points: int = CHECK_POINTS) -> dict:
    """Max |y − 2^x| over all x ≤ 0 (fine grid on [−X, 0]; below it y = 0, so the error is 2^x ≤ 2^−X),
    p at x = 0 and at the cut-off, the least slope on [0, X] (> 0: monotone), and whether p(d)/d has a
    real root at d < 0 (it must not: p < 0 below the cut-off, so the clamp gives 0 there)."""
    xs = np.linspace(-cutoff, 0.0, points)
    err = np.abs(evaluate(coeffs, power, cutoff, xs) - np.exp2(xs))
    k = int(np.argmax(err))
    worst, where = float(err[k]), float(xs[k])
    if 2.0**-cutoff > worst:
        worst, where = 2.0**-cutoff, -cutoff
    slope = np.polynomial.polynomial.polyval(xs + cutoff, np.polynomial.polynomial.polyder((0.0, *coeffs)))
    roots = np.roots(list(coeffs)[::-1])  # of p(d)/d
    below = [float(r.real) for r in roots if abs(r.imag) < 1e-12 and r.real < 0]
    return {"max_abs_error": worst, "argmax_x": where, "value_at_0": float(_p(coeffs, cutoff)),
            "value_at_cutoff": float(_p(coeffs, 0.0)), "min_slope": float(slope.min()),
            "sign_change_below_cutoff": below}


def cutoff_range(power: int) -> tuple[float, float]:
    """The interval the cut-off search explores: CUTOFF_PER_POWER × M (M ≥ 4; M = 2 as M = 4)."""
    m = max(power, 4)
    return CUTOFF_PER_POWER[0] * m, CUTOFF_PER_POWER[1] * m


def fit(power: int = 4, degree: int = 3) -> dict:
    """The constrained minimax fit (module doc); deterministic. ``{"power", "degree", "cutoff", "coeffs", "check"}``."""
    from scipy.optimize import minimize_scalar

    best = minimize_scalar(lambda cut: power_lp(power, degree, cut, SEARCH_GRID, 4)[0], bounds=cutoff_range(power),
                           method="bounded", options={"xatol": 1e-4})
    cutoff = round(float(best.x), KNOT_DECIMALS)
    lp_error, c = power_lp(power, degree, cutoff, FINAL_GRID)
    c = [0.0] + [round_sig(float(v), COEFF_DIGITS) for v in c[1:]]
    c[0] = (TOP - sum(cj * cutoff ** (j + 1) for j, cj in enumerate(c) if j >= 1)) / cutoff
    return {"power": power, "degree": degree, "cutoff": cutoff, "coeffs": tuple(float(v) for v in c),
            "lp_error": lp_error, "check": verify(c, power, cutoff)}
