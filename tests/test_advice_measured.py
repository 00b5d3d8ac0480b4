"""Choose Methods, Measured, its pure part (``core.advice_measured``): each material's errors split out of
per-method images by an id image, and the rows chosen by those errors instead of the model's.

The images are made here: one row of pixels per material with known cosines t, the "renders" being
t^n and the closed forms of Lyon and the spherical Gaussian (tests/advice_formulas.py) at those t;
the expected errors are computed here from the same arrays.
"""

from __future__ import annotations

import numpy as np
import pytest
from advice_formulas import FORMULAS, dense_worst
from phong_approx.core import advice, advice_measured


def scene(cosines: dict[str, np.ndarray], ns: dict[str, float], ids: dict[str, int]):
    """(id image, {method: render}) with one row per material (rows padded with background 0)."""
    w = max(len(t) for t in cosines.values())
    h = len(cosines)
    id_img = np.zeros((h, w, 3), np.float32)
    renders = {m: np.zeros((h, w, 3), np.float32) for m in FORMULAS}
    for row, (name, t) in enumerate(cosines.items()):
        id_img[row, :len(t)] = ids[name]
        for m, f in FORMULAS.items():
            renders[m][row, :len(t)] = f(t, ns[name])[:, None]
    return id_img, renders


def expected(t, n):
    exact = FORMULAS["exact"](t, n).astype(np.float32).astype(np.float64)
    return {m: float(np.max(np.abs(f(t, n).astype(np.float32) - exact))) for m, f in FORMULAS.items()}


def test_errors_per_material_and_the_measured_choice():
    # the rough material seen only near the peak: Lyon's worst angle is not in the view
    t_rough = np.linspace(0.97, 1.0, 40)
    t_glossy = np.linspace(0.9, 1.0, 50)
    ns, ids = {"Rough": 10.0, "Glossy": 300.0}, {"Rough": 7, "Glossy": 8_000_001}
    id_img, renders = scene({"Rough": t_rough, "Glossy": t_glossy}, ns, ids)
    split = advice_measured.split_errors(id_img, renders, ids)
    assert split["Rough"]["pixels"] == 40 and split["Glossy"]["pixels"] == 50
    for name, t in (("Rough", t_rough), ("Glossy", t_glossy)):
        want = expected(t, ns[name])
        assert split[name]["errors"] == pytest.approx(want, rel=1e-6, abs=1e-9)
        assert split[name]["errors"]["exact"] == 0.0
        for m in ("lyon", "spherical-gaussian"):  # measured: above 0, at most the worst over every angle
            assert 0 < split[name]["errors"][m] <= dense_worst(FORMULAS[m], ns[name]) * (1 + 1e-6)
    cost = {"exact": 16.0, "lyon": 8.0, "spherical-gaussian": 8.0}
    budget = 0.004
    rows = {r["material"]: r for r in advice_measured.measured_rows(
        [("Rough", 10.0, "exact"), ("Glossy", 300.0, "exact")], cost, budget, split)}
    for name in ns:
        e = split[name]["errors"]
        ok = [m for m in cost if e[m] <= budget]
        want = min(ok, key=lambda m: (cost[m], e[m], m))
        assert rows[name]["after"] == want and rows[name]["error"] == e[want] and rows[name]["pixels"] == split[name]["pixels"]
    # the view decides: by the model, the rough material's Lyon (7e-3 at n = 10) is over this budget
    assert dense_worst(FORMULAS["lyon"], 10.0) > budget
    assert rows["Rough"]["after"] == "lyon"
    model = {r["material"]: r for r in advice.material_rows([("Rough", 10.0, "exact")], cost, budget)}
    assert model["Rough"]["after"] == "exact"  # the control: the model's choice for the same material
    # a method over the budget in the view is not chosen
    assert rows["Glossy"]["after"] != "lyon" and split["Glossy"]["errors"]["lyon"] > budget


def test_a_material_too_small_or_absent_keeps_its_method_with_the_reason():
    ids = {"Speck": 3, "Gone": 4}
    id_img, renders = scene({"Speck": np.linspace(0.99, 1.0, 5)}, {"Speck": 10.0}, {"Speck": 3})
    split = advice_measured.split_errors(id_img, renders, ids)
    assert split["Gone"] == {"pixels": 0, "errors": {}}
    cost = {"exact": 16.0, "lyon": 8.0}
    rows = advice_measured.measured_rows([("Speck", 10.0, "schlick"), ("Gone", 4.0, "exact")], cost, 0.01, split)
    assert [(r["after"], r["pixels"]) for r in rows] == [(None, 5), (None, 0)]
    assert "5 pixel(s) in the view, too small to judge (fewer than 16)" in rows[0]["reason"]
    assert rows[1]["reason"].startswith("0 pixel(s)")
    # the control: with a threshold below its pixels, the speck is judged
    rows = advice_measured.measured_rows([("Speck", 10.0, "exact")], cost, 0.01, split, min_pixels=5)
    assert rows[0]["after"] == "lyon" and rows[0]["reason"] is None


def test_the_renders_must_hold_exact_and_match_the_id_image():
    with pytest.raises(ValueError, match="exact"):
        advice_measured.split_errors(np.zeros((2, 2)), {"lyon": np.zeros((2, 2, 3))}, {})
    with pytest.raises(ValueError, match="render of lyon"):
        advice_measured.split_errors(np.zeros((2, 2)), {"exact": np.zeros((2, 2, 3)), "lyon": np.zeros((2, 3, 3))}, {})
