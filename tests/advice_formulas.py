"""Independent figures for the advice tests: Lyon's and the spherical Gaussian's closed forms, a dense
sweep of their worst abs error at one n, and the sm_90 costs read straight from the shipped JSON."""

from __future__ import annotations

import json

import numpy as np
from phong_approx.core import advice


def lyon(t, n):  # Lyon 1993, k = 3 squarings
    return np.maximum(1.0 - n * (1.0 - np.maximum(t, 0.0)) / 8.0, 0.0) ** 8


def sgauss(t, n):  # exp((n + 0.775)(t − 1))
    return np.exp((n + 0.775) * (np.maximum(t, 0.0) - 1.0))


def dense_worst(f, n: float) -> float:
    t = np.unique(np.concatenate([np.linspace(0.0, 1.0, 400_001), 1.0 - np.geomspace(1e-12, 0.2, 40_001)]))
    return float(np.max(np.abs(f(t, n) - t**n)))


FORMULAS = {"lyon": lyon, "spherical-gaussian": sgauss, "exact": lambda t, n: np.maximum(t, 0.0) ** n}


def sm90_costs() -> dict[str, float]:
    rows = json.loads(advice.COST_TABLE.read_text())["methods"]
    return {r["id"]: r["gpu_isa"]["sm_90"]["fast_math"]["cycles"] for r in rows if r.get("gpu_isa", {}).get("sm_90")}


def expected_choice(n: float, max_error: float, cost: dict[str, float]) -> str:
    """The cheapest method within the budget, where every method at or below its cost is one of FORMULAS."""
    within = sorted((c, dense_worst(FORMULAS[m], n), m) for m, c in cost.items()
                    if m in FORMULAS and dense_worst(FORMULAS[m], n) <= max_error)
    best = within[0]
    assert {m for m, c in cost.items() if c <= best[0]} <= set(FORMULAS), "a method without a formula here is as cheap"
    return best[2]
