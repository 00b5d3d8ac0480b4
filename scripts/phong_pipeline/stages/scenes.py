"""Stage 1, scenes: build a built-in scene's .blend (in a worker's bpy host) and return its bytes."""

from __future__ import annotations

import time
from pathlib import Path

from . import TaskFailed, bpy_host, require, worker_name


def build_task(name: str) -> dict:
    """``{"files": {"scene.blend": bytes}, "seconds"}`` of built-in scene ``name`` (phong_pipeline.workers.scenes)."""
    require("bpy", f"building scene {name!r}")
    t0 = time.perf_counter()
    with bpy_host.scratch("pa-scene-") as tmp:
        blend = Path(tmp) / "scene.blend"
        try:
            bpy_host.call("build", {"name": name, "blend": str(blend)}, f"building scene {name!r}")
        except TaskFailed as e:
            raise TaskFailed(f"building scene {name!r} failed: {e}") from None
        if not blend.is_file():
            raise TaskFailed(f"building scene {name!r} wrote no .blend")
        return {"files": {"scene.blend": blend.read_bytes()}, "seconds": time.perf_counter() - t0,
                "worker": worker_name()}
