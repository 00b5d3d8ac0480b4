"""One Cycles render for several methods (render_blender's several-method jobs) and the error the
models core predicts from its per-light AOVs: every built-in scene, the user file and a two-light
file with several n (tests/pipeline/batch_checks.py renders them, 40×24)."""

from __future__ import annotations

import json

import pytest
from phong_approx.core import models, passes
from phong_pipeline.workers import aov_files, blender, scenes

from tests.pipeline import suite

METHODS = list(models.METHODS)


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    out, _res = suite.baseline_results()  # reuses its cached scene .blend files and user.blend
    d = tmp_path_factory.mktemp("batch")
    p = suite.run_script(suite.HERE / "batch_checks.py", d, out / "cache", out / "user.blend", timeout=600)
    return json.loads(p.stdout.strip().splitlines()[-1])


def _rows(scene):
    return {m: r for m, r in scene["methods"].items() if isinstance(r, dict)}


def test_every_job_rendered_and_every_scene_checked(batch):
    failed = {k: v["message"] for k, v in batch["results"].items() if not v["ok"]}
    assert not failed
    assert set(batch["scenes"]) == {*scenes.SCENES, "user", "two-light"}
    # the user file's point, sun and spot light (spot lights are compared since issue 18)
    assert batch["scenes"]["two-light"]["lights"] == 2 and batch["scenes"]["user"]["lights"] == 3
    assert len(batch["scenes"]["two-light"]["n_values"]) >= 4  # several n, per pixel


def test_batched_aovs_equal_the_single_method_renders(batch):
    for name, scene in batch["scenes"].items():
        rows = _rows(scene)
        assert set(rows) == set(METHODS)
        for m, r in rows.items():
            assert r["beauty_vs_single"] <= 1e-7, (name, m, r)
            assert r["specular_vs_single"] <= 1e-7, (name, m, r)
        # the comparison can fail: the other methods' beauty is far from exact's single render
        assert scene["methods"]["control_other_vs_exact_single"] > 1e-2, name


def test_prediction_matches_blender_vs_exact_on_every_method_and_scene(batch):
    for name, scene in batch["scenes"].items():
        for m, r in _rows(scene).items():
            bve, pred = r["blender_vs_exact"], r["predicted_mean_abs"]
            assert abs(pred - bve) <= max(0.05 * bve, 1e-7), (name, m, bve, pred)
            assert r["predicted_max_abs"] >= pred
            assert r["predicted_vs_blender_max_abs"] < 1e-6, (name, m)  # the per-pixel passes agree too
            lights = f"{scene['lights']} light{'s' if scene['lights'] != 1 else ''}"
            assert lights in r["predicted_basis"], (name, m, r["predicted_basis"])
    # a prediction that can be wrong: non-zero wherever a method differs from exact
    assert _rows(batch["scenes"]["two-light"])["schlick"]["predicted_mean_abs"] > 1e-4


def test_prediction_positive_controls(batch):
    """What the per-light AOVs are for: without them the prediction misses by far more than 5 %."""
    def miss(scene, m, key):
        r = _rows(batch["scenes"][scene])[m]
        return abs(r[key] - r["blender_vs_exact"]) / r["blender_vs_exact"]

    # the first light only (the old x AOV): wrong wherever a second light adds a highlight
    for scene in ("two-lights", "multi-object", "user", "two-light"):
        assert max(miss(scene, m, "predicted_first_light") for m in METHODS if m != "exact") > 0.05, scene
    # t rebuilt from x = n·log2(max(t, 2^-100)): Romanyuk's S for n < 2 depends on cos γ < 0
    assert miss("spheres", "romanyuk", "predicted_via_x") > 0.05
    assert miss("two-light", "romanyuk", "predicted_via_x") > 0.05


def test_several_method_job_files(batch):
    scene = batch["scenes"]["two-light"]
    # shared: the per-light AOVs, the object ids of the coverage comparison and the material ids,
    # and the hit's normal and position (Cycles' passes), for lights in a surface's plane (core.grazing)
    want = {f"{m}/{f}" for m in METHODS for f in aov_files.METHOD_FILES} | set(aov_files.SHARED_FILES) \
        | {aov_files.OBJID, aov_files.MATID, aov_files.GEOMETRY}
    assert set(scene["files"]) == want  # the multilayer render.exr is gone
    assert scene["channels"] == {"x.exr": ["x.0", "x.1"], "t.exr": ["t.0", "t.1"],
                                 "K.exr": [f"K.{i}.{c}" for i in range(2) for c in "BGR"], "n.exr": ["n"]}
    assert scene["method_channels"] == ["B", "G", "R"]
    # the shared AOVs are the same whichever methods a job renders
    assert all(batch["shared_identical"].values())
    assert set(batch["some_files"]) == {f"{m}/{f}" for m in ("schlick", "refit-2") for f in aov_files.METHOD_FILES} \
        | set(aov_files.SHARED_FILES) | {aov_files.OBJID, aov_files.MATID, aov_files.GEOMETRY}
    assert batch["some"]["ok"] and batch["some"]["lights"] == ["Key"]


def test_unknown_method_fails_its_job_only(batch):
    bad = batch["bad"]
    assert not bad["ok"]
    assert "no-such-method" in bad["message"] and "torus" in bad["message"]
    assert batch["results"]["torus/all"]["ok"] and batch["some"]["ok"]


def test_several_method_job_through_a_blender_binary(batch):
    sub = batch["subprocess"]
    assert [r["ok"] for r in sub] == [True]
    assert sub[0]["lights"] == ["Warm point", "Cool sun"] and sub[0]["seconds"] > 0
    assert batch["sub_vs_inprocess"] == 0.0


def test_bad_method_ids_are_refused_before_rendering(tmp_path):
    for methods in ([], ["../../etc"], ["exact", "a/b"]):
        with pytest.raises(ValueError, match="method id|non-empty"):
            blender.render_batch([{"blend": "x.blend", "methods": methods, "width": 4, "height": 4,
                                          "out_dir": str(tmp_path)}])


def test_aov_names_fit_blenders_limits():
    aovs = passes.comparison_aovs(METHODS, 8)
    names = [a for a, _ in aovs]
    assert len(names) == len(set(names)) == 2 * len(METHODS) + 3 * 8 + 1
    # one light: the beauty of each method is base_0 + its specular, so base_0 is written once instead
    one = [a for a, _ in passes.comparison_aovs(METHODS, 1)]
    assert len(one) == len(METHODS) + 3 + 1 + 1 and "base_0" in one and not any(a.startswith("beauty_") for a in one)
    assert all("." not in a for a in names)
    with pytest.raises(ValueError, match="63 characters"):
        passes.comparison_aovs(["m" * 60], 1)
