"""The report viewer's pixel values: each EXR the report shows, as a small script beside the page.

The readout under the cursor shows the floats the comparison measured (linear RGB of the POV-Ray
reference and of each Blender render; the heatmap's value is max over RGB of |Blender − POV-Ray|,
computed in the page from those two; the FLIP map's value to 1/255, from its palette PNG), not the
8-bit previews. A page opened from disk may not read
files (file:// fetches are blocked, and images drawn on a canvas taint it), but it may load scripts:
``report/px/<hash>.js`` calls ``PA_PX({"key", "w", "h", "c", "s", "z"})`` with the float32 pixels, top row
first, by byte plane (``"s": 4``, :func:`shuffled`; the page puts them back), zlib-compressed
(``DecompressionStream("deflate")`` in the page) and base64-encoded. The page
loads a scene's files the first time the cursor enters it.

A scene's id passes (:class:`IdPlanes`) are one more such script, ``key`` ``<slug>/ids``: three
channels per pixel, POV-Ray's object id, Cycles' object id and Cycles' material id (0: background;
−1: that pass is missing), exact in float32, with ``"names"``: ``{"objects": {id: name},
"materials": {id: name}}`` of the ids it shows; the readout names the object under the cursor in
both renderers from it.

An unchanged re-run writes nothing: each file is remade only when its EXR's content (SHA-256)
changed (hashing is a few milliseconds per EXR; decoding and compressing one is ten times that).
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from phong_approx.core import child_proc

from ..compare import metrics
from . import cache

INDEX = "index.json"


def _stamp(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def read_values(path: Path) -> np.ndarray:
    """(H, W, C) float32: an EXR's RGB; a palette PNG's entry index / 255 (C = 1: the FLIP maps, written
    by ``metrics.write_colour_map``, hold FLIP's value to 1/255 so)."""
    if path.suffix.lower() == ".png":
        from PIL import Image

        try:
            with Image.open(path) as im:
                if im.mode != "P":
                    raise OSError(f"{path} is not a palette PNG")
                return (np.asarray(im, dtype=np.float32) / 255.0)[:, :, None]
        except (ValueError, Image.UnidentifiedImageError) as e:
            raise OSError(f"cannot read {path}: {e}") from None
    return metrics.rgb(metrics.read_image(path)).astype(np.float32)


def shuffled(rgb: np.ndarray) -> bytes:
    """The little-endian float32 values' bytes by byte plane (every value's first byte, then every
    second…): deflate finds the planes of signs and exponents alike and takes a third less time
    and two thirds the bytes."""
    b = np.ascontiguousarray(rgb, dtype="<f4").view(np.uint8).reshape(-1, 4)
    return np.ascontiguousarray(b.T).tobytes()


def script_text(key: str, rgb: np.ndarray, level: int = 1, **extra) -> str:
    """The script for one image (H, W, C) float32 (``"s": 4``: its bytes :func:`shuffled`); ``extra``
    goes into its object as it is (the id planes' ``names``)."""
    h, w, c = rgb.shape
    z = base64.b64encode(zlib.compress(shuffled(rgb), level)).decode("ascii")
    return "PA_PX(" + json.dumps({"key": key, "w": w, "h": h, "c": c, "s": 4, "z": z, **extra}) + ");\n"


NO_ID = -1.0  # an id plane's value where that renderer's id pass is missing


class IdPlanes:
    """One scene's id passes as published under ``renders/<slug>/ids`` (``stages.plumbing.Extract.publish``):
    POV-Ray's ``id.png`` (with its sidecar ``id.json``), Cycles' ``objid.exr`` and ``matid.exr``
    and ``names.json`` (``{"objects": {id: name}, "materials": {id: name}}``); any may be missing."""

    FILES = ("id.png", "id.json", "objid.exr", "matid.exr", "names.json")

    def __init__(self, folder):
        self.folder = Path(folder)

    def __str__(self) -> str:
        return str(self.folder)

    def stamp(self) -> str:
        h = hashlib.sha256()
        for name in self.FILES:
            f = self.folder / name
            h.update(name.encode() + b"\0" + (f.read_bytes() if f.is_file() else b"-") + b"\0")
        return h.hexdigest()

    def planes(self) -> tuple[np.ndarray, dict]:
        """(H, W, 3) float32 (module doc) and the names of the ids it shows."""
        from phong_approx.core import coverage

        from ..workers import povray

        got = []
        for name, read, scale in (("id.png", povray.load_image, coverage.ID_SCALE),
                                  ("objid.exr", metrics.read_image, 1.0), ("matid.exr", metrics.read_image, 1.0)):
            f = self.folder / name
            try:
                got.append(coverage.decode_ids(read(f), scale) if f.is_file() else None)
            except (OSError, ValueError):  # unreadable, or anti-aliased (no id per pixel): that plane is missing
                got.append(None)
        shapes = {g.shape for g in got if g is not None}
        if len(shapes) != 1:
            raise OSError(f"{self.folder}: no id pass" if not shapes else f"{self.folder}: id passes of different sizes")
        shape = shapes.pop()
        out = np.stack([np.full(shape, NO_ID, np.float32) if g is None else g.astype(np.float32) for g in got], axis=2)
        try:
            table = json.loads((self.folder / "names.json").read_text())
        except (OSError, ValueError):
            table = {}
        seen = {"objects": {str(int(v)) for v in np.unique(out[:, :, :2]) if v > 0},
                "materials": {str(int(v)) for v in np.unique(out[:, :, 2]) if v > 0}}
        names = {kind: {k: v for k, v in (table.get(kind) or {}).items() if k in seen[kind]}
                 for kind in ("objects", "materials")}
        return out, names

    def script(self, key: str) -> str:
        planes, names = self.planes()
        return script_text(key, planes, names=names, level=9)


def _made(key: str, path: str) -> tuple[str, str]:
    return _stamp(Path(path)), script_text(key, read_values(Path(path)))


class Prefetch:
    """Scripts made while a run's tasks go on, by a process of their own at the lowest CPU priority
    (``nice`` 19: only on CPU time nothing else of the run wants, and never holding the client's
    GIL, which a thread did, slowing the run down): :meth:`add` each image as its result reaches
    the cache; :func:`write_pixel_scripts` takes a made one whose file has the same content (its
    stamp) and makes the others itself (the scripts are most of a report's time)."""

    def __init__(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        child_proc.guard_imports()  # its process is started with -c: no working folder on sys.path
        self._pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=os.nice, initargs=(19,))
        self._made: dict = {}

    def add(self, key: str, path) -> None:
        self._made[key] = self._pool.submit(_made, key, str(path))

    def waiting(self) -> int:
        """How many scripts are offered and not taken yet."""
        return len(self._made)

    def made(self) -> int:
        """How many of those are made."""
        return sum(1 for f in self._made.values() if f.done())

    def take(self, key: str, stamp: str) -> str | None:
        """The script made for ``key`` if its file's stamp was ``stamp`` and it is made, else None
        (one not made yet is made by the caller)."""
        fut = self._made.pop(key, None)
        if fut is None or not fut.done() or fut.cancelled() or fut.exception() is not None:
            return None
        got, text = fut.result()
        return text if got == stamp else None

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


def write_pixel_scripts(rep: Path, sources: dict[str, Path], made: Prefetch | None = None) -> dict[str, str]:
    """``sources``: key → EXR (or FLIP map, :func:`read_values`; or a scene's :class:`IdPlanes`). Writes ``rep/px/*.js`` (reusing unchanged ones, removing stale ones);
    returns key → the script's path relative to ``rep``. A file that cannot be read is left out (the
    readout then says so) with a warning on stderr: the report is still written. ``made``: scripts
    made beforehand (:class:`Prefetch`)."""
    import sys

    px = Path(rep) / "px"
    px.mkdir(parents=True, exist_ok=True)
    try:
        old = json.loads((px / INDEX).read_text())
    except (OSError, ValueError):
        old = {}
    index, out = {}, {}

    def one(key, src):
        ids = isinstance(src, IdPlanes)
        src = src if ids else Path(src)
        name = cache.hash_obj(key)[:20] + ".js"
        stamp = src.stamp() if ids else _stamp(src)
        prev = old.get(key)
        if not (prev and prev["stamp"] == stamp and prev["file"] == name and (px / name).is_file()):
            text = made.take(key, stamp) if made is not None and not ids else None
            if text is None:
                text = src.script(key) if ids else script_text(key, read_values(src))
            cache.atomic_write_text(px / name, text)
        return name, stamp

    # reading and compressing release the GIL: ~18 ms per 320×180 EXR, most of a first report's time
    with ThreadPoolExecutor(max_workers=max(1, min(4, os.cpu_count() or 1))) as pool:
        done = {key: pool.submit(one, key, src) for key, src in sources.items()}
    for key, fut in done.items():
        try:
            name, stamp = fut.result()
        except OSError as e:
            print(f"report: warning: no pixel readout for {sources[key]}: {e}", file=sys.stderr)
            continue
        index[key] = {"stamp": stamp, "file": name}
        out[key] = f"px/{name}"
    keep = {v["file"] for v in index.values()} | {INDEX}
    for f in px.iterdir():
        if f.name not in keep:
            os.unlink(f)
    cache.atomic_write_json(px / INDEX, index)
    return out
