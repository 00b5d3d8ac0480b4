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
* :func:`quantisation_floor` ``(ref, scales)`` → the mean abs the 16-bit output alone adds;
  :func:`exposure_plan` chooses, from a first render at the bound scale, the image's own scale
  and, where the image is bright, brighter bracketed exposures; :func:`merge_all` merges them
  (:func:`merge_exposures`: a pair).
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
        from ..files import atomic_write_json

        try:
            atomic_write_json(memo, {"stamp": stamp, "version": version})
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


STEPS = 65535  # a 16-bit PNG's steps over [0, S]
CLIP_MARGIN = 1.5 / STEPS  # a value this close below S (relatively) may have clipped
REFINE_GAIN = 1.25  # a further exposure is taken when it lowers the floor at least this much
BRACKET = 16  # each bracketed exposure is this much brighter than the one before
FLOOR_GOAL = 1e-5  # the brackets aim the quantisation floor below this (a tenth of the baseline's 1e-4)
MAX_EXPOSURES = 3  # further exposures of a pass at most (one POV-Ray run renders them all)


def pixel_steps(img: np.ndarray, scales) -> np.ndarray:
    """The quantisation step (H, W) of each pixel of an image merged from exposures at ``scales``
    (:func:`merge_all`): that of the finest exposure none of whose channels clip there."""
    img = np.asarray(img)
    scales = sorted((float(s) for s in np.atleast_1d(scales)), reverse=True)
    top = img.max(axis=-1) if img.ndim == 3 else img
    step = np.full(top.shape, scales[0] / STEPS, dtype=np.float64)
    for s in scales[1:]:
        step[top < s * (1.0 - CLIP_MARGIN)] = s / STEPS
    return step


def quantisation_floor(ref: np.ndarray, scale, mask=None) -> float:
    """The mean abs difference POV-Ray's 16-bit output alone adds to any comparison with it.

    A value v in (0, S) is stored as round(v/S·65535): an error uniform on ±½ step, step =
    S/65535, whose mean magnitude is step/4; exact zeros (the black background) are stored exactly.
    So over all channel values the expected mean abs is (S/65535/4) × (fraction of values > 0).
    ``scale``: S, or the scales of the exposures an image was merged from (:func:`merge_all`: each
    pixel has the step of the finest one it was taken from, :func:`pixel_steps`); ``mask`` (H, W):
    the pixels compared (the shading figure's). Bright scenes (strong suns: S of 20 to 30) reach
    1e-4 with no pixel off by more than a step; a measured mean abs this close to the floor is the
    reference's precision, not a shading difference.
    """
    ref = np.asarray(ref)
    if ref.size == 0:
        return 0.0
    step = pixel_steps(ref, scale)
    lit = (ref > 0).sum(axis=-1) if ref.ndim == 3 else (ref > 0).astype(np.int64)
    per = ref.shape[-1] if ref.ndim == 3 else 1
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        step, lit = step[mask], lit[mask]
    if step.size == 0:
        return 0.0
    return float(np.sum(step * lit) / 4.0 / (step.size * per))


def exposure_plan(first: np.ndarray, scale: float) -> list[float]:
    """The scales of the further exposures that lower the quantisation floor of a pass rendered once
    at ``scale`` (the bound S, far above the image where lights shine elsewhere), finest last; []
    when the first render is good as it is.

    Each further exposure's scale sits just above (2 of the first render's steps, which know each
    value to half a step, and 0.1 %) a value of the pixels not yet finer: their maximum (the first
    one, the image's own scale), or their 99th, 90th or 50th percentile, whichever gives the lowest
    floor (:func:`quantisation_floor`, estimated on the first image's values); the brighter pixels
    clip there and come from a coarser exposure (:func:`merge_all`). Exposures are added while the
    floor is above :data:`FLOOR_GOAL` (a tenth of the baseline's 1e-4: below it a second POV-Ray
    run, ~0.5 s of its own waiting and a frame per exposure, buys nothing the baseline can see), each
    lowering it at least :data:`REFINE_GAIN` times (an image itself bright, M ≳ 26, cannot reach
    1e-4 in one exposure: brackets), at most :data:`MAX_EXPOSURES`.
    """
    first = np.asarray(first, dtype=np.float64)
    if first.size == 0:
        return []
    top = first.max(axis=-1) if first.ndim == 3 else first
    margin = 2.0 * float(scale) / STEPS
    levels: list[float] = []
    cur = quantisation_floor(first, [scale])
    while len(levels) < MAX_EXPOSURES:
        finest = levels[-1] if levels else float(scale)
        under = top[(top > 0) & (top < finest * (1.0 - CLIP_MARGIN))]
        if under.size == 0:
            break
        cands = {min(finest, (float(v) + margin) * (1.0 + 1e-3))
                 for v in np.quantile(under, [1.0, 0.99, 0.9, 0.5])}
        got = min(((quantisation_floor(first, [scale, *levels, c]), c) for c in cands if c < finest),
                  default=None)
        if cur <= FLOOR_GOAL or got is None or got[0] * REFINE_GAIN > cur:
            break
        cur = got[0]
        levels.append(got[1])
    return levels


def merge_all(images) -> np.ndarray:
    """One image from exposures of a pass, ``[(image, scale), …]`` as :func:`load_image` returns
    them: each pixel from the finest exposure none of whose channels clipped (below its scale by
    more than a step and a half), the coarsest where all clipped (:func:`merge_exposures`, pairwise)."""
    images = sorted(((np.asarray(im, dtype=np.float32), float(s)) for im, s in images), key=lambda t: -t[1])
    out = images[0][0]
    for im, s in images[1:]:
        out = merge_exposures(out, im, s)
    return out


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
