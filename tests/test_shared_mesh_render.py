"""Objects sharing one mesh (linked duplicates, a DATA material slot) in the Blender stage: the
several-method job must give the single-method jobs' pixels, bit for bit. The first object converted
already shows the converted material to the others; converting that one again (it has no Principled
BSDF) gave the default Principled's finish (n = 7.5 instead of the file's 1) and a chain of
"PA compare:PA compare:..." materials: 0.63 off on the sesame seeds of the corpus' burger file."""

from __future__ import annotations

import json

import pytest

from tests.pipeline import suite


@pytest.fixture(scope="module")
def checks(tmp_path_factory):
    d = tmp_path_factory.mktemp("shared-mesh")
    p = suite.run_script(suite.HERE / "shared_mesh_checks.py", d, timeout=300)
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_the_file_can_show_the_fault(checks):
    # three objects on screen, with a highlight, and a finish unlike the default Principled's
    assert checks["ok"] == [True, True, True], checks["messages"]
    assert checks["object_ids"] == [1.0, 2.0, 3.0]
    assert checks["highlight_max"] > 0.5
    assert checks["finish_phong_size"] == {"file": 1.0, "default": 7.5}


def test_several_method_job_equals_single_method_jobs(checks):
    for m, row in checks["methods"].items():
        assert row == {"beauty_vs_single": 0.0, "specular_vs_single": 0.0}, m


@pytest.mark.parametrize("prepare, name", [("comparison", "PA compare:Seed"), ("scene", "PA:Seed")])
def test_one_converted_material_with_the_files_finish(checks, prepare, name):
    got = checks[prepare]
    assert set(got["materials"].values()) == {name}
    assert set(got["phong_size"].values()) == {1.0}
    assert got["made"] == [name]  # converted once, not once per object
