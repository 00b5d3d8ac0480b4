"""The numpy evaluators of every method against the closed-form formulas (float64 and float32)."""

import math

import numpy as np
import pytest
from phong_approx.core import models

NS = [1.0, 2.0, 5.0, 10.0, 37.5, 100.0, 1000.0]


def _t_points():
    t = np.concatenate([
        np.linspace(-1.0, 1.0, 401),
        1.0 - np.geomspace(1e-7, 1.0, 300),   # dense near t = 1, where the highlight is
        [-1.0, -1e-9, 0.0, 1e-30, 1e-9, 1.0],
    ])
    return np.unique(t)


def _x(t, n):
    with np.errstate(divide="ignore"):
        return n * np.log2(np.maximum(t, models.T_MIN))


def _quad(c, x):
    return c[0] + c[1] * x + c[2] * x * x


def _piecewise(pieces, x):
    """Written from the documented format: first piece (from x = 0 down) with lo ≤ x, else 0; clamp ≥ 0."""
    out = np.zeros_like(x)
    for j, xv in enumerate(x):
        for lo, _hi, c in pieces:
            if xv >= lo:
                out[j] = max(_quad(c, xv), 0.0)
                break
    return out


def closed_form(mid, t, n):
    """Each method's formula as the docstrings and the issue state it, in float64."""
    t = np.asarray(t, dtype=np.float64)
    tp = np.maximum(t, 0.0)
    x = _x(t, n)
    if mid == "exact":
        return tp**n
    if mid == "paper-log":
        return np.maximum(1.0 - 0.5 * np.log2(1.0 - x), 0.0)
    if mid == "paper-quadratic":
        f1 = _quad(models.PAPER_F1, x)
        f2 = _quad(models.PAPER_F2, x)
        return np.maximum(np.where(x >= -2.0, f1, np.where(x >= -8.0, f2, 0.0)), 0.0)
    if mid == "schlick":
        return tp / (n - n * tp + tp)
    if mid == "lyon":
        return np.maximum(1.0 - n * (1.0 - tp) / 8.0, 0.0) ** 8
    if mid == "romanyuk":
        g = np.arccos(np.clip(t, -1.0, 1.0))
        return np.maximum(np.cos(np.minimum(math.sqrt(n / 2.0) * g, math.pi / 2)), 0.0) ** 2
    if mid == "spherical-gaussian":
        return np.exp((n + 0.775) * (tp - 1.0))
    if mid.startswith("refit-"):
        return _piecewise(models.REFIT_PIECES[int(mid.split("-")[1])], x)
    if mid in models.POW_POLYS:  # in d = x + cut-off, as fitted, whatever variable the program's Horner runs in
        pp = models.POW_POLYS[mid]
        c, d = pp["coeffs"], x + pp["cutoff"]
        return np.clip(c[0] * d + c[1] * d**2 + c[2] * d**3, 0.0, 1.0) ** pp["power"]
    raise AssertionError(f"no closed form for {mid}")


def test_every_method_has_a_closed_form_here():
    for mid in models.METHODS:
        closed_form(mid, [0.5], 2.0)
    # the refits the issue asks for are present
    assert {"refit-2", "refit-3", "refit-4", "cubic-pow4", "cubic-pow8"} <= set(models.METHODS)
    assert {m.id for m in models.METHODS.values() if m.ours} == {"refit-2", "refit-3", "refit-4", "cubic-pow4",
                                                                 "cubic-pow8"}


@pytest.mark.parametrize("mid", list(models.METHODS))
def test_float64_matches_formula(mid):
    t = _t_points()
    for n in NS:
        got = models.evaluate(mid, t, n, np.float64)
        want = closed_form(mid, t, n)
        assert got.dtype == np.float64
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14, err_msg=f"{mid} n={n}")


def _discontinuities(mid):
    """x where a method jumps (float32 rounding of x may pick the other side there)."""
    if mid == "paper-quadratic":
        return [models.PAPER_SWITCH, models.PAPER_CUTOFF]
    return []


