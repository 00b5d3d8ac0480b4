"""`phong-approx fit`: the fitter behind the refits, and the paper's own Chebyshev construction.

A refit approximates 2^x (x = n·log2 cos γ, eq. (2)) on x ≤ 0 by K polynomial pieces (quadratics by
default, like the paper's f1/f2) and by 0 below a cut-off, under the constraints the issue sets:

* value exactly 1 at x = 0 (a full highlight at its centre);
* continuous at every knot and exactly 0 at the cut-off (no visible seam, no ring at the edge);
* monotone: non-decreasing in x, i.e. non-increasing in γ (no second highlight, the artefact the paper
  blames on f2's upturn below its vertex).

The objective is the maximum absolute error over *all* x ≤ 0; below the cut-off the error is 2^x itself,
which is largest at the cut-off, where the last piece is 0 — so the tail is accounted for by the pieces.

For fixed knots and cut-off this is a linear programme (minimise e subject to |p(x_i) − 2^x_i| ≤ e on a
dense Chebyshev grid per segment, the equalities above, and p' ≥ δ at both ends of each piece — for a
quadratic p' is linear, so that makes the piece monotone on its whole segment). An outer Nelder–Mead over
the log-gaps between knots, from a fixed start, places the knots and the cut-off. Then knots are rounded to
4 decimals, the LP solved once more on a denser grid, the coefficients rounded to 7 significant digits and
the constant terms (and the last piece's linear term) recomputed so that the equalities hold to float64
precision; the result is checked on a very fine grid. Everything is deterministic.

`REFIT_PIECES` in ``phong_approx.core.models`` is exactly what :func:`fit` returns for K = 2, 3, 4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from phong_approx.core import models

SUPPORTED_DEGREES = (1, 2)
KNOT_DECIMALS = 4          # knots and cut-off as shipped
COEFF_DIGITS = 7           # significant digits of the free coefficients
DERIV_MARGIN = 1e-6        # p' ≥ this at segment ends, so rounding cannot break monotonicity
SEARCH_GRID = 48           # LP points per segment during the knot search
FINAL_GRID = 400           # LP points per segment for the shipped coefficients
CHECK_POINTS = 200_001     # verification points per segment
MAX_SEGMENTS = 8
RESTARTS = 3               # Nelder–Mead runs, each from where the last stopped


def cheb_grid(lo: float, hi: float, m: int) -> np.ndarray:
    """Chebyshev extrema on [lo, hi], endpoints included: where minimax errors concentrate."""
    u = np.cos(np.pi * np.arange(m) / (m - 1))
    return 0.5 * (hi + lo) + 0.5 * (hi - lo) * u


def _powers(x, degree: int, deriv: bool = False) -> np.ndarray:
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    j = np.arange(degree + 1)
    if not deriv:
        return x[:, None] ** j
    return np.where(j > 0, j * x[:, None] ** np.maximum(j - 1, 0), 0.0)


def solve_lp(bounds, degree: int = 2, m: int = SEARCH_GRID, margin: float = DERIV_MARGIN):
    """Minimax LP for fixed ``bounds`` = (0, k1, …, cut-off), decreasing.

    Returns (max error on the grid, coefficients array K × (degree+1), lowest power first), or
    (inf, None) if infeasible (it never is for decreasing bounds, but the outer search can ask anything).
    """
    from scipy.optimize import linprog

    bounds = [float(b) for b in bounds]
    k = len(bounds) - 1
    w = degree + 1
    nv = k * w + 1
    a_ub, b_ub, a_eq, b_eq = [], [], [], []
    for i in range(k):
        hi, lo = bounds[i], bounds[i + 1]
        xs = cheb_grid(lo, hi, m)
        p = np.zeros((m, nv))
        p[:, i * w:(i + 1) * w] = _powers(xs, degree)
        f = np.exp2(xs)
        up = p.copy()
        up[:, -1] = -1.0           # p − e ≤ 2^x
        dn = -p
        dn[:, -1] = -1.0           # −p − e ≤ −2^x
        a_ub += [up, dn]
        b_ub += [f, -f]
        d = np.zeros((2, nv))
        d[:, i * w:(i + 1) * w] = -_powers([lo, hi], degree, deriv=True)
        a_ub.append(d)             # −p' ≤ −margin
        b_ub.append(np.full(2, -margin))
    row = np.zeros(nv)
    row[0:w] = _powers(0.0, degree)[0]
    a_eq.append(row)
    b_eq.append(1.0)               # p(0) = 1
    for i in range(k - 1):
        row = np.zeros(nv)
        row[i * w:(i + 1) * w] = _powers(bounds[i + 1], degree)[0]
        row[(i + 1) * w:(i + 2) * w] = -_powers(bounds[i + 1], degree)[0]
        a_eq.append(row)           # continuity at knot i+1
        b_eq.append(0.0)
    row = np.zeros(nv)
    row[(k - 1) * w:k * w] = _powers(bounds[-1], degree)[0]
    a_eq.append(row)               # p(cut-off) = 0
    b_eq.append(0.0)
    c = np.zeros(nv)
    c[-1] = 1.0
    res = linprog(c, A_ub=np.vstack(a_ub), b_ub=np.concatenate(b_ub), A_eq=np.vstack(a_eq),
                  b_eq=np.asarray(b_eq), bounds=[(None, None)] * nv, method="highs")
    if not res.success:
        return math.inf, None
    return float(res.x[-1]), res.x[:-1].reshape(k, w)


def _start_gaps(k: int, total: float) -> np.ndarray:
    # pieces grow geometrically away from x = 0, as 2^x flattens (the optimum does the same)
    g = 1.6 ** np.arange(k)
    return g / g.sum() * total


def optimise_knots(k: int, degree: int = 2, cutoff: float | None = None) -> list[float]:
    """Knots + cut-off (or knots for a fixed cut-off) by Nelder–Mead over log-gaps, from a fixed start."""
    from scipy.optimize import minimize

    if cutoff is None:
        z0 = np.log(_start_gaps(k, 7.0 + 0.6 * k))

        def to_bounds(z):
            return np.concatenate([[0.0], -np.cumsum(np.exp(z))])
    else:
        if k == 1:
            return [0.0, float(cutoff)]
        total = -float(cutoff)
        g0 = _start_gaps(k, total)
        z0 = np.log(g0[:-1] / g0[-1])

        def to_bounds(z):
            g = np.append(np.exp(z), 1.0)
            b = np.concatenate([[0.0], -np.cumsum(g / g.sum() * total)])
            b[-1] = cutoff
            return b

    def objective(z):
        return solve_lp(to_bounds(z), degree)[0]

    z = z0
    for _ in range(RESTARTS):  # a restart re-spreads the simplex; Nelder–Mead stalls on kinks otherwise
        z = minimize(objective, z, method="Nelder-Mead",
                     options={"xatol": 1e-5, "fatol": 1e-10, "maxfev": 300 * (len(z0) + 1)}).x
    return [float(b) for b in to_bounds(z)]


def round_sig(v: float, digits: int = COEFF_DIGITS) -> float:
    return float(f"{v:.{digits - 1}e}") if v != 0 else 0.0


def _poly(c, x):
    return sum(cj * x**j for j, cj in enumerate(c))


def round_pieces(bounds, coeffs) -> list[tuple[float, float, tuple[float, ...]]]:
    """Shipped form: free coefficients rounded, the constraints re-imposed exactly.

    Terms of power ≥ 1 are rounded to 7 significant digits; each constant term is recomputed for
    continuity with the piece above (so piece 0 has c0 = 1 exactly); the last piece's constant and
    linear terms are solved from continuity at its upper knot and p(cut-off) = 0.
    """
    k = len(coeffs)
    out = []
    v = 1.0  # value to match at the upper end of the current piece (1 at x = 0)
    for i in range(k):
        hi, lo = bounds[i], bounds[i + 1]
        c = [round_sig(cj) for cj in coeffs[i]]
        if i < k - 1 or len(c) < 2:
            c[0] = v - _poly([0.0] + c[1:], hi)
        else:
            rest = [0.0, 0.0] + c[2:]
            # c0 + c1·hi = v − R(hi), c0 + c1·lo = −R(lo)
            c[1] = (v - _poly(rest, hi) + _poly(rest, lo)) / (hi - lo)
            c[0] = v - _poly(rest, hi) - c[1] * hi
        out.append((float(lo), float(hi), tuple(float(cj) for cj in c)))
        v = _poly(c, lo)
    return out


def pieces_eval(pieces, x) -> np.ndarray:
    """Any-degree version of models.piecewise_eval: first piece with lo ≤ x, 0 below the last, ≥ 0."""
    x = np.asarray(x, dtype=np.float64)
    y = np.zeros_like(x)
    done = np.zeros(x.shape, dtype=bool)
    for lo, _hi, c in pieces:
        sel = (~done) & (x >= lo)
        y[sel] = _poly(c, x[sel])
        done |= sel
    return np.maximum(y, 0.0)


def verify(pieces, points: int = CHECK_POINTS) -> dict:
    """Max |p − 2^x| over all x ≤ 0 (fine grid per segment + the tail, whose sup is 2^cut-off at the cut-off),
    the largest jump at a knot, |p(cut-off)|, and the smallest end-slope (≥ 0 ⇔ monotone, for degree ≤ 2)."""
    worst, where = 0.0, 0.0
    for lo, hi, _c in pieces:
        xs = np.linspace(lo, hi, points)
        err = np.abs(pieces_eval(pieces, xs) - np.exp2(xs))
        j = int(np.argmax(err))
        if err[j] > worst:
            worst, where = float(err[j]), float(xs[j])
    cut = pieces[-1][0]
    tail = 2.0**cut  # sup over x < cut-off, approached at the cut-off
    if tail > worst:
        worst, where = tail, cut
    jumps = [abs(_poly(pieces[i][2], pieces[i][0]) - _poly(pieces[i + 1][2], pieces[i][0]))
             for i in range(len(pieces) - 1)]
    slopes = []
    for lo, hi, c in pieces:
        d = [j * cj for j, cj in enumerate(c)][1:]
        slopes += [_poly(d, lo), _poly(d, hi)]
    return {
        "max_abs_error": worst, "argmax_x": where,
        "value_at_0": float(_poly(pieces[0][2], 0.0)),
        "value_at_cutoff": float(_poly(pieces[-1][2], cut)),
        "max_jump": float(max(jumps, default=0.0)),
        "min_end_slope": float(min(slopes)),
    }


@dataclass
class FitResult:
    segments: int
    degree: int
    cutoff: float
    knots: list[float]
    pieces: list
    lp_error: float
    check: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return {
            "segments": self.segments, "degree": self.degree, "cutoff": self.cutoff, "knots": self.knots,
            "pieces": [{"lo": lo, "hi": hi, "coeffs": list(c)} for lo, hi, c in self.pieces],
            "max_abs_error": self.check["max_abs_error"], "argmax_x": self.check["argmax_x"],
            "lp_error": self.lp_error, "checks": self.check,
        }

    def python_literal(self) -> str:
        rows = ",\n".join(f"        ({lo!r}, {hi!r}, ({', '.join(repr(c) for c in cs)}))"
                          for lo, hi, cs in self.pieces)
        return f"    {self.segments}: (\n{rows},\n    ),"


def fit(segments: int, degree: int = 2, cutoff: float | None = None) -> FitResult:
    """The constrained minimax fit (see module doc); deterministic."""
    if degree not in SUPPORTED_DEGREES:
        raise ValueError(f"degree {degree} not supported (only {SUPPORTED_DEGREES})")
    bounds = optimise_knots(segments, degree, cutoff)
    bounds = [0.0] + [round(b, KNOT_DECIMALS) for b in bounds[1:]]
    if cutoff is not None:
        bounds[-1] = float(cutoff)
    err, coeffs = solve_lp(bounds, degree, m=FINAL_GRID)
    pieces = round_pieces(bounds, coeffs)
    return FitResult(segments, degree, bounds[-1], bounds[1:-1], pieces, err, verify(pieces))


# --- the paper's Chebyshev construction --------------------------------------------------------

def paper_chebyshev(a: float, b: float, k: int = 3, f=np.exp2) -> tuple[float, ...]:
    """The paper's formula: c_j = (2/K)·Σ_k f(cos(π(k−½)/K)·½(b−a) + ½(b+a))·cos(πj(k−½)/K),
    f ≈ Σ_{j<K} c_j T_j(u) − c_0/2 with u = (x − ½(b+a))/(½(b−a)); returned in powers of x (lowest first)."""
    kk = np.arange(1, k + 1)
    nodes = np.cos(np.pi * (kk - 0.5) / k) * 0.5 * (b - a) + 0.5 * (b + a)
    fx = f(nodes)
    c = np.array([2.0 / k * np.sum(fx * np.cos(np.pi * j * (kk - 0.5) / k)) for j in range(k)])
    series = c.copy()
    series[0] -= c[0] / 2.0  # the "− c0/2" term
    cheb = np.polynomial.Chebyshev(series, domain=[a, b])
    return tuple(float(v) for v in cheb.convert(kind=np.polynomial.Polynomial).coef)


def max_error_on(coeffs, a: float, b: float, points: int = 200_001) -> tuple[float, float]:
    """max |c(x) − 2^x| on [a, b] and where (unclamped polynomial)."""
    xs = np.linspace(a, b, points)
    err = np.abs(_poly(coeffs, xs) - np.exp2(xs))
    j = int(np.argmax(err))
    return float(err[j]), float(xs[j])


def paper_construction() -> list[dict]:
    """The paper's K = 3 Chebyshev construction on its two intervals beside the printed f1, f2."""
    rows = []
    for name, (a, b), printed in (("f1", (models.PAPER_SWITCH, 0.0), models.PAPER_F1),
                                  ("f2", (models.PAPER_CUTOFF, models.PAPER_SWITCH), models.PAPER_F2)):
        cheb = paper_chebyshev(a, b, 3)
        rows.append({
            "name": name, "interval": [a, b], "printed": list(printed), "chebyshev": list(cheb),
            "printed_max_abs_error": max_error_on(printed, a, b)[0],
            "chebyshev_max_abs_error": max_error_on(cheb, a, b)[0],
        })
    return rows
