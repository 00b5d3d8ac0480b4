"""The stages, one entry each: what the plan, the executor and the run command know of a stage.

Adding a stage is one :class:`Stage` here plus its module under ``stages/`` (its task) and, if its
result is stored in a new way, an ``ingest_<name>`` method of :class:`phong_pipeline.commands.run.Run`.
Importing this module imports nothing else of the pipeline (the client reads it before any task).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Stage:
    name: str  # the plan's name for its results (Node.stage, TaskSpec.stage)
    label: str  # its progress bar
    needs: str | None  # what its worker must have: "bpy", "povray" or None (any worker)
    kind: str  # the cache's folder for its results (also the first input of their keys)
    code: tuple  # the plan.code_versions() entries its key covers
    task: str | None  # "module:function" under phong_pipeline.stages; None: another stage's task makes it
    ingest: str  # how the client stores a finished task's result: Run.ingest_<ingest>
    counted_as: str  # its name in the provenance's counts (rendered / cached / failed)
    # its tasks' Dask priority (higher first, plan order within): what feeds the most work first,
    # builds and extractions (every other task needs them), POV-Ray (its tasks leave their thread
    # once POV-Ray runs: started together, their waits overlap each other and the Blender renders
    # that follow), then Blender, and the comparisons last
    priority: int = 0


STAGES = {s.name: s for s in (
    Stage("scene", "scenes", "bpy", "scenes", ("scene",), "scenes:build_task", "files", "scenes", 4),
    Stage("extract", "extract", "bpy", "scene_data", ("scene_data",), "extract:extract_task", "extract", "extract", 3),
    Stage("povray", "POV-Ray", "povray", "povray", ("export_pov", "render_povray"), "povray:povray_task",
          "povray", "povray", 2),
    # ONE Cycles render gives the methods' images and the scene's shared AOVs (per-light x, n, ids)
    Stage("blender", "Blender", "bpy", "blender", ("render_blender",), "blender:render_task", "render", "blender", 1),
    Stage("aovs", "Blender", "bpy", "blender_aovs", ("render_blender",), None, "render", "aovs", 1),
    Stage("compare", "compare", None, "compare", ("compare",), "compare:compare_scene_task", "items", "compare", 0),
)}


def get(name: str) -> Stage:
    """The stage ``name``; a name no entry has is a programming error that names the known ones."""
    try:
        return STAGES[name]
    except KeyError:
        raise KeyError(f"no stage {name!r} in stages.registry (known: {', '.join(STAGES)})") from None