@pytest.mark.parametrize("mid", list(models.METHODS))
def test_float32_matches_formula(mid):
    t32 = _t_points().astype(np.float32)
    for n in NS:
        got = models.evaluate(mid, t32, n, np.float32)
        assert got.dtype == np.float32
        want = closed_form(mid, t32.astype(np.float64), n)   # same (rounded) inputs, exact arithmetic
        keep = np.ones(t32.shape, dtype=bool)
        x = _x(t32.astype(np.float64), n)
        for xd in _discontinuities(mid):
            keep &= np.abs(x - xd) > 1e-3
        # float32: ~1e-7 relative per op; pow and log2 amplify by n·|log t|, hence the tolerance
        np.testing.assert_allclose(got[keep], want[keep], rtol=2e-4, atol=2e-5, err_msg=f"{mid} n={n}")


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("mid", list(models.METHODS))
def test_value_one_at_t_one(mid, dtype):
    for n in NS:
        assert models.evaluate(mid, [1.0], n, dtype)[0] == 1.0, (mid, n)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_t_not_positive_gives_zero(dtype):
    t = np.array([-1.0, -0.3, -1e-6, 0.0])
    for mid in ["exact", "paper-log", "paper-quadratic", "schlick", *models.POW_POLYS] + [m for m in models.METHODS if "refit" in m]:
        for n in NS:
            np.testing.assert_array_equal(models.evaluate(mid, t, n, dtype), 0.0, err_msg=f"{mid} n={n}")
    # the cubic-pow methods' clamp at the cut-off is what gives it: without it p(x + cut-off) < 0 below it
    x = models.x_of(t, 10.0, dtype)
    for mid, pp in models.POW_POLYS.items():
        assert np.all(models.evaluate(models.Method("pd", "", models.get(mid).ops, "pd"), t, 10.0, dtype) < 0), mid
        assert np.all(x < -pp["cutoff"])
    # these are not zero there by their formulas (t is clamped at 0 first)
    n = 2.0
    assert models.evaluate("spherical-gaussian", [-0.5], n, dtype)[0] == pytest.approx(math.exp(-2.775), rel=1e-6)
    assert models.evaluate("lyon", [0.0], 1.0, dtype)[0] == pytest.approx((7 / 8) ** 8, rel=1e-6)
    # romanyuk: 0 once √(n/2)·γ reaches π/2, i.e. for γ ≥ π/2 when n ≥ 2
    # (cos(π/2) is 6e-17 in floating point, hence "≈ 0")
    np.testing.assert_allclose(models.evaluate("romanyuk", [0.0, -1.0], 2.0, dtype), 0.0, atol=1e-15)


