"""The stages, one entry each: everything the plan, the executor and the run command know of a stage.

A :class:`Stage` names its task (``"module:function"``), its plumbing (``"module:Class"``: the
client's side of the stage, :class:`phong_pipeline.stages.plumbing.Plumbing`: its nodes for a
scene and their keys, its tasks' keyword arguments, how a cached result is loaded as an input,
how a finished one is stored, the files it publishes) and the modules its cache key covers
(``code``: the roots of the import graph :mod:`phong_pipeline.client.code_graph` walks). Adding a
stage is its module (task and plumbing) and one entry here; the client names no stage's files.
A name without a dot is a module under ``phong_pipeline.stages``; one with dots is absolute.

The plan visits the stages in this order for every scene (a stage's nodes may read the nodes of
the stages above it). Importing this module imports nothing else of the pipeline (the client reads
it before any task; the bpy host reads the priorities).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class Stage:
    name: str  # the plan's name for its results (Node.stage, TaskSpec.stage)
    label: str  # its progress bar
    needs: str | None  # what its worker must have: "bpy", "povray" or None (any worker)
    kind: str  # the cache's folder for its results (also the first input of their keys)
    task: str | None  # "module:function"; None: another stage's task makes it
    plumbing: str  # "module:Class", the client's side of it (module doc)
    code: tuple  # the modules (or "module:function") whose import graph its key covers; () for none
    counted_as: str  # its name in the provenance's counts (rendered / cached / failed)
    # its tasks' Dask priority (higher first, plan order within): what feeds the most work first,
    # builds and extractions (every other task needs them), POV-Ray (its tasks leave their thread
    # once POV-Ray runs: started together, their waits overlap each other and the Blender renders
    # that follow), then Blender, and the comparisons last
    priority: int = 0
    on_demand: bool = False  # made only when a result to make reads it (a built-in scene's .blend)
    renderer: bool = False  # its tasks' seconds and CPU time are the provenance's render times

    def hooks(self):
        """The stage's plumbing object (module doc)."""
        return resolve(self.plumbing)(self)


def resolve(name: str):
    """``"module:attribute"`` (module doc: relative to ``phong_pipeline.stages`` without a dot)."""
    mod, attr = name.split(":")
    return getattr(importlib.import_module(mod if "." in mod else f"phong_pipeline.stages.{mod}"), attr)


_BPY_HOST = "phong_pipeline.stages.bpy_host"
_RENDER = ("phong_pipeline.stages.blender:render_task", f"{_BPY_HOST}:_op_render")
STAGES = {s.name: s for s in (
    Stage("scene", "scenes", "bpy", "scenes", "scenes:build_task", "plumbing:Scene",
          ("phong_pipeline.stages.scenes:build_task", f"{_BPY_HOST}:_op_build"), "scenes", 4, on_demand=True),
    Stage("extract", "extract", "bpy", "scene_data", "extract:extract_task", "plumbing:Extract",
          ("phong_pipeline.stages.extract:extract_task", f"{_BPY_HOST}:_op_extract"), "extract", 3),
    Stage("povray", "POV-Ray", "povray", "povray", "povray:povray_task", "plumbing:Povray",
          ("phong_pipeline.stages.povray:povray_task",), "povray", 2, renderer=True),
    # ONE Cycles render gives the methods' images and the scene's shared AOVs (per-light x, n, ids)
    Stage("blender", "Blender", "bpy", "blender", "blender:render_task", "plumbing:Blender",
          _RENDER, "blender", 1, renderer=True),
    Stage("aovs", "Blender", "bpy", "blender_aovs", None, "plumbing:Aovs",
          _RENDER, "aovs", 1),
    Stage("compare", "compare", None, "compare", "compare:compare_scene_task", "plumbing:Compare",
          ("phong_pipeline.stages.compare:compare_scene_task", "phong_pipeline.stages.extract:compare_facts"), "compare", 0),
)}


def get(name: str) -> Stage:
    """The stage ``name``; a name no entry has is a programming error that names the known ones."""
    try:
        return STAGES[name]
    except KeyError:
        raise KeyError(f"no stage {name!r} in stages.registry (known: {', '.join(STAGES)})") from None
