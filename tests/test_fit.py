"""The fitter: it reproduces the shipped refits, meets the constraints, and the refits meet their targets."""

import math

import numpy as np
import pytest
from phong_approx.core import models
from phong_pipeline.study import fit

# Reproduction tolerance: knots are shipped rounded to 4 decimals, so one unit there; coefficients
# within 1e-4 (a one-unit knot shift moves them by about that much). The run is deterministic, so on
# the pinned scipy the match is exact; the tolerance only absorbs platform noise in the LP solver.
KNOT_TOL = 1e-4 + 1e-12
COEFF_TOL = 1e-4


@pytest.fixture(scope="module")
def fits():
    return {k: fit.fit(k) for k in (2, 3, 4)}


def _max_error_all_x(method_id):
    """Independent of the fitter: the method's program over x ∈ [-60, 0], via t = 2^x, n = 1."""
    xs = np.concatenate([np.linspace(-14.0, 0.0, 1_400_001), np.linspace(-60.0, -14.0, 4601)])
    return float(np.max(np.abs(models.evaluate(method_id, np.exp2(xs), 1.0) - np.exp2(xs))))


@pytest.mark.parametrize("k", [2, 3, 4])
def test_fit_reproduces_shipped_refits(fits, k):
    got = fits[k].pieces
    shipped = models.REFIT_PIECES[k]
    assert len(got) == len(shipped) == k
    for (lo, hi, c), (slo, shi, sc) in zip(got, shipped, strict=True):
        assert abs(lo - slo) <= KNOT_TOL and abs(hi - shi) <= KNOT_TOL
        assert np.max(np.abs(np.array(c) - np.array(sc))) <= COEFF_TOL, (k, c, sc)
    assert fits[k].check["max_abs_error"] == pytest.approx(_max_error_all_x(f"refit-{k}"), abs=2e-6)


def test_refit_targets():
    e4 = _max_error_all_x("refit-4")
    e3 = _max_error_all_x("refit-3")
    e2 = _max_error_all_x("refit-2")
    assert e4 <= 0.0025           # the target
    # The issue asks refit-3 ≤ 0.005; under its constraints (1 at 0, continuous, 0 at the cut-off) the
    # optimum is 0.00524 (see test_refit3_constrained_optimum): we hold the fitted value to that.
    assert e3 <= 0.00525
    assert e2 < 0.0154            # better than the paper's f1 alone on [-2, 0]
    assert e4 < e3 < e2


def test_refit3_constrained_optimum():
    """Different starts of the knot search all end at ≈ 0.00524 > 0.005: the constraints, not the
    search, decide (when investigated: dropping p(0) = 1 reaches 0.00487, dropping continuity 0.00404)."""
    for start in ([0.0, -1.2, -3.3, -7.2], [0.0, -1.7, -4.0, -8.4], [0.0, -1.0, -2.8, -6.8]):
        from scipy.optimize import minimize

        def obj(z):
            return fit.solve_lp(np.concatenate([[0.0], -np.cumsum(np.exp(z))]))[0]

        z0 = np.log(-np.diff(start))
        r = minimize(obj, z0, method="Nelder-Mead", options={"xatol": 1e-5, "fatol": 1e-10, "maxfev": 900})
        assert 0.00522 <= r.fun <= 0.00526, (start, r.fun)


@pytest.mark.parametrize("k", [2, 3, 4])
def test_fit_meets_constraints_exactly(fits, k):
    pieces = fits[k].pieces
    assert pieces[0][2][0] == 1.0 and pieces[0][1] == 0.0
    for (lo, _hi, c), (_lo2, hi2, c2) in zip(pieces, pieces[1:], strict=False):
        assert hi2 == lo
        assert abs(np.polyval(c[::-1], lo) - np.polyval(c2[::-1], lo)) <= 1e-12
    assert abs(np.polyval(pieces[-1][2][::-1], pieces[-1][0])) <= 1e-12
    assert fits[k].check["min_end_slope"] >= 0.0
    # tail: below the cut-off the error is 2^x, largest at the cut-off, and no piece does worse
    assert fits[k].check["max_abs_error"] >= 2.0 ** fits[k].cutoff
    # the fit is near-equioscillating: the LP's grid error is within 0.1% of the fine-grid error
    assert fits[k].check["max_abs_error"] == pytest.approx(fits[k].lp_error, rel=1e-3)


