"""`models` analysis: every claim recomputed independently here, its verdict, and the method table."""

import math

import numpy as np
import pytest
from phong_approx.core import models
from phong_pipeline.commands import models as cmd_models
from phong_pipeline.study import analysis
from scipy.optimize import brentq
from scipy.special import lambertw

LN2 = math.log(2.0)
F1, F2 = models.PAPER_F1, models.PAPER_F2


def om(x):
    return 1.0 - 0.5 * np.log2(1.0 - x)


def d_abs(x):          # dΔ/dx with Δ = 2^x − Ω
    return LN2 * 2.0**x - 1.0 / (2 * LN2 * (1 - x))


def d_rel(x):          # d/dx of Ω·2^-x (relative error = 1 − Ω·2^-x)
    return (1.0 / (2 * LN2 * (1 - x)) - LN2 * om(x)) * 2.0**-x


@pytest.fixture(scope="module")
def claims():
    cs = analysis.claims()
    return {c["id"]: c for c in cs}


@pytest.fixture(scope="module")
def table():
    return {r["id"]: r for r in analysis.method_table()}


# the verdict each claim must get (each is justified by a test below)
EXPECTED_HOLDS = {
    "n-range": False, "epicentre-edge": True, "edge-n2": True, "edge-n1000": True, "edge-limit": True,
    "epicentre-interval": True, "omega-fit": True, "omega-derivative": False, "W-principal": True,
    "W-second": False, "omega-max-abs": True, "omega-second-extremum": False, "omega-extrema-inside": False,
    "omega-max-rel": True, "f1-max-abs": True, "f1-max-rel": True, "f2-blooming": False,
    "adherent-point": True, "derivative-match": True, "second-derivatives": False, "blooming-edge": False,
    "chebyshev-f1": False, "chebyshev-f2": False,
}


def test_claim_shape_and_verdicts(claims):
    assert set(claims) == set(EXPECTED_HOLDS)
    for cid, c in claims.items():
        assert set(c) == {"id", "paper", "recomputed", "tolerance", "relation", "holds", "note"}
        assert isinstance(c["holds"], bool) and c["note"]
        assert c["holds"] is EXPECTED_HOLDS[cid], cid


def _leaves(v):
    if isinstance(v, dict):
        return [x for k in v for x in _leaves(v[k])]
    if isinstance(v, list | tuple):
        return [x for e in v for x in _leaves(e)]
    return [v]


def test_every_verdict_comes_from_paper_recomputed_and_tolerance(claims):
    """One rule for all: the verdict is recomputed here from the three values, and it moves with them."""
    for cid, c in claims.items():
        assert all(isinstance(x, int | float) for x in _leaves(c["paper"])), cid  # numbers, not prose
        assert analysis.verdict(c["paper"], c["recomputed"], c["tolerance"], c["relation"]) is c["holds"], cid
        # the paper's own value always agrees with itself; a tolerance covering the gap flips a "no"
        assert analysis.verdict(c["paper"], c["paper"], 0.0, c["relation"]), cid
        if not c["holds"] and not any(isinstance(x, bool) for x in _leaves(c["paper"])):
            assert analysis.verdict(c["paper"], c["recomputed"], 1e12, c["relation"]), cid


def test_verdict_rule():
    v = analysis.verdict
    assert v(0.0154, 0.01545, 1e-4) and not v(0.0154, 0.0156, 1e-4)
    assert v(0.05, 0.04, 0.0, "<=") and not v(0.05, 0.1, 0.0, "<=")
    assert v(1000.0, 2000.0, 0.0, ">=") and not v(1000.0, 13.7, 0.0, ">=")
    assert v({"a": 1.0}, {"a": 1.0, "extra": 99.0}, 0.0)  # only the paper's statements are judged
    assert not v({"a": 1.0, "b": 2.0}, {"a": 1.0, "b": 2.5}, {"a": 0.0, "b": 0.1})
    assert v([1.0, 2.0], [1.0, 2.05], [0.0, 0.1]) and not v([1.0, 2.0], [1.1, 2.0], [0.0, 0.1])
    assert v(True, True, 0) and not v(True, False, 0)
    assert not v(1.0, float("nan"), 1.0)
    with pytest.raises(ValueError):
        v(1.0, 1.0, 0.0, "~")


