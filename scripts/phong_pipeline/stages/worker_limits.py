"""This worker's values of the run's worker-scope limits (:mod:`phong_pipeline.limits`): POV-Ray's and
the bpy host's memory, unconfined POV-Ray, a .blend's external paths; and the batch's bounds
(:data:`BOUNDS`, :mod:`.bounds`).

:data:`LIMITS` holds them in each worker process; the client registers
:class:`phong_pipeline.client.executor.Limits`, a Dask worker plugin that sets them, so every worker of
the run (and one that joins or restarts later) has the run's values before it runs a task. A worker
that never got them (a task run outside a cluster) keeps the table's defaults, which are
``phong-approx run``'s. :data:`RAISE_WITH` names the option that raises each limit, for the
messages of a task that hits one.
"""

from __future__ import annotations

from .. import limits

LIMITS: dict = limits.defaults(limits.WORKER)
RAISE_WITH = limits.RAISE_WITH
# the batch's bounds in this worker (stages.bounds: {"run", "jobs", "memory_budget"}); None: no bounds
BOUNDS: dict | None = None


def povray_limits() -> dict:
    """:func:`phong_approx.core.povray_run.render`'s keyword arguments for this worker's limits."""
    return {"memory_bytes": LIMITS["memory_bytes"], "unconfined_ok": LIMITS["allow_unconfined"],
            "raise_with": RAISE_WITH}