def test_solve_lp_equalities_and_single_linear_piece():
    # degree 1, one piece, p(0) = 1 and p(c) = 0 leave no freedom: p = 1 − x/c
    for c in (-3.0, -5.5):
        err, coeffs = fit.solve_lp([0.0, c], degree=1)
        np.testing.assert_allclose(coeffs[0], [1.0, -1.0 / c], atol=1e-9)
        xs = fit.cheb_grid(c, 0.0, fit.SEARCH_GRID)
        assert err == pytest.approx(np.max(np.abs(1 - xs / c - np.exp2(xs))), abs=1e-9)
    # quadratic pieces on fixed knots: constraints hold, slopes at the ends ≥ the margin
    b = [0.0, -1.5, -4.0, -8.0]
    err, coeffs = fit.solve_lp(b)
    assert coeffs[0][0] == pytest.approx(1.0, abs=1e-12)
    for i in range(2):
        assert np.polyval(coeffs[i][::-1], b[i + 1]) == pytest.approx(np.polyval(coeffs[i + 1][::-1], b[i + 1]),
                                                                     abs=1e-9)
    assert np.polyval(coeffs[2][::-1], -8.0) == pytest.approx(0.0, abs=1e-9)
    for i in range(3):
        for xv in (b[i], b[i + 1]):
            assert coeffs[i][1] + 2 * coeffs[i][2] * xv >= fit.DERIV_MARGIN - 1e-9
    assert err >= 2.0**-8


def test_fixed_cutoff_and_degree_one():
    r = fit.fit(3, cutoff=-8.0)
    assert r.cutoff == -8.0 and r.pieces[-1][0] == -8.0
    assert r.check["max_abs_error"] >= 2.0**-8
    r1 = fit.fit(2, degree=1)
    assert all(len(c) == 2 for _lo, _hi, c in r1.pieces)
    assert r1.check["min_end_slope"] >= 0.0
    assert r1.check["max_abs_error"] > _max_error_all_x("refit-2")   # lines do worse than quadratics
    with pytest.raises(ValueError, match="degree 3"):
        fit.fit(2, degree=3)


def test_paper_chebyshev_is_the_interpolant_at_chebyshev_nodes():
    # the formula with the −c0/2 term is Chebyshev interpolation: exact at the K nodes, exact for
    # polynomials of degree < K
    for a, b in ((-2.0, 0.0), (-8.0, -2.0)):
        c = fit.paper_chebyshev(a, b, 3)
        nodes = 0.5 * (b + a) + 0.5 * (b - a) * np.cos(np.pi * (np.arange(1, 4) - 0.5) / 3)
        np.testing.assert_allclose(np.polyval(c[::-1], nodes), np.exp2(nodes), atol=1e-12)
        q = (0.3, -0.2, 0.05)
        np.testing.assert_allclose(fit.paper_chebyshev(a, b, 3, f=lambda x, q=q: q[0] + q[1] * x + q[2] * x * x),
                                   q, atol=1e-12)
    # and independently via numpy's Chebyshev interpolation on [-2, 0]
    ref = np.polynomial.Chebyshev.interpolate(np.exp2, 2, domain=[-2.0, 0.0]).convert(
        kind=np.polynomial.Polynomial).coef
    np.testing.assert_allclose(fit.paper_chebyshev(-2.0, 0.0, 3), ref, atol=1e-12)


def test_paper_construction_rows():
    rows = {r["name"]: r for r in fit.paper_construction()}
    assert rows["f1"]["printed"] == list(models.PAPER_F1)
    assert rows["f2"]["interval"] == [-8.0, -2.0]
    # printed f2's error on its interval: at x = -8, f2 = 0.104 against 2^-8
    assert rows["f2"]["printed_max_abs_error"] == pytest.approx(0.104 - 2.0**-8, abs=1e-9)
    assert rows["f2"]["chebyshev_max_abs_error"] < rows["f2"]["printed_max_abs_error"] / 3
    assert math.isclose(rows["f1"]["chebyshev"][0], 0.9915, abs_tol=1e-4)