def test_x_edge():
    for n in (2.0, 3.0, 10.0, 1000.0):
        g = math.atan(1 / math.sqrt(n - 1))
        assert analysis.x_edge(n) == pytest.approx(n * math.log2(math.cos(g)), abs=1e-12)
    assert analysis.x_edge(2.0) == -1.0
    assert analysis.x_edge(1000.0) == pytest.approx(-0.72171, abs=1e-5)


def test_epicentre_claims(claims):
    lo, hi = claims["epicentre-interval"]["recomputed"]
    assert lo == -1.0 and hi == pytest.approx(500 * math.log2(0.999), abs=1e-12)
    assert round(hi, 3) == -0.722
    assert claims["edge-n1000"]["recomputed"] == pytest.approx(hi, abs=1e-12)
    # n·log2 cos γ_edge → −1/(2 ln 2): the limit the note must state
    assert f"{-1 / (2 * LN2):.5f}" in claims["edge-limit"]["note"]
    assert abs(claims["edge-limit"]["recomputed"]) < 1e-8
    assert claims["epicentre-edge"]["recomputed"]["max_angle_diff"] < 1e-9


def test_lambert_w_claims(claims):
    w0 = brentq(lambda w: w * math.exp(w) + 1 / (4 * LN2), -1.0, 0.0, xtol=1e-15)
    wm1 = brentq(lambda w: w * math.exp(w) + 1 / (4 * LN2), -3.0, -1.0, xtol=1e-15)
    assert claims["W-principal"]["recomputed"] == pytest.approx(w0, abs=1e-10)
    assert round(w0, 3) == -0.814
    assert claims["W-second"]["recomputed"] == pytest.approx(wm1, abs=1e-10)
    assert round(wm1, 2) != -1.23
    # W(−1) is not real (−1 < −1/e): the claim's note must say so
    assert "no real value" in claims["W-second"]["note"]


def test_omega_extrema(claims):
    x1 = brentq(d_abs, -0.5, -0.01, xtol=1e-15)
    x2 = brentq(d_abs, -1.0, -0.5, xtol=1e-15)
    c = claims["omega-max-abs"]["recomputed"]
    assert c["x"] == pytest.approx(x1, abs=1e-6)
    assert c["value"] == pytest.approx(2.0**x1 - om(x1), abs=1e-12)
    assert round(c["value"], 6) == 0.002098
    # it is the maximum on [−1, 0]: endpoints give 0, the other extremum less
    assert abs(2.0**x2 - om(x2)) < c["value"] and om(-1.0) == 0.5
    c2 = claims["omega-second-extremum"]["recomputed"]
    assert c2["x"] == pytest.approx(x2, abs=1e-9)
    assert c2["value"] == pytest.approx(abs(2.0**x2 - om(x2)), abs=1e-12)
    assert round(c2["value"], 6) == 0.001719           # not the paper's 1.703e-3
    xp = 1 + (-1.23) / LN2                              # the paper's point, from W = −1.23
    assert round(abs(2.0**xp - om(xp)), 6) == 0.001703
    # second extremum leaves the epicentre where x_edge(n) = x2
    n_star = brentq(lambda n: analysis.x_edge(n) - x2, 2, 1000)
    assert claims["omega-extrema-inside"]["recomputed"]["second_extremum_inside_for_n_up_to"] == \
        pytest.approx(n_star, rel=1e-6)
    assert 13 < n_star < 14


