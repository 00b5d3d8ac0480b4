"""A stage is its module and one stages.registry entry: the plan, the run's ingest and publish need no
edit for it, and the client names no stage's files."""

from __future__ import annotations

import argparse
import inspect
import json
from pathlib import Path

from phong_pipeline.client import cache, config, plan
from phong_pipeline.commands import run as run_cmd
from phong_pipeline.stages import registry

PIPE = Path(plan.__file__).resolve().parents[1]
VERSIONS = {"bpy": "5.0.1", "blender": "5.0.1", "povray": "3.7.0.10"}
ECHO = registry.Stage("echo", "echo", None, "echo", "tests.run.echo_stage:echo_task", "tests.run.echo_stage:Echo",
                      (), "echo")


def _cfg(tmp_path):
    p = argparse.ArgumentParser()
    config.add_arguments(p)
    return config.from_args(p.parse_args(["--scenes", "spheres", "torus", "--methods", "exact", "--no-report",
                                          "--out", str(tmp_path / "out")]))


def _plan(cfg, store, items):
    return plan.make_plan(cfg, items, store, VERSIONS, plan.code_versions())


def test_a_registered_stage_is_planned_run_ingested_and_published(tmp_path, monkeypatch):
    cfg = _cfg(tmp_path)
    store = cache.Store(cfg.cache)
    # the control: without its entry, nothing of it is planned
    assert not any(n.stage == "echo" for n in _plan(cfg, store, plan.scene_items(cfg)).nodes.values())
    monkeypatch.setitem(registry.STAGES, "echo", ECHO)
    facts = {}
    for n in _plan(cfg, store, plan.scene_items(cfg)).nodes.values():  # every built-in result cached
        if n.stage == "extract":
            facts[n.scene] = json.dumps({"scene": n.scene, "key": n.key}).encode()
            store.put(n.kind, n.key, {"scene.json": facts[n.scene]})
        elif n.stage != "echo":
            store.put(n.kind, n.key, {"f": b"x"})
    items = plan.scene_items(cfg)
    p = _plan(cfg, store, items)
    assert [(t.stage, t.fn) for t in p.tasks] == [("echo", ECHO.task)] * 2  # one per scene, nothing else
    run = run_cmd.Run(cfg, store, p, items, progress=None)
    for t in p.tasks:  # as the executor does: cached inputs loaded by their stage, keyword arguments
        kwargs = {k: plan.load_input(p, v) if isinstance(v, plan.Ref) else v for k, v in t.kwargs.items()}
        run.on_done(t, plan.task_function(t.fn)(**kwargs), None)
    assert run.counts()["echo"] == {"rendered": 2, "cached": 0, "failed": 0}
    paths = run_cmd.publish(cfg, run, [])
    for s in items:
        assert (cfg.out / "echo" / f"{s.slug}.txt").read_bytes() == facts[s.name][::-1]
        assert paths[("echo", s.name)] == f"echo/{s.slug}.txt"
    # and a second plan finds them cached: no task
    again = _plan(cfg, store, plan.scene_items(cfg))
    assert again.tasks == [] and all(n.manifest for n in again.nodes.values() if n.stage == "echo")


# the stages' file names as code spells them (a quote before: "<pass>_flip.png" is the report's own)
STAGE_FILES = ('"preview.png"', '"test.png"', '"heat_g', '"flip.png"', '"metrics.json"', '"scene.json"', '"x.exr"',
               '"n.exr"', '"scene.blend"', '}.exr"', '}.json"', '}.log"')


def test_the_client_names_no_stage_files():
    client = [PIPE / "commands" / "run.py", *sorted((PIPE / "client").glob("*.py"))]
    found = {f.name: [n for n in STAGE_FILES if n in f.read_text()] for f in client}
    assert not {k: v for k, v in found.items() if v}
    # the control: the stages' plumbing, where they are named, has them
    plumbing = (PIPE / "stages" / "plumbing.py").read_text()
    assert [n for n in STAGE_FILES if n in plumbing] == list(STAGE_FILES)


def test_task_keywords_are_not_dask_submits_own():
    """The executor submits a task's keyword arguments beside Client.submit's own (key, workers, …)."""
    from distributed import Client

    own = {n for n, p in inspect.signature(Client.submit).parameters.items() if p.kind == p.KEYWORD_ONLY}
    assert {"key", "workers", "priority", "resources"} <= own  # the check reads the real signature
    for s in registry.STAGES.values():
        if s.task:
            params = set(inspect.signature(registry.resolve(s.task)).parameters)
            assert not params & own, (s.name, params & own)
