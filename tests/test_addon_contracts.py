"""Behaviour users depend on, in real Blender (tests/blender/scenario_contracts.py, one run per version).

The Specular Vector group of every method against numpy, the add_group operator, the material
properties' setters, a light re-coloured after assign, set_method / set_preview with nothing
selected, needs_rebuild for a changed definition, upgrade_groups on ".001" copies, and two objects
sharing one light datablock.
"""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from addon_helpers import ROOT, read_exr, rgb, run_scenario, value
from phong_approx.core import models

sys.path.insert(0, str(ROOT / "scripts"))
import build_addon  # noqa: E402

VERSIONS = ["5.0", "4.2", "4.5"]
_runs: dict = {}


@pytest.fixture(scope="module")
def addon_zip(tmp_path_factory):
    return build_addon.build(tmp_path_factory.mktemp("dist-contracts"), validate=True)


def contracts(version, tmp_path_factory, zip_path):
    if version not in _runs:
        out = tmp_path_factory.mktemp(f"contracts-{version}")
        run_scenario(version, "scenario_contracts.py", ["--zip", str(zip_path), "--out", str(out)],
                     tmp_path_factory.mktemp(f"res-contracts-{version}"))
        _runs[version] = (out, json.loads((out / "contracts.json").read_text()))
    return _runs[version]


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@pytest.mark.parametrize("version", VERSIONS)
def test_specular_vector_group_matches_numpy(version, tmp_path_factory, addon_zip):
    out, f = contracts(version, tmp_path_factory, addon_zip)
    assert f["methods"] == list(models.METHODS)
    worst = {}
    for mid in f["methods"]:
        ch = read_exr(out / f"vec_{mid}.exr")
        N, L, V = (rgb(ch, k).astype(np.float64) for k in ("nrm", "lgt", "eye"))
        n = value(ch, "n").astype(np.float64)
        N, L, V = _unit(N), _unit(L), _unit(V)
        vn = np.sum(N * V, axis=-1)
        sign = np.where(vn < 0, -1.0, 1.0)
        R = 2 * (vn * sign)[..., None] * (N * sign[..., None]) - V  # N turned to the viewer, then mirrored
        cos = np.sum(R * L, axis=-1)
        assert (vn < 0).mean() > 0.05 and (cos > 0.9).any() and (cos < 0).any()  # back faces, highlight, dark
        assert np.abs(value(ch, "cos") - cos).max() <= 2e-6, mid
        got_cos = value(ch, "cos").astype(np.float64)
        ref = models.evaluate(mid, np.minimum(got_cos, 1), np.maximum(n, f["n_min"]))
        spec = value(ch, "spec")
        worst[mid] = float(np.abs(spec - ref).max())
        xref = models.x_of(np.minimum(got_cos, 1), np.maximum(n, f["n_min"]))
        assert np.abs(value(ch, "x") - xref).max() <= 1e-5 * np.abs(xref).max(), mid
        assert spec.max() > 0.5, mid
    assert max(worst.values()) <= 1e-5, worst


@pytest.mark.parametrize("version", VERSIONS)
def test_add_group_operator_adds_each_kind_and_reuses_groups(version, tmp_path_factory, addon_zip):
    _out, f = contracts(version, tmp_path_factory, addon_zip)
    assert f["add_group_poll"] is True
    want = ["Phong Approx: lyon", "Phong Approx Specular: refit-2", "Phong Approx Specular Vector: romanyuk",
            "Phong Approx Specular: refit-2"]
    assert [a["tree"] for a in f["add_group"]] == want
    for a in f["add_group"]:
        assert a["result"] == ["FINISHED"] and a["type"] == "ShaderNodeGroup"
        assert len(a["selected"]) == 1  # the new node alone is selected
    assert sorted(f["host_group_nodes"]) == sorted(want)
    # the second refit-2 reused its group: no ".001"
    assert not any(g.endswith(".001") for g in f["add_group_groups"])
    assert "Phong Approx Specular: refit-2" in f["add_group_groups"]


@pytest.mark.parametrize("version", VERSIONS)
def test_property_setters_write_the_nodes(version, tmp_path_factory, addon_zip):
    _out, f = contracts(version, tmp_path_factory, addon_zip)
    s = f["setters"]
    assert s["size_prop"] == s["size_node"] == 123.5
    assert s["gain_prop"] == s["gain_node"] == 7.25
    assert s["method_prop"] == "refit-3" and s["method_tree"] == "Phong Approx: refit-3"
    assert s["preview_prop"] == "exact" and s["preview_node"] == 1.0
    # on a material that is not ours the setters change nothing (and invent no nodes)
    assert f["setters_foreign"]["size"] == 0.0 and f["setters_foreign"]["gain"] == 10.0


@pytest.mark.parametrize("version", VERSIONS)
def test_light_colour_and_energy_changed_after_assign(version, tmp_path_factory, addon_zip):
    out, f = contracts(version, tmp_path_factory, addon_zip)
    a = rgb(read_exr(out / "light_before.exr"), "specular").astype(np.float64)
    b = rgb(read_exr(out / "light_after.exr"), "specular").astype(np.float64)
    lit = a.max(axis=-1) > 1e-3
    assert lit.sum() > 20
    want = np.array(f["light_after"]["color"]) * f["light_after"]["energy"] / f["light_before"]["energy"]
    ratio = b[lit] / a[lit]
    assert np.abs(ratio - want).max() <= 1e-4 * want.max(), (ratio.min(0), ratio.max(0), want)


@pytest.mark.parametrize("version", VERSIONS)
def test_set_method_and_preview_with_nothing_selected(version, tmp_path_factory, addon_zip):
    _out, f = contracts(version, tmp_path_factory, addon_zip)
    ns = f["none_selected"]
    for op in ("set_method", "set_preview"):
        res, reports = ns[op]
        assert res == ["CANCELLED"]
        assert len(reports) == 1 and reports[0].startswith("Warning:") and "nothing changed" in reports[0]
    assert ns["method_after"] == "refit-3" and ns["preview_after"] == "approximation"


@pytest.mark.parametrize("version", VERSIONS)
def test_needs_rebuild_and_changed_definition(version, tmp_path_factory, addon_zip):
    _out, f = contracts(version, tmp_path_factory, addon_zip)
    assert f["needs_rebuild"] == {"same": False, "same_version_other_digest": True, "older": True,
                                  "newer": False, "missing": True}
    c = f["changed_definition"]
    assert c["same_pointer"] and c["digest"] == c["good_digest"] and c["nodes"] == c["good_nodes"]


@pytest.mark.parametrize("version", VERSIONS)
def test_upgrade_groups_rebuilds_dot_001_copies(version, tmp_path_factory, addon_zip):
    _out, f = contracts(version, tmp_path_factory, addon_zip)
    u = f["upgrade_copy"]
    assert u["name"] == "Phong Approx Specular: lyon.001"
    assert u["reported"] == [u["name"]]
    # reported as upgraded AND upgraded: current version, the base group's nodes and digest
    assert u["version"] == f["group_version"] and u["nodes"] == u["base_nodes"] and u["digest"] == u["base_digest"]
    assert u["again"] == []  # nothing left outdated


@pytest.mark.parametrize("version", VERSIONS)
def test_shared_light_datablock_resolves_to_the_assigned_object(version, tmp_path_factory, addon_zip):
    _out, f = contracts(version, tmp_path_factory, addon_zip)
    assert f["assign_shared"] == ["FINISHED"]
    assert f["shared_light_objects"] == ["Lamp B"]  # not "Lamp A", the first object using the light