# --- cubic-pow4: 2^x ≈ p(x)^4 (fit_power) ------------------------------------------------------

@pytest.mark.parametrize("mid", list(models.POW_POLYS))
def test_fit_power_reproduces_shipped_cubic_pow(mid):
    from phong_pipeline.study import fit_power

    pp = models.POW_POLYS[mid]
    got = fit_power.fit(pp["power"], pp["degree"])
    assert (got["power"], got["degree"]) == (pp["power"], pp["degree"]) == (int(mid[-1]), 3)
    assert abs(got["cutoff"] - pp["cutoff"]) <= KNOT_TOL
    assert np.max(np.abs(np.array(got["coeffs"]) - np.array(pp["coeffs"]))) <= COEFF_TOL
    ch = got["check"]
    # 1 (a hair above, clamped to 1) at x = 0, exactly 0 at the cut-off, monotone, negative below it
    assert ch["value_at_0"] == pytest.approx(fit_power.TOP, abs=1e-15) and ch["value_at_cutoff"] == 0.0 and ch["min_slope"] > 0
    assert ch["sign_change_below_cutoff"] == []
    # the fitter's own check agrees with the shipped program's error over all x (independent grid)
    assert ch["max_abs_error"] == pytest.approx(_max_error_all_x(mid), abs=2e-6)
    # the cut-off search finds the best cut-off: no point of a coarse scan of its range does better
    lo, hi = fit_power.cutoff_range(pp["power"])
    scan = {float(c): fit_power.power_lp(pp["power"], pp["degree"], float(c), fit_power.SEARCH_GRID, 4)[0]
            for c in np.arange(lo, hi + 1e-9, 1.0)}
    assert fit_power.power_lp(pp["power"], pp["degree"], got["cutoff"], fit_power.SEARCH_GRID, 4)[0] <= min(scan.values())


def test_cubic_pow4_target_against_double_pow():
    """The issue's target: max abs error ≤ 1e-3 for all n in [1, 1000] and cos γ in [0, 1], on a grid
    that is not the fitter's (random cosines and exponents, plus the epicentre of every n), against
    float64 pow, with the program run in float32 as a shader runs it."""
    rng = np.random.default_rng(22)
    n = np.concatenate([np.geomspace(1.0, 1000.0, 400), rng.uniform(1.0, 1000.0, 200)])[:, None]
    t = np.concatenate([np.linspace(0.0, 1.0, 2001), rng.uniform(0.0, 1.0, 2000), 1.0 - np.geomspace(1e-7, 0.5, 500)])
    ref = np.power(t[None, :].astype(np.float64), n)
    got = models.evaluate("cubic-pow4", t[None, :].astype(np.float32), n.astype(np.float32), np.float32)
    err = np.abs(got.astype(np.float64) - ref)
    assert err.max() <= 1e-3, err.max()
    assert err.max() > 3e-4  # the fitted minimax level (4.8e-4) is reached: the grid does see it
    assert got[:, 0].max() < 1e-15 and np.all(got[:, 2000] == 1.0)  # 0 at cos γ = 0, 1 at cos γ = 1
    # positive control: a coefficient off by 1% breaks the target
    pp = dict(models.POW_POLY)
    c = list(pp["coeffs"])
    c[2] *= 1.01
    ops, out = models.power_poly_ops(pp["power"], pp["cutoff"], c)
    bad = models.Method("bad", "bad", tuple(ops), out)
    assert np.abs(models.evaluate(bad, t[None, :], n) - ref).max() > 1e-3


