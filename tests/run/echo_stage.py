"""A stage of the tests' own, registered by tests/test_stage_plugin.py alone: one result per scene,
its extraction's scene.json reversed, published as ``echo/<slug>.txt``."""

from __future__ import annotations

from pathlib import Path

from phong_pipeline.stages.plumbing import Plumbing, Publish


def echo_task(data: dict, scene: str) -> dict:
    return {"files": {"echo.txt": data["files"]["scene.json"][::-1]}, "seconds": 0.0, "scene": scene}


class Echo(Plumbing):
    def nodes(self, planner, item):
        ex = planner.get("extract", item.name)
        planner.node(self.name, item.name, dict(data=ex.key, code=planner.code(self.name)), reads=[ex])

    def tasks(self, planner, items):
        for s in items:
            n = planner.get(self.name, s.name)
            if n is not None and n.needed:
                planner.task(self.name, [n.key], dict(data=planner.ref(planner.get("extract", s.name)), scene=s.name),
                             s.name)

    def publish(self, view, item):
        n = view.plan.get(self.name, item.name)
        if n is None or n.manifest is None:
            return []
        return [Publish(Path(n.manifest["dir"]) / "echo.txt", f"echo/{item.slug}.txt", key=("echo", item.name))]