def test_omega_derivative_claim(claims):
    # finite-difference ∂Δ/∂γ against the paper's printed expression: the second term is doubled
    g, n = 0.2, 7.0

    def delta(gam):
        x = n * math.log2(math.cos(gam))
        return math.cos(gam) ** n - 1 + 0.5 * math.log2(1 - x)

    h = 1e-6
    fd = (delta(g + h) - delta(g - h)) / (2 * h)
    first = -n * math.cos(g) ** (n - 1) * math.sin(g)
    printed_second = n * math.sin(g) / (math.cos(g) * LN2**2 * (1 - n * math.log(math.cos(g)) / LN2))
    assert fd == pytest.approx(first + printed_second / 2, rel=1e-6)
    assert claims["omega-derivative"]["recomputed"]["printed_second_term_over_true"] == pytest.approx(2.0)


def test_omega_max_rel(claims):
    xr = brentq(d_rel, -1.0, -0.5, xtol=1e-15)
    c = claims["omega-max-rel"]["recomputed"]
    assert c["x"] == pytest.approx(xr, abs=1e-6)
    assert c["value"] == pytest.approx(abs(2.0**xr - om(xr)) / 2.0**xr, abs=1e-12)
    assert round(c["value"], 4) == 0.0029
    # the paper's location formula with the principal branch
    w0 = float(lambertw(-1 / (4 * LN2)).real)
    assert xr == pytest.approx(1 + 1 / (w0 * LN2), abs=1e-9)


def test_f1_f2_claims(claims):
    def e1(x):
        return 2.0**x - (F1[0] + F1[1] * x + F1[2] * x * x)

    def de1(x):
        return LN2 * 2.0**x - (F1[1] + 2 * F1[2] * x)

    xs = [brentq(de1, a, b) for a, b in ((-1.0, -0.1), (-2.0, -1.0))]
    cand = [abs(e1(x)) for x in xs + [-2.0, 0.0]]
    assert claims["f1-max-abs"]["recomputed"]["value"] == pytest.approx(max(cand), abs=1e-10)
    assert round(max(cand), 4) == 0.0154
    rel = claims["f1-max-rel"]["recomputed"]
    assert rel["on_[-2,0]"] == pytest.approx((F1[0] - 2 * F1[1] + 4 * F1[2] - 0.25) / 0.25, abs=1e-9)
    xg = np.linspace(-1, 0, 100_001)
    assert rel["epicentre"] == pytest.approx(np.max(np.abs(e1(xg)) / 2.0**xg), abs=1e-8)
    assert rel["epicentre"] <= 0.023
    # f2: worst at x = −8, where it has turned upward
    f2m8 = F2[0] - 8 * F2[1] + 64 * F2[2]
    assert claims["f2-blooming"]["recomputed"]["value"] == pytest.approx(f2m8 - 2.0**-8, abs=1e-12)
    assert claims["f2-blooming"]["recomputed"]["value"] > 0.05


def test_eq5_claims(claims):
    # f1 = 0.645 + 0.232x + 0.02x² (eq. (5)): 0.104x² + 0.385x + 0.355 = 0
    a, b, c = 0.104, 0.385, 0.355
    root = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert claims["adherent-point"]["recomputed"] == pytest.approx(root * LN2, abs=1e-9)
    assert round(claims["adherent-point"]["recomputed"], 3) == -1.205
    assert claims["derivative-match"]["recomputed"] == pytest.approx(-b / (2 * a) * LN2, abs=1e-12)
    assert abs(claims["derivative-match"]["recomputed"] - (-1.282)) < 0.0015
    # the printed f2 gives other crossings: neither is at the switch −2
    rp = sorted(np.roots([F1[2] - F2[2], F1[1] - F2[1], F1[0] - F2[0]]).real)
    assert all(abs(r + 2) > 0.1 for r in rp)
    assert f"{rp[1]:.4f}" in claims["adherent-point"]["note"] and "0.645" in claims["adherent-point"]["note"]


def test_chebyshev_claims(claims):
    for name, (lo, hi) in (("f1", (-2.0, 0.0)), ("f2", (-8.0, -2.0))):
        ref = np.polynomial.Chebyshev.interpolate(np.exp2, 2, domain=[lo, hi]).convert(
            kind=np.polynomial.Polynomial).coef
        np.testing.assert_allclose(claims[f"chebyshev-{name}"]["recomputed"], ref, atol=1e-10)
    assert claims["chebyshev-f2"]["paper"] == list(F2)


