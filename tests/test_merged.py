"""The merged program of several methods (core.merged): each method's output bit for bit, fewer ops."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from phong_approx.core import merged, models

ALL = list(models.METHODS)


def _grid(dtype):
    # every cosine class: ≤ 0, the log2 guard's 2^-100, tiny, and dense near 1; exponents 2^-10 … 2^12
    t = np.concatenate([np.linspace(-1.0, 1.0, 2001), [0.0, -0.0, 2.0**-100, 2.0**-101, 1e-30, 1.0],
                        1.0 - np.geomspace(1e-7, 0.5, 500)]).astype(dtype)
    n = np.exp2(np.linspace(-10.0, 12.0, 67)).astype(dtype)
    return t[None, :], n[:, None]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_every_output_is_its_methods_own_evaluation_bit_for_bit(dtype):
    t, n = _grid(dtype)
    p = merged.merge(ALL)
    got = merged.evaluate(p, t, n, dtype)
    for mid in ALL:
        want = models.evaluate(mid, t, n, dtype)
        assert got[mid].dtype == want.dtype == dtype
        assert np.array_equal(got[mid], want, equal_nan=True), mid
    assert np.array_equal(got[merged.X], models.x_of(t, n, dtype))
    # and every intermediate value of each program is there, under its merged name
    env = models.run_program(p.as_method(), t, n, dtype)
    for mid in ALL:
        own = models.run_program(models.get(mid), t, n, dtype)
        for name, mname in p.names[mid].items():
            if mname in env:  # a dead op of the method's own program may be dropped
                assert np.array_equal(env[mname], own[name], equal_nan=True), (mid, name)


def test_positive_control_the_equality_tells_programs_apart():
    """The bit-for-bit check above would see a merge that computed a method with other operations:
    x·x as x², the same math, differs from the method's own Horner order in float32."""
    t, n = _grid(np.float32)
    m = models.get("refit-2")
    i = next(k for k, o in enumerate(m.ops) if o.op == "fma")
    o = m.ops[i]
    # c2·x² + c1·x as (c2·x + c1)·x (the own) vs c2·(x·x) + c1·x (reordered)
    alt_ops = list(m.ops[:i]) + [models.Op("xx", "mul", ("x", "x")), models.Op("c2x2", "mul", (o.args[0], "xx")),
                                 models.Op(o.out, "fma", (o.args[2], "x", "c2x2")),
                                 models.Op(m.ops[i + 1].out, "add", (o.out, m.ops[i + 1].args[2]))] \
        + list(m.ops[i + 2:])
    alt = models.Method("refit-2", m.title, tuple(alt_ops), m.output)
    got = merged.evaluate(merged.merge([alt]), t, n, np.float32)["refit-2"]
    assert not np.array_equal(got, models.evaluate("refit-2", t, n, np.float32))
    assert np.abs(got - models.evaluate("refit-2", t, n, np.float64)).max() < 1e-5  # same math


def test_common_subexpressions_are_computed_once():
    p = merged.merge(ALL)
    keys = [(o.op, o.args) for o in p.ops]
    assert len(keys) == len(set(keys))  # no op twice
    assert len({o.out for o in p.ops}) == len(p.ops)  # SSA
    # x and its prologue once, though 7 methods use x and the others' groups compute it for X
    assert [o.out for o in p.ops if o.op == "log2" and o.args == ("tc",)] == ["lt2"]
    assert sum(1 for o in p.ops if o.op == "mul" and o.args == ("n", "lt2")) == 1
    assert sum(1 for o in p.ops if o.op == "max" and o.args[1] == 0.0 and o.args[0] == "t") == 1  # max(t, 0)
    separate = merged.separate_op_count(ALL)
    # counted independently: each method's ops, plus x's 3 where the method has no x of its own
    assert separate == sum(len(m.ops) + (0 if m.uses_x else 3) for m in models.METHODS.values())
    assert len(p.ops) < separate
    assert len(p.ops) <= 0.75 * separate, (len(p.ops), separate)


def test_one_method_is_its_own_program():
    for mid in ALL:
        m = models.get(mid)
        p = merged.merge([mid])
        extra = 0 if m.uses_x else len(models.X_PROGRAM.ops)
        assert len(p.ops) == len(m.ops) + extra, mid
        assert [o.op for o in p.ops][extra:] == [o.op for o in m.ops] or extra == 0


def test_order_and_subsets():
    t, n = _grid(np.float32)
    for ids in itertools.combinations(ALL, 3):
        p = merged.merge(ids)
        assert p.methods == ids and set(p.outputs) == set(ids)
        got = merged.evaluate(p, t, n, np.float32)
        for mid in ids:
            assert np.array_equal(got[mid], models.evaluate(mid, t, n, np.float32)), (ids, mid)
    assert merged.merge(["schlick", "exact", "schlick"]).methods == ("schlick", "exact")


def test_constants_by_their_bits():
    """0.0 and -0.0 are two constants (max(a, -0.0) is not max(a, 0.0) on signed zeros)."""
    a = models.Method("a", "a", (models.Op("y", "max", ("t", 0.0)),), "y")
    b = models.Method("b", "b", (models.Op("y", "max", ("t", -0.0)),), "y")
    c = models.Method("c", "c", (models.Op("y", "max", ("t", 0)),), "y")
    p = merged.merge([a, b, c])
    assert p.outputs["a"] != p.outputs["b"] and p.outputs["a"] == p.outputs["c"]


def test_bad_input():
    with pytest.raises(KeyError, match="unknown method 'nope'"):
        merged.merge(["exact", "nope"])
    with pytest.raises(ValueError, match="at least one"):
        merged.merge([])
