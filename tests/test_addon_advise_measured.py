"""Choose Methods for This Scene, Measured (bpy 5.0 and 4.2 LTS, from the built zip): each material's
error measured in the camera's view (Cycles renders of a copy of the file), not predicted.

tests/blender/scenario_advise_measured.py builds a rough (n = 10) and a glossy (n = 300) sphere and a
flat (n = 4) plane, lit by a white sun of strength 1 from the camera's side with phong 1, so each
pixel of the exact specular render is t^n (t = cos γ). The expected errors are computed here from
those pixels' cosines (t = pixel^(1/n)) with the closed forms of Lyon and the spherical Gaussian
(tests/advice_formulas.py), read with OpenImageIO; the other methods' from their kept renders.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from addon_helpers import ROOT, read_exr, scenario_once
from advice_formulas import FORMULAS, sm90_costs
from phong_approx.core import advice
from phong_approx.core.contract import material_id

sys.path.insert(0, str(ROOT / "scripts"))
import build_addon  # noqa: E402

VERSIONS = ["5.0", "4.2"]
MATS = {"PA Rough": 10.0, "PA Glossy": 300.0, "PA Flat": 4.0}
SIZE = (160, 80)  # 320 × 160 at 50 %, within the measuring size


@pytest.fixture(scope="module")
def addon_zip(tmp_path_factory):
    return build_addon.build(tmp_path_factory.mktemp("dist"))


_runs: dict = {}


def facts(version, tmp_path_factory, addon_zip) -> dict:
    return scenario_once(_runs, version, "scenario_advise_measured.py", "measured", tmp_path_factory, addon_zip,
                         timeout=600)


def rgb(path) -> np.ndarray:
    ch = read_exr(path)
    return np.stack([ch["R"], ch["G"], ch["B"]], axis=-1).astype(np.float64)


def expected_errors(folder) -> dict[str, dict]:
    """{material: {"pixels", "errors": {method: max abs}}}: Lyon's and the Gaussian's from the exact
    pixels' cosines and the closed forms, the others from their renders against exact."""
    ids = rgb(folder / "ids.exr")[..., 0]
    exact = rgb(folder / "exact.exr")
    assert exact.shape[:2] == (SIZE[1], SIZE[0])
    assert np.allclose(exact[..., 0], exact[..., 1]) and np.allclose(exact[..., 0], exact[..., 2])  # white
    out = {}
    for name, n in MATS.items():
        mask = ids == material_id(name)
        e = exact[mask][:, 0]
        t = np.power(np.maximum(e, 0.0), 1.0 / n)
        errs = {m: float(np.max(np.abs(FORMULAS[m](t, n) - e))) for m in ("lyon", "spherical-gaussian")}
        for f in folder.glob("*.exr"):
            m = f.stem
            if m not in errs and m != "ids":
                errs[m] = float(np.max(np.abs(rgb(f)[mask] - exact[mask])))
        out[name] = {"pixels": int(mask.sum()), "errors": errs, "t_max": float(t.max())}
    return out


def expected_choice(errors: dict, budget: float) -> str:
    cost = sm90_costs()
    ok = [m for m in cost if m in errors and errors[m] <= budget]
    return min(ok, key=lambda m: (cost[m], errors[m], m))


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("budget", ["0.01", "0.005"])
def test_the_measured_choice_is_the_cheapest_within_the_budget_in_the_view(version, budget, tmp_path_factory, addon_zip):
    f = facts(version, tmp_path_factory, addon_zip)
    assert f["blender"].startswith(version)
    run = f["m01" if budget == "0.01" else "m005"]
    got = expected_errors(f["out"] / f"renders-{budget}")
    assert run["result"] == ["FINISHED"] and run["done_measured"] == f"{SIZE[0]}×{SIZE[1]}"
    rows = {r["material"]: r for r in run["rows"]}
    cost = sm90_costs()
    for name, n in MATS.items():
        g = got[name]
        assert g["pixels"] > 200 and rows[name]["pixels"] == g["pixels"]
        assert g["t_max"] > 0.999  # the highlight's peak is in the view
        want = expected_choice(g["errors"], float(budget))
        assert run["after"][name] == rows[name]["after"] == want, (name, g["errors"])
        assert rows[name]["error"] == pytest.approx(g["errors"][want], abs=2e-6)
        assert rows[name]["cost"] == cost[want] and rows[name]["reason"] is None
        for m, e in g["errors"].items():
            if name != "PA Flat" and m != "exact":  # curved: every cosine, so a method's error shows
                assert e > 0, (name, m)
            assert e <= advice.worst_error_at(m, n) + 1e-5, (name, m)  # never above the worst over every angle
        for m in cost:  # a method over the budget in the view is never chosen
            if g["errors"][m] > float(budget):
                assert run["after"][name] != m
    if budget == "0.005":  # Lyon meets 0.01 on the rough sphere, not 0.005: the budget decides
        assert f["m01"]["after"]["PA Rough"] == "lyon" and got["PA Rough"]["errors"]["lyon"] > 0.005
        assert run["after"]["PA Rough"] != "lyon"


@pytest.mark.parametrize("version", VERSIONS)
def test_the_control_the_model_chooses_otherwise_where_the_view_shows_one_angle(version, tmp_path_factory, addon_zip):
    """The flat plane faces the camera and the sun: t = 1 on all its pixels, where every method is
    exact, so measured it takes the cheapest; by the model (Measured off) its n = 4 rules the cheap
    ones out."""
    f = facts(version, tmp_path_factory, addon_zip)
    model, measured = f["model"], f["m01"]
    assert model["result"] == ["FINISHED"] and model["done_measured"] == ""
    cheap = {"lyon", "spherical-gaussian"}
    assert all(advice.worst_error_at(m, 4.0) > 0.01 for m in cheap)
    assert measured["after"]["PA Flat"] in cheap
    assert model["after"]["PA Flat"] not in cheap
    assert model["after"]["PA Flat"] != measured["after"]["PA Flat"]
    assert all("pixels" not in r for r in model["rows"])


@pytest.mark.parametrize("version", VERSIONS)
def test_the_panel_says_measured_and_one_undo_restores(version, tmp_path_factory, addon_zip):
    f = facts(version, tmp_path_factory, addon_zip)
    panel = f["m01"]["panel"]
    assert ["prop", "PHONG_APPROX_AdviceSettings", "measured"] in panel
    texts = [t for kind, *rest in panel if kind == "label" for t in rest]
    assert any(t.startswith(f"Measured in the camera's view ({SIZE[0]}×{SIZE[1]} px") and "not checked against POV-Ray" in t
               for t in texts)
    assert any(t.startswith("PA Rough  n=10: exact → ") and t.endswith(" px") for t in texts)
    assert any(t.startswith("Pixel-weighted over 3 material(s): all exact ") for t in texts)
    u = f["undo"]
    assert u["result"] == u["undo"] == ["FINISHED"]
    assert u["after"] == f["m01"]["after"] and u["after"] != {name: "exact" for name in MATS}
    assert u["after_undo"] == {name: "exact" for name in MATS} and u["sentinel"] == 1
    assert len(f["no_camera"]) == 1 and f["no_camera"][0].startswith("ERROR: ")
    assert "has no camera" in f["no_camera"][0] and "nothing changed" in f["no_camera"][0]
    assert f["after_no_camera"] == {name: "exact" for name in MATS}
