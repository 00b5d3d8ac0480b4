"""The POV-Ray stage: run a job written by :mod:`phong_approx.core.export_pov`, read its image.

* :func:`render` ``(job_dir_or_ini, timeout_s=120, pass_name="beauty")`` → ``dict(ok, image, seconds,
  cpu_s, message, log)`` (:func:`start`: the same in the background): :mod:`phong_approx.core.povray_run` (shared with the extension) with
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
  scale S recorded by the exporter in ``<pass>.json`` beside it (quantisation step S/65535). A missing
  or unreadable sidecar, or a scale that is not a finite number > 0, is a :class:`SidecarError`
  naming the file (without it the image's values are unknown; it never defaults to 1).
* Messages name the scene through :func:`phong_approx.core.untrusted.display_name` (one line, quoted).
* :func:`povray_version` → e.g. ``"3.7.0.10"``. POV-Ray missing → :class:`PovrayMissing`.
* :func:`quantisation_floor` ``(ref, scale)`` → the mean abs the 16-bit output alone adds;
  :func:`merge_exposures` lowers it with a second, k times brighter render of the pass.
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


class SidecarError(OSError):
    """A POV-Ray image without a usable ``<stem>.json`` (its scale): the message names the file."""


def povray_exe() -> str:
    """The POV-Ray executable: $PHONG_APPROX_POVRAY if set, else `povray` on PATH."""
    env = os.environ.get("PHONG_APPROX_POVRAY")
    if env:
        exe = shutil.which(env)
        if not exe:
            raise PovrayMissing(f"PHONG_APPROX_POVRAY={env}: no such executable")
        return exe
    return povray_run.find_povray()


@lru_cache(maxsize=4)
def povray_version(memo_dir: Path | None = None) -> str:
    """``povray --version``'s number. With ``memo_dir`` (the client's cache folder) it is asked
    once per binary: the answer is kept under the executable's path, inode, size and mtime, so a
    re-run does not wait 0.2 s on POV-Ray's start-up and a changed binary is asked again."""
    exe = povray_exe()
    memo = stamp = None
    if memo_dir is not None:
        st = os.stat(exe)
        stamp = [os.path.realpath(exe), st.st_ino, st.st_size, st.st_mtime_ns]
        memo = Path(memo_dir) / "povray-version.json"
        try:
            got = json.loads(memo.read_text())
            if got["stamp"] == stamp and isinstance(got["version"], str):
                return got["version"]
        except (OSError, ValueError, KeyError, TypeError):
            pass
    p = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=30)
    m = re.search(r"POV-Ray\s+(\d+\.\d+[\w.]*)", p.stdout + p.stderr)
    version = m.group(1) if m else (p.stdout + p.stderr).strip().splitlines()[0]
    if memo is not None:
        from ..client import cache

        try:
            cache.atomic_write_json(memo, {"stamp": stamp, "version": version})
        except OSError:
            pass  # a read-only cache: asked again next time
    return version


def render(job_dir_or_ini, timeout_s: float = 120.0, pass_name: str = "beauty", **limits) -> dict:
    """Run one POV-Ray job (:func:`phong_approx.core.povray_run.render` with :func:`povray_exe`;
    ``limits``: its memory limit, whether it may run unconfined, the options that raise them)."""
    return start(job_dir_or_ini, timeout_s, pass_name, **limits).result()


def start(job_dir_or_ini, timeout_s: float = 120.0, pass_name: str = "beauty", **limits) -> povray_run.PovrayJob:
    """The same job started in the background (:class:`phong_approx.core.povray_run.PovrayJob`)."""
    return povray_run.PovrayJob(job_dir_or_ini, timeout_s, pass_name, exe=povray_exe(), **limits)


def load_image(path) -> np.ndarray:
    """float32 (H, W, 3) of a POV-Ray PNG, times the scale recorded in the sidecar ``<stem>.json``."""
    import OpenImageIO as oiio

    p = Path(path)
    inp = oiio.ImageInput.open(str(p))
    if inp is None:
        raise OSError(f"{p}: cannot read image: {oiio.geterror()}")
    try:
        spec = inp.spec()  # read while the file is open: the spec belongs to the ImageInput
        height, width = spec.height, spec.width
        px = inp.read_image(0, 0, 0, 3, "float")
    finally:
        inp.close()
    if px is None:
        raise OSError(f"{p}: cannot read pixels")
    img = np.asarray(px, dtype=np.float32).reshape(height, width, -1)[..., :3]
    return (img * np.float32(image_scale(p))).astype(np.float32)


def image_scale(png) -> float:
    """The scale S of a POV-Ray image, from its sidecar ``<stem>.json`` (module doc)."""
    meta = Path(png).with_suffix(".json")
    try:
        scale = json.loads(meta.read_text())["scale"]
    except FileNotFoundError:
        raise SidecarError(f"{meta}: missing (the scale of {Path(png).name} is recorded there)") from None
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SidecarError(f"{meta}: no readable scale ({type(e).__name__}: {e})") from None
    if isinstance(scale, bool) or not isinstance(scale, int | float) or not np.isfinite(scale) or scale <= 0:
        raise SidecarError(f"{meta}: scale {scale!r} is not a finite number > 0")
    return float(scale)


def quantisation_floor(ref: np.ndarray, scale: float) -> float:
    """The mean abs difference POV-Ray's 16-bit output alone adds to any comparison with it.

    A value v in (0, S) is stored as round(v/S·65535): an error uniform on ±½ step, step =
    S/65535, whose mean magnitude is step/4; exact zeros (the black background) are stored exactly.
    So over all channel values the expected mean abs is (S/65535/4) × (fraction of values > 0).
    Bright scenes (strong suns: S of 20 to 30) reach 1e-4 with no pixel off by more than a step,
    as near-threshold user files do; a measured mean abs this close to the floor is the
    reference's precision, not a shading difference.
    """
    ref = np.asarray(ref)
    if ref.size == 0:
        return 0.0
    return float(scale) / 65535.0 / 4.0 * float(np.count_nonzero(ref > 0)) / ref.size


def merge_exposures(base: np.ndarray, bright: np.ndarray, bright_scale: float) -> np.ndarray:
    """One image from a pass rendered at scale S (``base``) and at S/k (``bright``, from
    ``export_pov.write_pov(..., exposure=k)``), both as :func:`load_image` returns them: ``bright``
    where none of the pixel's channels clipped (below S/k by more than a step and a half), else
    ``base``. The result's quantisation floor drops k-fold on the pixels below S/k.
    """
    base = np.asarray(base, dtype=np.float32)
    bright = np.asarray(bright, dtype=np.float32)
    if base.shape != bright.shape:
        raise ValueError(f"exposures differ in size: {base.shape} and {bright.shape}")
    ok = np.all(bright < bright_scale * (1.0 - 1.5 / 65535.0), axis=-1, keepdims=True)
    return np.where(ok, bright, base)
