"""Choose Methods, Measured: each material's error in the scene's view, from Cycles renders of a copy.

:func:`measure` saves a copy of the open file (``compare.start_child``, as Compare with POV-Ray:
the open file, its path, dirty flag and undo history stay as they were) and runs
:mod:`advise_measure_job` on it in another process: the camera's view rendered once per method, the
specular term alone, at most :data:`MEASURE_SIZE` pixels on the long side, plus the material-id
render; then ``core.advice_measured.split_errors`` gives each material its pixel count and every
method's largest |method − exact| on its pixels. It waits for the child (a small render: seconds).

:func:`cached` keeps the last measurement for one (file's materials, scene, methods, size), so the
operator's dialog can redraw and its OK apply what the dialog showed without rendering again.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from pathlib import Path

from ..core import advice_measured, models
from . import compare

JOB_SCRIPT = Path(__file__).resolve().with_name("advise_measure_job.py")
MEASURE_SIZE = 160  # the renders' long side, in pixels
CHILD_TIMEOUT_S = 600.0

_last: dict = {}
keep_dir: str | None = None  # a folder the renders are copied into (tests, debugging); None: none kept


def measure_size(scene) -> tuple[int, int]:
    """The scene's frame (resolution × percentage) scaled down to :data:`MEASURE_SIZE` on its long side."""
    w, h = compare.frame_size(scene)
    s = min(1.0, MEASURE_SIZE / max(w, h))
    return max(1, round(w * s)), max(1, round(h * s))


def methods_for(cost: dict, currents) -> list[str]:
    """The methods to render: exact, those with a cost on the target, and the materials' current ones."""
    want = {"exact", *cost, *(m for m in currents if m in models.METHODS)}
    return [m for m in models.METHODS if m in want]


def measure(scene, methods: list[str]) -> dict:
    """{"split": ``split_errors``' result, "warnings", "width", "height"} for ``scene``'s camera view;
    RuntimeError with the reason (no camera, the child's failure)."""
    if scene.camera is None:
        raise RuntimeError(f"scene {scene.name!r} has no camera: Measured renders the camera's view")
    w, h = measure_size(scene)
    tmp = Path(tempfile.mkdtemp(prefix="phong-approx-advise-"))
    try:
        child = compare.start_child(tmp, {"scene": scene.name, "methods": list(methods), "width": w, "height": h},
                                     JOB_SCRIPT)
        try:
            child.wait(timeout=CHILD_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
            raise RuntimeError(f"the renders took longer than {CHILD_TIMEOUT_S:g} s") from None
        answer = tmp / "child.json"
        if not answer.is_file():
            log = (tmp / "child.log").read_text(errors="replace").strip().splitlines()[-8:]
            raise RuntimeError(f"the Blender child process died (status {child.returncode}):\n" + "\n".join(log))
        res = json.loads(answer.read_text())
        if not res.get("ok"):
            raise RuntimeError(res.get("message", "the Blender child process failed"))
        if keep_dir:
            Path(keep_dir).mkdir(parents=True, exist_ok=True)
            for f in [*res["files"].values(), res["ids_file"]]:
                shutil.copy2(tmp / f, Path(keep_dir) / f)
        renders = {m: compare.read_pixels(tmp / f, non_color=True) for m, f in res["files"].items()}
        ids = compare.read_pixels(tmp / res["ids_file"], non_color=True)
        split = advice_measured.split_errors(ids, renders, res["material_ids"])
        return {"split": split, "warnings": list(res.get("warnings", [])), "width": w, "height": h}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def cached(key: tuple, scene, methods: list[str], fresh: bool = False) -> dict:
    """:func:`measure` for ``key``, rendered again when ``fresh`` or when the last one was for another key."""
    if fresh or _last.get("key") != key:
        _last.clear()
        got = measure(scene, methods)
        _last.update(key=key, got=got)
    return _last["got"]


def forget() -> None:
    _last.clear()
