"""The POV-Ray stage: run a job written by :mod:`phong_approx.core.export_pov`, read its image.

* :func:`render` ``(job_dir_or_ini, timeout_s=120, pass_name="beauty")`` → ``dict(ok, image, seconds,
  message, log)``: :mod:`phong_approx.core.povray_run` (shared with the extension) with
  :func:`povray_exe`. It runs ``povray <pass>.ini`` in the job folder (a subprocess with a time limit) with
  ``HOME`` set to that folder, so POV-Ray reads the folder's ``.povray/3.7/povray.conf`` (file I/O
  confined to the folder, shell-outs forbidden), and captures all its messages in ``<pass>.log``.
  A parse error, a crash, a missing image or the time limit → ``ok`` False and ``message`` carrying
  POV-Ray's own error lines and the scene's name; it never raises for a failing job.
  Caveat, checked: Debian's POV-Ray 3.7.0.10 misreads the ``[File I/O Security]`` level of any
  povray.conf (its parser compares the wrong way), which leaves I/O restrictions *off* whatever the
  conf says (a job including a file outside its folder renders all the same). So the job is
  confined from outside:
  where bubblewrap (``bwrap``, Debian's ``bubblewrap``, installed by the set-up) can make a
  namespace, POV-Ray runs in one that sees only the read-only system (/usr, /etc: its includes and
  libraries), a private /tmp and the job folder, the only writable place (:func:`sandbox_prefix`;
  ``res["confined"]`` says whether it was). The exported SDL reads and writes no file besides its
  output image anyway.
* :func:`load_image` ``(path)`` → float32 (H, W, 3): the 16-bit PNG through OpenImageIO, times the
  scale S recorded by the exporter in ``<pass>.json`` beside it (quantisation step S/65535).
* :func:`povray_version` → e.g. ``"3.7.0.10"``. POV-Ray missing → :class:`PovrayMissing`.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from functools import lru_cache
from pathlib import Path

import numpy as np
from phong_approx.core import povray_run
from phong_approx.core.povray_run import (  # noqa: F401  (the pipeline's names for them)
    PovrayMissing,
    error_lines,
    sandbox_available,
    sandbox_prefix,
)


def povray_exe() -> str:
    """The POV-Ray executable: $PHONG_APPROX_POVRAY if set, else `povray` on PATH."""
    env = os.environ.get("PHONG_APPROX_POVRAY")
    if env:
        exe = shutil.which(env)
        if not exe:
            raise PovrayMissing(f"PHONG_APPROX_POVRAY={env}: no such executable")
        return exe
    return povray_run.find_povray()


@lru_cache(maxsize=1)
def povray_version() -> str:
    exe = povray_exe()
    p = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=30)
    m = re.search(r"POV-Ray\s+(\d+\.\d+[\w.]*)", p.stdout + p.stderr)
    return m.group(1) if m else (p.stdout + p.stderr).strip().splitlines()[0]


def render(job_dir_or_ini, timeout_s: float = 120.0, pass_name: str = "beauty") -> dict:
    """Run one POV-Ray job (:func:`phong_approx.core.povray_run.render` with :func:`povray_exe`)."""
    return povray_run.render(job_dir_or_ini, timeout_s, pass_name, exe=povray_exe())


def load_image(path) -> np.ndarray:
    """float32 (H, W, 3) of a POV-Ray PNG, times the scale recorded in the sidecar ``<stem>.json``."""
    import OpenImageIO as oiio

    p = Path(path)
    inp = oiio.ImageInput.open(str(p))
    if inp is None:
        raise OSError(f"{p}: cannot read image: {oiio.geterror()}")
    try:
        px = inp.read_image(0, 0, 0, 3, "float")
    finally:
        inp.close()
    if px is None:
        raise OSError(f"{p}: cannot read pixels")
    img = np.asarray(px, dtype=np.float32).reshape(inp.spec().height, inp.spec().width, -1)[..., :3]
    scale = 1.0
    meta = p.with_suffix(".json")
    if meta.is_file():
        scale = float(json.loads(meta.read_text()).get("scale", 1.0))
    return (img * np.float32(scale)).astype(np.float32)
