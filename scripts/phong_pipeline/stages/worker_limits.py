"""The run's limits on every worker: POV-Ray's and the bpy host's memory, a frame's pixels, unconfined POV-Ray,
and the batch's bounds (``bounds``: :mod:`.bounds`, None without).

:data:`LIMITS` holds them in each worker process; the client registers
:class:`phong_pipeline.executor.Limits`, a Dask worker plugin that sets them, so every worker of the run (and one that joins or restarts later) has the run's
values before it runs a task. A worker that never got them (a task run outside a cluster) keeps
the defaults, which are ``phong-approx run``'s. :data:`RAISE_WITH` names the option that raises
each limit, for the messages of a task that hits one.
"""

from __future__ import annotations

from phong_approx.core.povray_run import DEFAULT_MEMORY_BYTES
from phong_approx.core.scene_desc import MAX_PIXELS

LIMITS: dict = {"memory_bytes": DEFAULT_MEMORY_BYTES, "allow_unconfined": False, "max_pixels": MAX_PIXELS,
                "allow_external_paths": False, "bounds": None}
RAISE_WITH = {"time": "--timeout", "memory": "--memory-limit", "sandbox": "--allow-unconfined",
              "pixels": "--max-pixels", "budget": "--memory-budget"}


def povray_limits() -> dict:
    """:func:`phong_approx.core.povray_run.render`'s keyword arguments for this worker's limits."""
    return {"memory_bytes": LIMITS["memory_bytes"], "unconfined_ok": LIMITS["allow_unconfined"],
            "raise_with": RAISE_WITH}
