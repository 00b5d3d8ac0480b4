"""The compare stage's scene task (stages.compare.compare_scene_task) on synthetic images, no renderer:
several (method, pass) items in one task give each item the values of a task holding that item alone,
and an item whose input is broken is an error of its own while the others complete."""

from __future__ import annotations

import math

import pytest
from phong_pipeline.client import plan
from phong_pipeline.stages import compare

from tests.run import report_fixture

METHODS = ("exact", "schlick", "paper-quadratic")
FACTS = {"exponents": [30.0], "same_geometry": {}}
TIMES = ("compare_s", "flip_s")


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return report_fixture.scene_inputs(tmp_path_factory.mktemp("cmp"), 30.0, METHODS)


def _values(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k not in TIMES}


def _alone(pov, render, exact, aovs, m, p, scene="the scene") -> dict:
    """The item (m, p) of a scene task that holds it alone, as the plan makes one for a single item."""
    got = compare.compare_scene_task({p: {"files": pov[p]}}, [render], exact, aovs, FACTS, None, [[m, p]],
                                     scene=scene)
    assert set(got["results"]) == {compare.item_key(m, p)}
    return got["results"][compare.item_key(m, p)]


def test_scene_task_gives_each_item_the_single_item_values(inputs):
    pov, renders, aovs = inputs
    items = [[m, p] for m in METHODS for p in plan.PASSES]
    refs = {p: {"files": pov[p]} for p in plan.PASSES}
    got = compare.compare_scene_task(refs, [renders[m] for m in METHODS], renders["exact"], aovs, FACTS, None, items)
    assert set(got["results"]) == {compare.item_key(m, p) for m, p in items}
    total = 0.0
    for m, p in items:
        one = _alone(pov, renders[m], renders["exact"], aovs, m, p)
        r = got["results"][compare.item_key(m, p)]
        assert _values(r["metrics"]) == _values(one["metrics"]), (m, p)
        assert sorted(r["files"]) == sorted(one["files"])
        for f in r["files"]:
            if f != "metrics.json":  # it holds the CPU times
                assert r["files"][f] == one["files"][f], (m, p, f)
        assert r["metrics"]["compare_s"] > 0
        total += r["metrics"]["compare_s"]
        if p == "beauty":  # exact's synthetic image is the reference's, pixel for pixel
            assert (r["metrics"]["flip_mean"] == 0.0) if m == "exact" else (r["metrics"]["flip_mean"] > 1e-4)
            assert r["metrics"]["flip_s"] > 0
        assert math.isfinite(r["metrics"]["predicted_mean_abs"])
    assert got["results"]["schlick/specular"]["metrics"]["mean_abs"] > 1e-4  # a real difference


def test_a_broken_input_fails_its_items_only(inputs):
    pov, renders, aovs = inputs
    broken = {"methods": {"schlick": {"ok": True, "files": {"beauty.exr": b"not an image",
                                                            "specular.exr": b"not an image"}}}}
    items = [[m, p] for m in ("exact", "schlick", "paper-quadratic") for p in plan.PASSES]
    refs = {p: {"files": pov[p]} for p in plan.PASSES}
    got = compare.compare_scene_task(refs, [renders["exact"], broken, renders["paper-quadratic"]], renders["exact"],
                                     aovs, FACTS, None, items, scene="spheres")
    res = got["results"]
    for p in plan.PASSES:
        assert "error" in res[f"schlick/{p}"] and "spheres" in res[f"schlick/{p}"]["error"], res[f"schlick/{p}"]
        for m in ("exact", "paper-quadratic"):
            assert "metrics" in res[f"{m}/{p}"], (m, p, res[f"{m}/{p}"].get("error"))
    # alone in its task, the broken item is that task's one error, naming the method and the scene
    alone = _alone(pov, broken, renders["exact"], aovs, "schlick", "specular", scene="spheres")
    assert set(alone) == {"error"} and "schlick" in alone["error"] and "spheres" in alone["error"], alone
