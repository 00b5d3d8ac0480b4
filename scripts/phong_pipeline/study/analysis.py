"""`phong-approx models`: the paper's claims recomputed one by one, and every method's error and cost.

Notation (paper, eq. (2)): x = n·log2 cos γ, so cos^n γ = 2^x; Ω(x) = 1 − ½·log2(1 − x), eq. (3);
Δ = cos^n γ − Ω, eq. (4); f1, f2 and the adherent point, eq. (5).

**Epicentre.** The paper separates the highlight's "epicentre" from its fading zone at
γ_edge = arctg(1/√(n − 1)), the inflection point of cos^n γ (where its second derivative in γ vanishes).
In x that is x_edge(n) = n·log2 cos γ_edge = (n/2)·log2((n − 1)/n). Here the epicentre for a given n is
x ∈ [x_edge(n), 0]; x_edge rises from −1 at n = 2 towards −1/(2 ln 2) ≈ −0.7213 as n → ∞, so over the
paper's range n ∈ [2, 1000] the union of the epicentres is x ∈ [−1, 0]. "Relative error" is
|approximation − cos^n γ| / cos^n γ.

Everything is recomputed numerically (dense grids, refined with bounded scalar searches); the Lambert-W
closed forms the paper uses are evaluated with ``scipy.special.lambertw`` only to locate its points.
"""

from __future__ import annotations

import math

import numpy as np
from phong_approx.core import advice, models

LN2 = math.log(2.0)
HALF_PI = math.pi / 2.0
EPICENTRE_N = (2.0, 1000.0)        # the paper's range of n ("the maximal value of n is 1000")
W_ARG = -1.0 / (4.0 * LN2)         # the argument of W in the paper's extremum formulas
PLOT_NS = (10.0, 100.0)


# --- the quantities ----------------------------------------------------------------------------

def x_edge(n):
    """x at the edge of the epicentre, (n/2)·log2((n−1)/n): n·log2 cos(arctg(1/√(n−1))), n > 1."""
    n = np.asarray(n, dtype=np.float64)
    return n / 2.0 * np.log2((n - 1.0) / n)


def omega(x):
    """Ω(x) = 1 − ½·log2(1 − x), eq. (3), unclamped."""
    return 1.0 - 0.5 * np.log2(1.0 - np.asarray(x, dtype=np.float64))


def delta_omega(x):
    """Δ = 2^x − Ω(x), eq. (4)."""
    return np.exp2(x) - omega(x)


def poly(coeffs, x):
    x = np.asarray(x, dtype=np.float64)
    return sum(c * x**j for j, c in enumerate(coeffs))


def _argmax(fun, lo: float, hi: float, points: int = 200_001) -> tuple[float, float]:
    """max of fun on [lo, hi]: dense grid, then a bounded refinement around the best grid point."""
    from scipy.optimize import minimize_scalar

    xs = np.linspace(lo, hi, points)
    v = fun(xs)
    i = int(np.argmax(v))
    a, b = xs[max(i - 1, 0)], xs[min(i + 1, points - 1)]
    best_x, best_v = float(xs[i]), float(v[i])
    if b > a:
        r = minimize_scalar(lambda z: -float(fun(np.array([z]))[0]), bounds=(a, b), method="bounded",
                            options={"xatol": 1e-12})
        if -r.fun > best_v:
            best_x, best_v = float(r.x), float(-r.fun)
    return best_v, best_x


RELATIONS = ("=", "<=", ">=")


def verdict(paper, recomputed, tolerance, relation: str = "=") -> bool:
    """Whether a claim holds, the same rule for every claim.

    ``paper`` is what the paper states, as numbers (a number, a list, or a dict of them; a bool for a
    yes/no statement); every one of its leaves is checked against the leaf of ``recomputed`` at the
    same place (``recomputed`` may hold more, shown but not judged): ``=`` |r − p| ≤ tol, ``<=`` (the
    paper gives a bound) r ≤ p + tol, ``>=`` r ≥ p − tol; bools must be equal. ``tolerance`` is one
    number or the structure of ``paper`` (one per leaf), usually one unit of the last printed digit.
    """
    if relation not in RELATIONS:
        raise ValueError(f"relation {relation!r}: expected one of {RELATIONS}")
    if isinstance(paper, dict):
        return all(verdict(v, recomputed[k], tolerance[k] if isinstance(tolerance, dict) else tolerance,
                           relation) for k, v in paper.items())
    if isinstance(paper, list | tuple):
        if len(paper) != len(recomputed):
            raise ValueError(f"claim compares {len(paper)} values with {len(recomputed)}")
        tols = tolerance if isinstance(tolerance, list | tuple) else [tolerance] * len(paper)
        return all(verdict(p, r, t, relation) for p, r, t in zip(paper, recomputed, tols, strict=True))
    if isinstance(paper, bool) or isinstance(recomputed, bool):
        return bool(paper) == bool(recomputed) and isinstance(recomputed, bool)
    p, r, t = float(paper), float(recomputed), float(tolerance) * (1 + 1e-9)
    if not (math.isfinite(p) and math.isfinite(r)):
        return False
    if relation == "=":
        return abs(r - p) <= t
    return r <= p + t if relation == "<=" else r >= p - t


