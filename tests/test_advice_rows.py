"""The per-material table of the extension's "Choose Methods for This Scene" (``advice.material_rows``,
``advice.check_budget``): the choice for each (material, n, current method) by the model over its n.

Expected values come from the closed forms of Lyon's and the spherical Gaussian's approximations
written here, swept densely here, and the costs read from the shipped JSON directly.
"""

from __future__ import annotations

import pytest
from advice_formulas import FORMULAS, dense_worst, expected_choice, sm90_costs
from phong_approx.core import advice


def test_rough_and_glossy_materials_get_different_methods():
    cost = sm90_costs()
    mats = [("Rough", 10.0, "exact"), ("Glossy", 400.0, "schlick")]
    rows = advice.material_rows(mats, advice.table_costs(advice.load_table(), "sm_90")[0], 0.01)
    want = {name: expected_choice(n, 0.01, cost) for name, n, _ in mats}
    assert want == {"Rough": "lyon", "Glossy": "spherical-gaussian"}  # the scene this table is built for
    got = {r["material"]: r for r in rows}
    for name, n, before in mats:
        r = got[name]
        assert (r["before"], r["after"], r["n"], r["reason"]) == (before, want[name], n, None)
        assert r["error"] == pytest.approx(dense_worst(FORMULAS[want[name]], n), rel=1e-3)
        assert r["cost"] == cost[want[name]] and r["cost_before"] == cost[before]
    assert got["Rough"]["error_before"] == 0.0
    # a budget that neither meets: exact for both
    rows = advice.material_rows(mats, advice.table_costs(advice.load_table(), "sm_90")[0], 1e-7)
    assert [r["after"] for r in rows] == ["exact", "exact"]


def test_a_material_without_a_choice_says_why_and_keeps_its_method():
    cost = {"exact": 16.0, "lyon": 8.0}
    rows = advice.material_rows([("Flat", 0.0, "lyon"), ("Odd", 5.0, "not-a-method")], cost, 0.1)
    assert rows[0]["after"] is None and "n must be a positive number" in rows[0]["reason"]
    assert rows[1]["after"] == "lyon" and rows[1]["error_before"] is None and rows[1]["cost_before"] is None
    # the error function is the caller's: a measured error replaces the model's
    rows = advice.material_rows([("M", 50.0, "exact")], cost, 0.1, error_at=lambda m, n: {"exact": 0.0, "lyon": 0.5}[m])
    assert rows[0]["after"] == "exact"


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf"), "x", None])
def test_a_bad_budget_is_refused_by_name(bad):
    with pytest.raises(advice.AdviceError, match="max error"):
        advice.check_budget(bad)
    with pytest.raises(advice.AdviceError, match="max error"):
        advice.material_rows([("M", 5.0, "exact")], {"exact": 1.0}, bad)
    assert advice.check_budget(0) == 0.0 and advice.check_budget("0.02") == 0.02
    # the control: without the guard a negative budget meets nothing, not even exact, and says nothing
    assert advice.cheapest({"exact": 0.0, "lyon": 0.01}, {"exact": 1.0, "lyon": 0.5}, -0.01) is None
