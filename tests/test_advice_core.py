"""The advice core (``phong_approx.core.advice``): a method's worst error at one n, the cost table's
targets, the one choice rule, and a scene's saving; expected values from formulas written here."""

from __future__ import annotations

import json

import numpy as np
import pytest
from phong_approx.core import advice, models


def _dense_worst(f, n: float) -> float:
    t = np.concatenate([np.linspace(0.0, 1.0, 200_001), 1.0 - np.geomspace(1e-12, 1e-3, 20_001)])
    return float(np.max(np.abs(f(t, n) - t**n)))


@pytest.mark.parametrize("n", [2.0, 10.0, 100.0, 400.0])
def test_schlick_worst_error_at_n_from_its_formula(n):
    def schlick(t, n):
        return t / (n - n * t + t)  # Schlick 1994, written out here

    assert advice.worst_error_at("schlick", n) == pytest.approx(_dense_worst(schlick, n), rel=2e-3)


def test_a_function_of_x_has_one_worst_error_for_every_n():
    for mid in ("paper-log", "refit-2", "cubic-pow4"):
        at = {n: advice.worst_error_at(mid, n) for n in (1.0, 7.0, 300.0)}
        assert len(set(at.values())) == 1, at
    # while the spherical Gaussian's depends on n: rough and glossy materials differ by ~90×
    assert advice.worst_error_at("spherical-gaussian", 4) > 50 * advice.worst_error_at("spherical-gaussian", 400)
    with pytest.raises(ValueError, match="positive"):
        advice.worst_error_at("lyon", 0)


def test_cheapest_rule_and_saving():
    errors = {"exact": 0.0, "a": 1e-3, "b": 1e-2, "c": 1e-3}
    cost = {"exact": 10.0, "a": 4.0, "b": 2.0, "c": 4.0}
    assert advice.cheapest(errors, cost, 1e-2) == "b"
    assert advice.cheapest(errors, cost, 5e-3) == "a"  # a and c tie on cost and error: by name
    assert advice.cheapest(errors, cost, 0.0) == "exact"
    assert advice.cheapest({"a": None}, {"a": 1.0}, 1.0) is None
    s = advice.saving([{"pixels": 100, "chosen": "b"}, {"pixels": 300, "chosen": None}], cost)
    assert s == {"before": 4000.0, "after": 100 * 2.0 + 300 * 10.0, "ratio": 3200.0 / 4000.0}


def test_table_targets_and_costs(tmp_path):
    table = advice.load_table()
    targets = advice.table_targets(table)
    assert targets[:2] == ["c", "llvmpipe"] and "sm_90" in targets
    rows = {r["id"]: r for r in json.loads(advice.COST_TABLE.read_text())["methods"]}
    cost, unit = advice.table_costs(table, "sm_90")
    assert cost["exact"] == rows["exact"]["gpu_isa"]["sm_90"]["fast_math"]["cycles"] and "SASS" in unit
    cost, unit = advice.table_costs(table, "c")
    assert cost == {m: r["c_ns"] for m, r in rows.items() if m in models.METHODS and r.get("c_ns") is not None}
    for bad, words in (("vulkan", "target 'vulkan'"), ("sm_7", "no figure for exact on sm_7")):
        with pytest.raises(advice.AdviceError, match=words):
            advice.table_costs(table, bad)
    (tmp_path / "x.json").write_text("[1]")
    with pytest.raises(advice.AdviceError, match="x.json: not a"):
        advice.load_table(tmp_path / "x.json")
    with pytest.raises(advice.AdviceError, match="no such file"):
        advice.load_table(tmp_path / "none.json")


def test_the_shipped_table_has_every_method_on_the_gpu_targets():
    table = advice.load_table()
    for target in ("sm_75", "sm_90", "sm_120"):
        cost, _ = advice.table_costs(table, target)
        assert set(cost) == set(models.METHODS), target
    # and the method of ours within 1e-4 is the cheapest there at that budget, under 0.75× pow on sm_90
    errors = {m: advice.worst_error_at(m, 100.0) for m in models.METHODS}
    cost, _ = advice.table_costs(table, "sm_90")
    assert advice.cheapest(errors, cost, 1e-4) == "cubic-pow8" and cost["cubic-pow8"] <= 0.75 * cost["exact"]