def method_value(method_id: str, x, n) -> np.ndarray:
    """The method at the cosine t = 2^(x/n) that gives x, float64."""
    x = np.asarray(x, dtype=np.float64)
    return models.evaluate(method_id, np.exp2(x / n), n)


def error_curve(method_id: str, x, n: float) -> np.ndarray:
    """Signed error method − cos^n γ along x (t = 2^(x/n)), float64."""
    return method_value(method_id, x, n) - np.exp2(np.asarray(x, dtype=np.float64))


# --- the paper's claims ------------------------------------------------------------------------

def _claim(cid, paper, recomputed, tolerance, note, relation: str = "=") -> dict:
    """One claim; its verdict by :func:`verdict` from the paper's value, ours and the tolerance."""
    return {"id": cid, "paper": paper, "recomputed": recomputed, "tolerance": tolerance, "relation": relation,
            "holds": verdict(paper, recomputed, tolerance, relation), "note": note}


def _lambert():
    from scipy.special import lambertw

    w0 = float(lambertw(W_ARG, 0).real)
    wm1 = float(lambertw(W_ARG, -1).real)
    wm1_at_minus1 = complex(lambertw(-1.0, 0))
    return w0, wm1, wm1_at_minus1


def claims() -> list[dict]:
    """Each claim of the paper: its printed value, ours, whether it holds, and why (see module doc)."""
    from scipy.optimize import brentq

    out = []
    w0, wm1, w_minus1 = _lambert()
    f1, f2 = models.PAPER_F1, models.PAPER_F2
    f2_eq5 = (0.645, 0.232, 0.02)  # the f2 coefficients eq. (5) uses
    lo_n, hi_n = EPICENTRE_N

    # n's range
    out.append(_claim(
        "n-range", [0.0, 1.0], [1.0, 1000.0], 0.0,
        "The paper says n 'varies in diapason from 0 to 1', then 'the maximal value of n is 1000' and uses "
        "n ≥ 2; it is cos γ that lies in [0, 1]. We use n ∈ [1, 1000] (epicentre claims: n ∈ [2, 1000]).",
    ))

    # the epicentre edge
    ns = np.arange(2, 1001, dtype=np.float64)
    g_edge = np.arctan(1.0 / np.sqrt(ns - 1.0))
    # inflection: d²/dγ² cos^n γ = n·cos^(n−2)γ·((n−1)·sin²γ − cos²γ) = 0, found numerically per n
    infl = np.array([brentq(lambda g, n=n: (n - 1) * math.sin(g) ** 2 - math.cos(g) ** 2, 1e-9, HALF_PI)
                     for n in ns])
    xe_direct = ns * np.log2(np.cos(g_edge))
    out.append(_claim(
        # the paper: the edge is at γ = arctg(1/√(n−1)) with x_edge = log2(((n−1)/n)^(n/2)), i.e. no difference
        "epicentre-edge", {"max_angle_diff": 0.0, "max_x_diff": 0.0},
        {"max_angle_diff": float(np.max(np.abs(infl - g_edge))),
         "max_x_diff": float(np.max(np.abs(xe_direct - x_edge(ns))))}, 1e-9,
        "Holds for every n in 2..1000 (the derivation via cos(arctg a) = 1/√(1+a²) is right). The paper calls "
        "this γ a 'cusp'; it is the inflection point of cos^n γ. We define the epicentre as x ∈ [x_edge(n), 0].",
    ))
    out.append(_claim(
        "edge-n2", -1.0, float(x_edge(2.0)), 1e-12,
        "x_edge(2) = log2(1/2) = −1 exactly.",
    ))
    e1000 = float(x_edge(1000.0))
    out.append(_claim(
        "edge-n1000", -0.722, e1000, 0.001,
        f"x_edge(1000) = 500·log2(0.999) = {e1000:.5f}, which rounds to −0.722.",
    ))
    lim = -1.0 / (2.0 * LN2)
    big = float(x_edge(1e9))
    out.append(_claim(
        "edge-limit", 0.0, float(0.5 * np.log2((1e9 - 1) / 1e9)), 1e-8,
        "The paper's limit (log2 cos γ_edge → 0 as n → ∞) is true but beside the point: the quantity that "
        f"matters, n·log2 cos γ_edge, tends to −1/(2 ln 2) = {lim:.5f} (x_edge(1e9) = {big:.6f}), not 0. "
        "So the edge never passes −0.7213.",
    ))
    xe = x_edge(ns)
    out.append(_claim(
        "epicentre-interval", [-1.0, -0.722], [float(xe.min()), float(xe.max())], [1e-12, 0.001],
        "Holds for the edge: x_edge(n) increases with n from −1 (n = 2) to −0.72171 (n = 1000). The wording "
        "'values of n·log2 cos γ for the highlight epicenter are placed on [−1, −0.722]' is wrong as stated: "
        "it is the epicentre's edge that lies there; the epicentre is [x_edge(n), 0], and over n ∈ [2, 1000] "
        "the epicentres together cover [−1, 0].",
    ))

    # Ω: its fit, its derivative, its extrema
    out.append(_claim(
        # through (0, 1) and (−1, ½): B = Ω(0), A = (Ω(−1) − B)/log2(2)
        "omega-fit", {"A": -0.5, "B": 1.0},
        {"A": float(omega(-1.0) - omega(0.0)), "B": float(omega(0.0)),
         "Omega(0)": float(omega(0.0)), "Omega(-1)": float(omega(-1.0))}, 0.0,
        "A·log2(1−x) + B through (0, 1) and (−1, ½) gives B = 1, A = −½ exactly. Outside [−1, 0] Ω keeps "
        "falling and reaches 0 at x = −3 (then negative); the paper-log method clamps it there.",
    ))
    # the printed ∂Δ/∂γ against the true one, at a few (γ, n)
    gs = np.array([0.05, 0.1, 0.2, 0.3])
    nn = np.array([10.0, 50.0, 5.0, 20.0])
    xx = nn * np.log2(np.cos(gs))
    true_second = nn * np.tan(gs) / (2 * LN2**2 * (1 - xx))
    paper_second = nn * np.sin(gs) / (np.cos(gs) * LN2**2 * (1 - nn * np.log(np.cos(gs)) / LN2))
    ratio = float(np.mean(paper_second / true_second))
    out.append(_claim(
        # printed: ∂Δ/∂γ = −n·cos^(n−1)γ·sin γ + n·sin γ / (cos γ·ln²2·(1 − n·ln cos γ / ln 2)), i.e. its
        # second term is the true one (ratio 1)
        "omega-derivative", {"printed_second_term_over_true": 1.0},
        {"printed_second_term_over_true": ratio}, 1e-9,
        "The printed derivative drops the ½ of Ω: its second term is twice the true one, "
        "n·tan γ / (2·ln²2·(1 − x)). Taken as printed, ∂Δ/∂γ = 0 would need W(−1/(2 ln 2)), which has no real "
        "value (−1/(2 ln 2) = −0.721 < −1/e), so no extremum besides γ = 0. The W argument the paper then "
        "uses, −1/(4 ln 2), is the one the correct derivative gives: 2^x·(1 − x) = 1/(2 ln²2).",
    ))
    out.append(_claim(
        "W-principal", -0.814, w0, 0.001,
        f"W0(−1/(4 ln 2)) = W0({W_ARG:.5f}) = {w0:.6f}, principal branch. The paper's series for W is the "
        "principal branch's Taylor series; it converges only for |z| ≤ 1/e.",
    ))
    out.append(_claim(
        "W-second", -1.23, wm1, 0.01,
        f"'W(−1) = −1.23' does not exist: −1 < −1/e, so W(−1) has no real value (its principal complex value "
        f"is {w_minus1.real:.4f}{w_minus1.imag:+.4f}i) and the paper's series diverges there. The second "
        f"extremum needs the other real branch at the same argument: W₋₁(−1/(4 ln 2)) = {wm1:.5f}; the paper "
        "wrote the branch index as the argument, and its value is 0.018 off.",
    ))

    # Ω's maximum absolute error on the epicentre (union over n: [−1, 0])
    v_abs, x_abs = _argmax(lambda x: np.abs(delta_omega(x)), -1.0, 0.0)
    x1_paper = 1.0 + (-0.814) / LN2          # γ = arccos(exp((−0.814 + ln 2)/n)) in x
    inside_all = bool(x_abs >= float(x_edge(lo_n)) and x_abs >= lim)
    out.append(_claim(
        "omega-max-abs", {"value": 2.098e-3, "x": x1_paper, "inside_epicentre": True},
        {"value": v_abs, "x": x_abs, "inside_epicentre": inside_all}, {"value": 1e-6, "x": 1e-3, "inside_epicentre": 0},
        f"Max |Δ| over the epicentre is {v_abs:.4e} at x = {x_abs:.5f} = 1 + W0/ln 2 "
        f"(γ = arccos(exp((W0 + ln 2)/n))), inside the epicentre for every n ≥ 2 (edge ≤ {lim:.4f}); it is "
        "also Ω's maximum on all of [−1, 0]. Labels in the paper are inconsistent: the roots are listed as "
        "γ1, γ2 (W points), γ3 = 0, then relabelled γ1 = 0, γ2, γ3, and the errors quoted as Δ(γ0), Δ(γ1), "
        "Δ(γ2); and they are 'substituted into (2.11)', an equation this paper does not have (it is (4)).",
    ))

    # its second extremum
    x2_true = 1.0 + wm1 / LN2
    x2_paper = 1.0 + (-1.23) / LN2
    d2_true = float(abs(delta_omega(x2_true)))
    d2_paper_pt = float(abs(delta_omega(x2_paper)))
    n_star = brentq(lambda n: float(x_edge(n)) - x2_true, 2.0, 1000.0)
    out.append(_claim(
        "omega-second-extremum", {"value": 1.703e-3, "x": x2_paper}, {"value": d2_true, "x": x2_true},
        {"value": 1e-6, "x": 1e-3},
        f"The true second extremum (W₋₁ = {wm1:.5f}) is |Δ| = {d2_true:.4e} at x = {x2_true:.5f}. The paper's "
        f"1.703e-3 is |Δ| at its own point x = {x2_paper:.4f} (from W = −1.23): {d2_paper_pt:.4e} — not an "
        "extremum (Δ′ ≠ 0 there).",
    ))
    out.append(_claim(
        # the paper: all critical points inside [0, arctg(1/√(n−1))], for every n up to its 1000
        "omega-extrema-inside", {"second_extremum_inside_for_n_up_to": 1000.0},
        {"second_extremum_inside_for_n_up_to": n_star}, 0.0,
        f"Only the first extremum (x = {x_abs:.4f}) always lies in the epicentre. The second (x = {x2_true:.4f}) "
        f"lies beyond the edge once n > {n_star:.2f} (x_edge(n) > {x2_true:.4f}), i.e. for most of the "
        "paper's n range it is in the fading zone.",
        relation=">=",
    ))

    # Ω's maximum relative error on the epicentre
    v_rel, x_rel = _argmax(lambda x: np.abs(delta_omega(x)) / np.exp2(x), -1.0, 0.0)
    x_rel_formula = 1.0 + 1.0 / (w0 * LN2)   # arccos(exp((1 + ln2·W)/(n·W))) in x, principal W
    n_rel = brentq(lambda n: float(x_edge(n)) - x_rel, 2.0, 1000.0)
    out.append(_claim(
        "omega-max-rel", {"value": 0.0029, "x": x_rel_formula}, {"value": v_rel, "x": x_rel},
        {"value": 1e-4, "x": 1e-4},
        f"Max |Δ|/cos^n γ over the epicentre is {100 * v_rel:.4f}% at x = {x_rel:.5f}; the paper's point "
        "arccos(exp((1 + ln2·W)/(n·W))) is x = 1 + 1/(W·ln 2) and matches with the principal W0 = −0.814 "
        "(the same W as for the absolute maximum, although this point sits near the second absolute "
        f"extremum, not the first). It is in the epicentre only for n ≤ {n_rel:.2f}; for larger n the "
        "epicentre maximum is smaller.",
    ))

    # f1 on [−2, 0]
    f1_abs, f1_x = _argmax(lambda x: np.abs(np.exp2(x) - poly(f1, x)), models.PAPER_SWITCH, 0.0)
    f1_rel_epi, f1_rel_x = _argmax(lambda x: np.abs(np.exp2(x) - poly(f1, x)) / np.exp2(x), -1.0, 0.0)
    f1_rel_all, f1_rel_all_x = _argmax(lambda x: np.abs(np.exp2(x) - poly(f1, x)) / np.exp2(x),
                                       models.PAPER_SWITCH, 0.0)
    out.append(_claim(
        "f1-max-abs", {"value": 0.0154}, {"value": f1_abs, "x": f1_x}, 1e-4,
        f"max |2^x − f1| on [−2, 0] = {f1_abs:.5f} at x = {f1_x:.4f} (Fig. 2).",
    ))
    out.append(_claim(
        "f1-max-rel", {"epicentre": 0.023}, {"epicentre": f1_rel_epi, "x": f1_rel_x, "on_[-2,0]": f1_rel_all},
        0.0,
        f"On the epicentre [−1, 0] f1's relative error peaks at {100 * f1_rel_epi:.2f}% (x = {f1_rel_x:.3f}), "
        f"within the paper's 2.3%; over f1's own interval [−2, 0] it reaches {100 * f1_rel_all:.1f}% "
        f"(at x = {f1_rel_all_x:g}), which the paper does not say.",
        relation="<=",
    ))

    # f2 in the blooming zone
    f2_abs, f2_x = _argmax(lambda x: np.abs(np.exp2(x) - poly(f2, x)), models.PAPER_CUTOFF, models.PAPER_SWITCH)
    vertex = -f2[1] / (2 * f2[2])
    x05 = brentq(lambda x: float(poly(f2, x) - np.exp2(x)) - 0.05, models.PAPER_CUTOFF, vertex)
    out.append(_claim(
        "f2-blooming", {"value": 0.05}, {"value": f2_abs, "x": f2_x}, 0.0,
        f"max |2^x − f2| on [−8, −2] = {f2_abs:.4f} at x = {f2_x:g}, twice the claimed 0.05: below its vertex "
        f"(x = {vertex:.3f}) f2 turns upward, to {float(poly(f2, -8.0)):.4f} at x = −8 where 2^x = 0.0039. "
        f"The error stays ≤ 0.05 only for x ≥ {x05:.3f}.",
        relation="<=",
    ))

    # eq. (5): the adherent point, and where the derivatives match
    def roots(p, q):
        d = np.array(p) - np.array(q)  # c0, c1, c2 of f1 − f2
        return sorted(float(r.real) for r in np.roots(d[::-1]) if abs(r.imag) < 1e-12)

    r_eq5 = roots(f1, f2_eq5)
    r_printed = roots(f1, f2)
    adh = max(r_eq5)  # the one nearer the epicentre
    out.append(_claim(
        "adherent-point", -1.205, adh * LN2, 0.001,
        f"Eq. (5) (with its 0.645, 0.232) has roots x = {r_eq5[1]:.4f} and {r_eq5[0]:.4f}; the first is the "
        f"paper's γ = arccos(exp(−1.205/n)), since n·ln cos γ = x·ln 2 = {adh * LN2:.4f}. But eq. (5) contradicts "
        f"the printed f2 (0.64, 0.227): the printed f1 and f2 cross at x = {r_printed[1]:.4f} and "
        f"{r_printed[0]:.4f}, and neither pair meets at −2, where the paper switches "
        f"(jump there {float(poly(f2, -2.0) - poly(f1, -2.0)):+.4f}). The paper later calls this point the "
        "'inflection point'.",
    ))
    dm_eq5 = -(f1[1] - f2_eq5[1]) / (2 * (f1[2] - f2_eq5[2]))
    dm_printed = -(f1[1] - f2[1]) / (2 * (f1[2] - f2[2]))
    gap = float(poly(f1, dm_eq5) - poly(f2_eq5, dm_eq5))
    out.append(_claim(
        "derivative-match", -1.282, dm_eq5 * LN2, 0.0015,
        f"The printed derivative of (5) is −(n·tan γ/ln 2)·(0.385 + 0.208·x), zero at x = −0.385/0.208 = "
        f"{dm_eq5:.4f}, i.e. n·ln cos γ = {dm_eq5 * LN2:.4f} (the paper's −1.282 is one unit off in the last "
        f"digit). There f1 − f2 = {gap:+.4f}, so the curves nearly touch, as the paper says. With the printed "
        f"f2 the derivatives match at x = {dm_printed:.4f} instead.",
    ))
    out.append(_claim(
        "second-derivatives", {"f1'' - f2''": 0.0},
        {"f1''": 2 * f1[2], "f2''": 2 * f2[2], "f1'' - f2''": 2 * f1[2] - 2 * f2[2]}, 1e-9,
        "The paper requires 'equal 2-order derivatives at the adherent point'; f1'' = 0.248 and f2'' = 0.04 "
        "(printed and eq. (5) alike), so neither pair satisfies it.",
    ))

    # q = 8: the blooming zone's edge
    q = 8.0
    xq = float(10.0 * np.log2(np.cos(np.arccos(np.exp(-LN2 * q / 10.0)))))
    out.append(_claim(
        "blooming-edge", 8.0, xq, 1e-9,
        f"n·log2 cos(arccos(exp(−ln 2·q/n))) = −q = {xq:.6g} (any n; n = 10 shown): the printed '8' lost its "
        "sign. −8 is the end of f2's interval, where cos^n γ = 2^−8.",
    ))

    # the Chebyshev construction, K = 3
    from .fit import paper_construction

    for row in paper_construction():
        diff = float(np.max(np.abs(np.array(row["chebyshev"]) - np.array(row["printed"]))))
        a, b = row["interval"]
        name = row["name"]
        out.append(_claim(
            f"chebyshev-{name}", list(row["printed"]), list(row["chebyshev"]), 0.0005,
            f"The paper's formula (K = 3, with the −c0/2 term) on [{a:g}, {b:g}] gives "
            + ", ".join(f"{c:.4f}" for c in row["chebyshev"])
            + f" (max error {row['chebyshev_max_abs_error']:.4f}) against the printed "
            + ", ".join(f"{c:g}" for c in row["printed"])
            + f" (max error {row['printed_max_abs_error']:.4f}); largest coefficient difference {diff:.4f}. "
            + ("Close but not equal: the printed f1 is pinned to 1 at x = 0, the formula's is not."
               if name == "f1" else
               "The printed f2 is not what the formula gives on [−8, −2]; the formula's own quadratic is "
               "about four times more accurate there."),
        ))
    return out