def _independent_grid():
    """(t, n) pairs for the ≤ 1e-4 target, built here and nowhere else: cosines uniform, random and crowded
    towards 1, exponents log-spaced, random and the integers up to 64, with the whole of every method's
    visible range 2^x ∈ [2^-17, 1] swept finely in x at a few exponents (t = 2^(x/n))."""
    rng = np.random.default_rng(33)
    n1 = np.concatenate([np.geomspace(1.0, 1000.0, 300), rng.uniform(1.0, 1000.0, 150), np.arange(1.0, 65.0)])
    t1 = np.concatenate([np.linspace(0.0, 1.0, 1501), rng.uniform(0.0, 1.0, 1500), 1.0 - np.geomspace(1e-8, 0.5, 700)])
    tt, nn = np.meshgrid(t1, n1)
    xs = np.concatenate([np.linspace(-17.0, 0.0, 170_001), -rng.uniform(0.0, 2.0, 20_000)])
    n2 = np.array([1.0, 7.3, 100.0, 1000.0])[:, None]
    t2 = np.exp2(xs[None, :] / n2)
    n2 = np.broadcast_to(n2, t2.shape)
    return np.concatenate([tt.ravel(), t2.ravel()]), np.concatenate([nn.ravel(), n2.ravel()])


def _errors_on(method, t, n):
    """max |method − t^n| against numpy's float64 power, the method run in float64 and in float32 (the
    inputs rounded to float32 first, as a shader gets them; the reference from those same inputs)."""
    t32, n32 = t.astype(np.float32), n.astype(np.float32)
    ref32 = np.power(t32.astype(np.float64), n32.astype(np.float64))
    e64 = np.abs(models.evaluate(method, t, n) - np.power(t, n)).max()
    e32 = np.abs(models.evaluate(method, t32, n32, np.float32).astype(np.float64) - ref32).max()
    return float(e64), float(e32)


def test_cubic_pow8_target_against_double_pow():
    """The target: max abs error ≤ 1e-4 over n in [1, 1000] and cos γ in [0, 1], on a grid of its own
    (not the fitter's, not ``analysis``'), against numpy's float64 power, in float64 and float32; and the
    shipped coefficients' own d-form polynomial (not the program) agrees."""
    t, n = _independent_grid()
    e64, e32 = _errors_on("cubic-pow8", t, n)
    assert e64 <= 1e-4 and e32 <= 1e-4, (e64, e32)
    assert e64 > 5e-5  # the fitted minimax level (6.0e-5) is reached: the grid does see it
    pp = models.POW_POLYS["cubic-pow8"]
    d = n * np.log2(np.maximum(t, 1e-300)) + pp["cutoff"]
    c = pp["coeffs"]
    direct = np.clip(d * (c[0] + d * (c[1] + d * c[2])), 0.0, 1.0) ** 8
    assert np.abs(direct - np.power(t, n)).max() <= 1e-4
    # float32 costs it little: x is not rounded through x + cut-off (the program's Horner runs in x)
    assert abs(e32 - e64) <= 2e-6
    # positive controls on the same grid: cubic-pow4 (4.8e-4) misses the target, and so does cubic-pow8
    # with one coefficient 0.1 % off
    assert min(_errors_on("cubic-pow4", t, n)) > 1e-4
    cb = list(c)
    cb[2] *= 1.001
    ops, out = models.power_poly_ops(8, pp["cutoff"], cb, "x")
    assert min(_errors_on(models.Method("bad", "bad", tuple(ops), out), t, n)) > 1e-4


def test_fit_power_cutoff_range_follows_the_power(monkeypatch):
    """Positive control for the cut-off range: the range cubic-pow4 was searched in, (6, 16), stops
    cubic-pow8's search at its edge, eight times less accurate."""
    from phong_pipeline.study import fit_power

    assert fit_power.cutoff_range(4) == (6.0, 16.0) and fit_power.cutoff_range(2) == (6.0, 16.0)
    monkeypatch.setattr(fit_power, "cutoff_range", lambda power: (6.0, 16.0))
    old = fit_power.fit(8, 3)
    assert old["cutoff"] >= 15.99 and old["check"]["max_abs_error"] > 5e-4


def test_fit_power_cli_errors(capsys):
    from phong_pipeline import cli

    assert cli.main(["fit", "--power", "3"]) == 2
    assert "--power must be 2, 4, 8 or 16" in capsys.readouterr().err
    assert cli.main(["fit"]) == 2
    assert "--segments K" in capsys.readouterr().err
    assert cli.main(["fit", "--power", "4", "--segments", "2"]) == 2