def test_other_claims(claims):
    assert claims["blooming-edge"]["recomputed"] == pytest.approx(-8.0, abs=1e-9)
    assert claims["second-derivatives"]["recomputed"] == {"f1''": 2 * F1[2], "f2''": 2 * F2[2],
                                                          "f1'' - f2''": 2 * F1[2] - 2 * F2[2]}
    assert claims["omega-fit"]["recomputed"] == {"A": -0.5, "B": 1.0, "Omega(0)": 1.0, "Omega(-1)": 0.5}


def test_method_table(table):
    assert list(table) == list(models.METHODS)
    for mid, r in table.items():
        assert set(r) == {"id", "max_abs_error", "max_rel_error_epicentre", "ops", "division", "angle"}
        assert r["ops"] == models.op_counts(mid)
        assert r["division"] == any(o.op == "div" for o in models.METHODS[mid].ops)
        assert r["angle"] == any(o.op in ("cos", "acos") for o in models.METHODS[mid].ops)
    assert table["exact"]["max_abs_error"] < 1e-12
    # Ω clamped: 0 at x = −3 against 2^−3; the quadratics: f2(−8) against 2^−8
    assert table["paper-log"]["max_abs_error"] == pytest.approx(0.125, abs=1e-9)
    assert table["paper-quadratic"]["max_abs_error"] == pytest.approx(0.104 - 2.0**-8, abs=1e-9)
    # relative error of Ω on the epicentre: the claim's value
    xr = brentq(d_rel, -1.0, -0.5, xtol=1e-15)
    assert table["paper-log"]["max_rel_error_epicentre"] == pytest.approx(abs(1 - om(xr) / 2.0**xr), rel=1e-6)
    assert table["refit-4"]["max_abs_error"] <= 0.0025
    assert table["refit-4"]["max_abs_error"] < table["refit-3"]["max_abs_error"] < table["refit-2"]["max_abs_error"]


@pytest.mark.parametrize("mid", ["schlick", "lyon", "romanyuk", "spherical-gaussian"])
def test_table_is_a_max_over_an_independent_sample(table, mid):
    rng = np.random.default_rng(7)
    n = np.exp(rng.uniform(0, math.log(1000), 20_000))
    n[::4] = 1.0  # the worst case of several methods is at n = 1
    t = np.concatenate([rng.uniform(0, 1, 10_000), 1 - rng.uniform(0, 1, 10_000) ** 4])
    err = np.abs(models.evaluate(mid, t, n) - t**n)
    assert table[mid]["max_abs_error"] >= err.max() - 1e-12
    assert table[mid]["max_abs_error"] <= err.max() * 1.05 + 1e-4
    # relative error on the epicentre, sampled: x ∈ [x_edge(n), 0]
    n2 = np.exp(rng.uniform(math.log(2), math.log(1000), 20_000))
    x = rng.uniform(0, 1, 20_000) * analysis.x_edge(n2)
    rel = np.abs(models.evaluate(mid, np.exp2(x / n2), n2) - np.exp2(x)) / np.exp2(x)
    assert table[mid]["max_rel_error_epicentre"] >= rel.max() - 1e-9


def test_error_curve():
    x = np.array([0.0, -1.0, -3.0])
    for mid in models.METHODS:
        assert analysis.error_curve(mid, x, 10.0)[0] == pytest.approx(0.0, abs=1e-12)
    e = analysis.error_curve("paper-log", x, 10.0)
    assert e[1] == pytest.approx(0.0, abs=1e-12) and e[2] == pytest.approx(-0.125, abs=1e-12)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # matplotlib's mathtext on pyparsing 3.2
def test_plots(tmp_path):
    written = cmd_models.write_plots(tmp_path / "plots")
    names = sorted(p.name for p in written)
    assert names == ["errors_n10.png", "errors_n100.png", "fig1_paper_n10.png", "fig2_f1_error_n10.png"]
    for p in written:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