def test_paper_log_clamped_below_minus_three():
    n = 4.0
    x = np.array([-2.999, -3.0, -3.5, -10.0, -200.0])
    t = np.exp2(x / n)
    y = models.evaluate("paper-log", t, n)
    assert y[0] == pytest.approx(1 - 0.5 * math.log2(3.999), abs=1e-12) and y[0] > 0
    assert y[1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(y[2:] == 0.0)
    # (unclamped, Ω would be negative there: 1 − ½·log2(4.5) < 0)


def test_paper_quadratic_regions_and_upturn():
    n = 10.0

    def at(x):
        return float(models.evaluate("paper-quadratic", [2.0 ** (x / n)], n)[0])

    assert at(-1.0) == pytest.approx(1 - 0.617 + 0.124, abs=1e-12)        # f1
    assert at(-3.0) == pytest.approx(0.64 - 3 * 0.227 + 9 * 0.02, abs=1e-12)  # f2
    vertex = -0.227 / 0.04
    assert at(vertex) == 0.0                                                # f2 < 0 there, clamped
    # below the vertex f2 turns upward, as printed: larger than 2^x by far at -7.9
    assert at(-7.9) == pytest.approx(0.64 - 7.9 * 0.227 + 0.02 * 7.9**2, abs=1e-9)
    assert at(-7.9) > at(-6.5) > at(vertex)
    assert at(-7.9) > 10 * 2.0**-7.9
    assert at(-8.0 + 1e-9) == pytest.approx(0.104, abs=1e-6)
    assert at(-8.001) == 0.0 and at(-30.0) == 0.0


@pytest.mark.parametrize("k", sorted(models.REFIT_PIECES))
def test_refit_pieces_satisfy_the_constraints(k):
    pieces = models.REFIT_PIECES[k]
    assert len(pieces) == k
    assert pieces[0][1] == 0.0 and pieces[0][2][0] == 1.0           # exactly 1 at x = 0
    for (lo, hi, c), nxt in zip(pieces, pieces[1:], strict=False):
        assert nxt[1] == lo and lo < hi                               # contiguous, ordered downward
        assert abs(_quad(c, lo) - _quad(nxt[2], lo)) <= 1e-12         # continuous
    lo, hi, c = pieces[-1]
    assert abs(_quad(c, lo)) <= 1e-12                                 # 0 at the cut-off
    for lo, hi, c in pieces:                                          # monotone: p' ≥ 0 at both ends
        assert c[1] + 2 * c[2] * lo >= 0 and c[1] + 2 * c[2] * hi >= 0
    # and through the program: non-decreasing in t (non-increasing in γ), zero below the cut-off
    t = np.linspace(0.0, 1.0, 200_001)
    for n in (1.0, 10.0, 300.0):
        y = models.evaluate(f"refit-{k}", t, n)
        assert np.all(np.diff(y) >= 0.0)
        y32 = models.evaluate(f"refit-{k}", t.astype(np.float32), n, np.float32)
        assert np.all(np.diff(y32.astype(np.float64)) >= -1e-6)
    cut = pieces[-1][0]
    below = np.exp2(np.array([cut - 1e-6, cut - 1, cut - 50]) / 10.0)
    assert np.all(models.evaluate(f"refit-{k}", below, 10.0) == 0.0)


def test_x_of_and_piecewise_eval():
    t = np.array([1.0, 0.5, 0.0, -1.0])
    np.testing.assert_allclose(models.x_of(t, 3.0), [0.0, -3.0, -300.0, -300.0])
    pieces = models.get("paper-quadratic").pieces
    x = np.linspace(-10, 0, 1001)
    np.testing.assert_allclose(models.piecewise_eval(pieces, x), _piecewise(pieces, x), atol=1e-15)


def test_op_counts_and_flags():
    for mid, m in models.METHODS.items():
        c = models.op_counts(mid)
        assert set(c) == set(models.COST_KINDS)
        assert sum(c.values()) == len(m.ops)
        assert models.needs_division(mid) == any(o.op == "div" for o in m.ops)
        assert models.needs_angle(mid) == any(o.op in ("cos", "acos") for o in m.ops)
    assert models.op_counts("schlick")["division"] == 1
    assert models.needs_angle("romanyuk") and not models.needs_angle("lyon")
    for mid in ["paper-log", "paper-quadratic"] + [m for m in models.METHODS if "refit" in m]:
        assert not models.needs_division(mid) and not models.needs_angle(mid)
        assert models.METHODS[mid].uses_x
    # a K-piece refit: 1 log2, 2K + 1 multiply-adds (x and the Horner steps), 2K + 2 selects
    for k in models.REFIT_PIECES:
        c = models.op_counts(f"refit-{k}")
        assert (c["log2"], c["mad"], c["select"]) == (1, 2 * k + 1, 2 * k + 2)


def test_bad_programs_and_ids():
    with pytest.raises(ValueError, match="unknown op"):
        models.Op("a", "tan", ("t",))
    with pytest.raises(ValueError, match="takes 2 args"):
        models.Op("a", "add", ("t",))
    with pytest.raises(KeyError, match="unknown method 'nope'"):
        models.get("nope")


def test_safe_semantics():
    m = models.Method("s", "s", (
        models.Op("a", "log2", ("t",)), models.Op("b", "div", ("n", "t")), models.Op("c", "sqrt", ("t",)),
        models.Op("d", "acos", ("n",)), models.Op("e", "pow", ("t", 0.5)),
    ), "a")
    env = models.run_program(m, [-2.0, 0.0, 4.0], [2.0, 2.0, 2.0])
    np.testing.assert_allclose(env["a"], [0.0, 0.0, 2.0])
    np.testing.assert_allclose(env["b"], [-1.0, 0.0, 0.5])
    np.testing.assert_allclose(env["c"], [0.0, 0.0, 2.0])
    np.testing.assert_allclose(env["d"], [0.0, 0.0, 0.0])   # acos clamps its argument to [-1, 1]
    np.testing.assert_allclose(env["e"], [0.0, 0.0, 2.0])   # negative base, fractional exponent → 0


def test_power_poly_in_powers_of_x():
    """The x-form Horner of a cubic-pow program is the d-form polynomial, expanded: numpy's own composition
    p(x + X) agrees; both forms give the same values; a bad form is an error."""
    pp = models.POW_POLYS["cubic-pow8"]
    got = models.in_powers_of_x(pp["cutoff"], pp["coeffs"])
    want = np.polynomial.Polynomial((0.0, *pp["coeffs"]))(np.polynomial.Polynomial((pp["cutoff"], 1.0))).coef
    np.testing.assert_allclose(got, want, rtol=1e-14)
    assert got[0] == pytest.approx(1.0 + 2.0**-20, abs=1e-15)  # the value at x = 0, clamped to 1
    xs = np.linspace(-30.0, 0.0, 3001)
    t = np.exp2(xs)
    for form in ("d", "x"):
        ops, out = models.power_poly_ops(pp["power"], pp["cutoff"], pp["coeffs"], form)
        np.testing.assert_allclose(models.evaluate(models.Method(form, form, tuple(ops), out), t, 1.0),
                                   closed_form("cubic-pow8", t, 1.0), rtol=1e-12, atol=1e-15)
    # positive control: a wrong expansion (the cut-off's sign flipped) is far off
    bad = np.polynomial.Polynomial((0.0, *pp["coeffs"]))(np.polynomial.Polynomial((-pp["cutoff"], 1.0))).coef
    assert np.max(np.abs(np.asarray(got) - bad)) > 0.1
    with pytest.raises(ValueError, match="horner_in"):
        models.power_poly_ops(8, pp["cutoff"], pp["coeffs"], "t")
