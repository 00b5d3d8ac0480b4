"""Where a run's numbers come from: phong-approx's version and commit, tool versions, the machine, the command,
the cluster."""

from __future__ import annotations

import os
import platform
import shlex
import sys
import time
from pathlib import Path

from .. import about


def versions(blender_path: str | None, memo_dir: Path | None = None) -> dict:
    """Versions of everything that makes a result (the renderers' enter the cache keys);
    ``memo_dir``: where POV-Ray's answer is kept per binary (:func:`..workers.povray.povray_version`)."""
    from importlib import metadata

    import OpenImageIO as oiio

    from ..workers import blender, povray

    v = {"phong_approx": about.version(), "python": platform.python_version(), "openimageio": oiio.VERSION_STRING}
    for dist in ("flip-evaluator", "bpy", "numpy", "rich", "jinja2", "matplotlib", "dask", "distributed"):
        try:
            v[dist.replace("-", "_")] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            v[dist.replace("-", "_")] = None
    v["povray"] = povray.povray_version(memo_dir)
    # whether POV-Ray was confined is recorded by each worker with its render (results.json "confinement")
    v["blender"] = blender.blender_version(blender_path)
    return v


def machine() -> dict:
    mem = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemTotal"):
                    mem = round(int(line.split()[1]) / 1024 / 1024, 1)
    except OSError:
        pass
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"host": platform.node(), "system": platform.platform(), "cpu": cpu, "cores": os.cpu_count(),
            "memory_gb": mem}


def record(versions_: dict, cluster: dict | None, timings: dict, counts: dict, render_s: dict,
           transfer: dict, render_cpu_s: dict | None = None, compare_warmup_s: float = 0.0,
           povray_stage: dict | None = None) -> dict:
    """``povray_stage``: ``busy_s``, the time during which at least one POV-Ray ran (its jobs
    overlap), and ``thread_s``, how long its tasks held workers' threads."""
    return {"phong_approx": about.source(), "versions": versions_, "command": shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]]),
            "cwd": os.getcwd(), "machine": machine(), "started": time.strftime("%Y-%m-%d %H:%M:%S"),
            "cluster": cluster, "stage_s": timings, "counts": counts, "render_s": render_s,
            "render_cpu_s": render_cpu_s or {}, "povray_stage": povray_stage or {},
            "compare_warmup_s": compare_warmup_s,
            "transfer_bytes": transfer}
