"""How the project starts its child processes: our code only, within limits. No bpy.

* :func:`python_env` ``(env)``: the environment of a Python child (the bpy host, the extension's
  child Blender, any Python we start): ``PYTHONSAFEPATH=1``, so neither the child nor anything *it*
  starts puts the working folder (or a script's folder) first on ``sys.path``. A ``json.py`` in the
  folder where a user runs ``phong-approx run`` (an unpacked download, a shared folder) would
  otherwise be imported instead of the standard library's, and run.
* :data:`SAFE_PATH_FLAG` (``-P``): the same for the child itself, on its command line.
* :func:`guard_imports` ``()``: ``PYTHONSAFEPATH=1`` in *this* process' environment, before anything
  starts a child that we do not start ourselves: Dask's worker processes, multiprocessing's
  resource tracker and pools are started with ``-c`` and no ``-P``, which puts the working folder
  first on ``sys.path``, and import ``threading``, ``selectors`` and the like before any of our
  code runs (Dask's ``env=`` is applied only once the child is up). ``PYTHONSAFEPATH`` is read at
  start-up, so the child must inherit it. :data:`CONTROL_ENV` set to ``1`` leaves it out (the old
  behaviour, for the tests' positive control only).
* :func:`set_limits` ``(pid, memory_bytes, cpu_s)``: a running child's ``RLIMIT_AS`` and
  ``RLIMIT_CPU`` (``None``: that limit is not set). Beyond its memory limit a child's allocations
  fail (Blender then stops with an error or crashes); beyond its CPU time the kernel ends it.
"""

from __future__ import annotations

import os
import sys

SAFE_PATH_FLAG = "-P"
CONTROL_ENV = "PHONG_APPROX_CONTROL_UNSAFE_PATH"
LINUX = sys.platform.startswith("linux")  # prlimit(2)


def python_env(env: dict | None = None) -> dict:
    """``env`` (default: this process') for a Python child that must import only our code."""
    out = dict(os.environ if env is None else env)
    out["PYTHONSAFEPATH"] = "1"
    return out


def guard_imports() -> bool:
    """Set ``PYTHONSAFEPATH=1`` in ``os.environ`` (module doc) unless :data:`CONTROL_ENV` is ``1``;
    True if it is set now. Every child started later, by us or by a library, inherits it."""
    if os.environ.get(CONTROL_ENV) == "1":
        return False
    os.environ["PYTHONSAFEPATH"] = "1"
    return True


def set_limits(pid: int, memory_bytes: int | None = None, cpu_s: float | None = None) -> None:
    """Set process ``pid``'s address-space and CPU-time limits (``prlimit(2)``; None: not set).
    Linux only (``prlimit(2)`` is Linux's): elsewhere the child runs without them."""
    if LINUX:
        import resource

        if memory_bytes:
            resource.prlimit(pid, resource.RLIMIT_AS, (int(memory_bytes), int(memory_bytes)))
        if cpu_s:
            soft = max(1, int(cpu_s + 0.999))
            resource.prlimit(pid, resource.RLIMIT_CPU, (soft, soft + 5))