# --- every method ------------------------------------------------------------------------------

def n_grid() -> np.ndarray:
    """n ∈ [1, 1000], log-spaced, with 1, 2, 10, 100, 1000 included."""
    return np.unique(np.concatenate([np.geomspace(1.0, 1000.0, 46), [1.0, 2.0, 10.0, 100.0, 1000.0]]))


def max_abs_error(method_id: str) -> tuple[float, dict]:
    """Max |method − max(t, 0)^n| over the (t, n) grid, i.e. over all x ≤ 0 (and t ≤ 0)."""
    worst, where = 0.0, {}
    for n in n_grid():
        t = advice.t_grid(n)
        err = np.abs(models.evaluate(method_id, t, n) - np.power(np.maximum(t, 0.0), n))
        i = int(np.argmax(err))
        if err[i] > worst:
            worst, where = float(err[i]), {"n": float(n), "t": float(t[i])}
    if models.get(method_id).uses_x:
        # a function of x alone: one fine sweep of x (t = 2^x, n = 1) catches narrow peaks
        xs = advice.x_sweep()
        err = np.abs(method_value(method_id, xs, 1.0) - np.exp2(xs))
        i = int(np.argmax(err))
        if err[i] > worst:
            worst, where = float(err[i]), {"n": 1.0, "t": float(np.exp2(xs[i]))}
    return worst, where


def max_rel_error_epicentre(method_id: str) -> float:
    """Max |method − cos^n γ| / cos^n γ over x ∈ [x_edge(n), 0], n ∈ [2, 1000] (see module doc)."""
    worst = 0.0
    for n in n_grid():
        if n < EPICENTRE_N[0]:
            continue
        xs = np.linspace(float(x_edge(n)), 0.0, 4001)
        rel = np.abs(error_curve(method_id, xs, n)) / np.exp2(xs)
        worst = max(worst, float(rel.max()))
    if models.get(method_id).uses_x:
        xs = np.linspace(-1.0, 0.0, 200_001)
        worst = max(worst, float((np.abs(error_curve(method_id, xs, 1.0)) / np.exp2(xs)).max()))
    return worst


def method_table() -> list[dict]:
    """One row per method in models.METHODS (JSON shape of `phong-approx models --json`)."""
    rows = []
    for mid in models.METHODS:
        rows.append({
            "id": mid,
            "max_abs_error": max_abs_error(mid)[0],
            "max_rel_error_epicentre": max_rel_error_epicentre(mid),
            "ops": models.op_counts(mid),
            "division": models.needs_division(mid),
            "angle": models.needs_angle(mid),
        })
    return rows
