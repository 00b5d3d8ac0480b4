"""Choose Methods for This Scene (bpy 5.0, 4.2 and 4.5 LTS, from the built zip): a rough (n = 10) and a
glossy (n = 400) Phong Approx material get different methods within one budget, applied to their node
trees, listed in the panel, undone in one step; a negative budget is refused with a message.

tests/blender/scenario_advise.py runs it; the expected choices come from the closed forms and the
shipped JSON's costs in tests/advice_formulas.py, not from the add-on.
"""

from __future__ import annotations

import sys

import pytest
from addon_helpers import ROOT, scenario_once
from advice_formulas import FORMULAS, dense_worst, expected_choice, sm90_costs

sys.path.insert(0, str(ROOT / "scripts"))
import build_addon  # noqa: E402

VERSIONS = ["5.0", "4.2", "4.5"]
MATS = {"PA Rough": (10.0, "exact"), "PA Glossy": (400.0, "schlick")}
BUDGET = 0.01


@pytest.fixture(scope="module")
def addon_zip(tmp_path_factory):
    return build_addon.build(tmp_path_factory.mktemp("dist"))


_runs: dict = {}


def facts(version, tmp_path_factory, addon_zip) -> dict:
    return scenario_once(_runs, version, "scenario_advise.py", "advise", tmp_path_factory, addon_zip)


def expected() -> dict[str, str]:
    return {name: expected_choice(n, BUDGET, sm90_costs()) for name, (n, _m) in MATS.items()}


def groups(method):
    return [f"Phong Approx: {method}"]


@pytest.mark.parametrize("version", VERSIONS)
def test_rough_and_glossy_get_the_cheapest_method_within_the_budget(version, tmp_path_factory, addon_zip):
    f = facts(version, tmp_path_factory, addon_zip)
    assert f["blender"].startswith(version)
    want = expected()
    assert want["PA Rough"] != want["PA Glossy"]
    assert f["poll"] is True and f["run"] == ["FINISHED"]
    for name, (_n, before) in MATS.items():
        assert f["before"][name] == {"method": before, "light_groups": groups(before), "exact_groups": groups("exact")}
        # applied the way Set Method does: the method nodes' group switched, the exact previews kept
        assert f["after"][name] == {"method": want[name], "light_groups": groups(want[name]),
                                    "exact_groups": groups("exact")}
    assert f["after"]["Plain"] == f["before"]["Plain"] == {"custom": []}  # not a Phong Approx material


@pytest.mark.parametrize("version", VERSIONS)
def test_the_table_is_stored_and_listed_in_the_panel(version, tmp_path_factory, addon_zip):
    f = facts(version, tmp_path_factory, addon_zip)
    want, cost = expected(), sm90_costs()
    rows = {r["material"]: r for r in f["rows"]}
    assert sorted(rows) == sorted(MATS)
    for name, (n, before) in MATS.items():
        r = rows[name]
        assert (r["n"], r["before"], r["after"], r["reason"]) == (n, before, want[name], None)
        assert r["error"] == pytest.approx(dense_worst(FORMULAS[want[name]], n), rel=1e-3)
        assert r["error"] <= BUDGET and r["cost"] == cost[want[name]] and r["cost_before"] == cost[before]
    assert f["done"]["target"] == "sm_90" and "SASS" in f["done"]["unit"]
    assert f["done"]["max_error"] == pytest.approx(BUDGET)
    assert f["targets"][:2] == ["c", "llvmpipe"] and "sm_90" in f["targets"]
    assert f["panel"] == {"parent": "MATERIAL_PT_phong_approx", "context": "material",
                          "label": "Choose Methods for This Scene"}
    budget = [["prop", "PHONG_APPROX_AdviceSettings", "max_error"], ["prop", "PHONG_APPROX_AdviceSettings", "target"],
              ["prop", "PHONG_APPROX_AdviceSettings", "measured"], ["operator", "phong_approx.choose_methods", ""]]
    assert f["panel_before"] == budget  # no table before the first run
    assert f["panel_after"][:4] == budget
    assert f["sidebar_after"] == f["panel_after"] and f["sidebar_parent"] == "NODE_PT_phong_approx"
    assert f["panel_after"][4:] == f["dialog"]  # the last table applied is the one the dialog showed
    lines = [t for kind, t in f["dialog"]]
    assert [kind for kind, t in f["dialog"]] == ["label"] * 4
    assert lines[0].startswith("Max error 0.01; costs on sm_90: modelled cycles")
    for name, (n, before) in MATS.items():
        line = next(x for x in lines if x.startswith(name + " "))
        assert f"n={n:g}: {before} → {want[name]}" in line and f"cost {cost[want[name]]:g}" in line
        assert f"error {dense_worst(FORMULAS[want[name]], n):.2g}" in line
    before, after = 2 * cost["exact"], sum(cost[m] for m in want.values())
    assert lines[-1] == f"Summed over 2 material(s): all exact {before:g} → chosen {after:g} ({after / before:.0%})"
    # invoked (as a button is) in background mode, where no window can hold the dialog: it runs at once
    assert f["invoke"] == ["FINISHED"]
    assert {name: f["after_invoke"][name]["method"] for name in MATS} == want


@pytest.mark.parametrize("version", VERSIONS)
def test_a_negative_budget_is_refused_with_a_message(version, tmp_path_factory, addon_zip):
    f = facts(version, tmp_path_factory, addon_zip)
    assert len(f["bad"]) == 1 and f["bad"][0].startswith("ERROR: ")
    assert "max error -0.5" in f["bad"][0] and "Max Error" in f["bad"][0] and "nothing changed" in f["bad"][0]
    assert len(f["bad_invoke"]) == 1 and f["bad_invoke"][0].startswith("ERROR: ")
    assert "max error -0.5" in f["bad_invoke"][0]
    assert len(f["bad_dialog"]) == 1 and "REPORT Choose Methods: max error -0.5" in f["bad_dialog"][0][1]
    for name, (_n, before) in MATS.items():
        assert f["after_bad"][name]["method"] == before


@pytest.mark.parametrize("version", VERSIONS)
def test_one_undo_restores_every_materials_method(version, tmp_path_factory, addon_zip):
    f = facts(version, tmp_path_factory, addon_zip)
    want = expected()

    def methods(st):
        return {name: (st[name]["method"], st[name]["light_groups"]) for name in MATS}

    applied = {name: (want[name], groups(want[name])) for name in MATS}
    original = {name: (m, groups(m)) for name, (_n, m) in MATS.items()}
    u = f["undo"]
    assert u["result"] == u["undo"] == u["redo"] == ["FINISHED"]
    assert methods(u["after"]) == applied
    # one step back is the sentinel's step: the operator pushed exactly one step, holding every material
    assert u["after_undo"]["sentinel"] == 1 and methods(u["after_undo"]) == original
    assert methods(u["after_redo"]) == applied
    # the control (no UNDO in bl_options) pushes no step: the same undo goes past the sentinel
    c = f["undo_control"]
    assert c["result"] == ["FINISHED"] and methods(c["after"]) == applied
    assert c["after_undo"]["sentinel"] is None
