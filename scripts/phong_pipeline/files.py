"""Writing files so that a reader never sees half of one: atomic writes, strict JSON, links.

Both sides use them: the client for the cache and ``--out``, the stages and the renderers' code for
the files a task writes (an EXR, a memo). A file is written beside its target and renamed over it
(``os.replace``, atomic within one folder), so a run killed half-way leaves the old file or the new
one, never a part. Standard library only, so that any layer may import it.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import threading
from pathlib import Path


def umask() -> int:
    um = os.umask(0)
    os.umask(um)
    return um


# mkstemp makes files 0600; results are for people to read, so they get the usual mode
FILE_MODE = 0o666 & ~umask()


def mkstemp_beside(path: Path, suffix: str = ".tmp") -> tuple[int, str]:
    """A unique temporary file in path's folder (os.replace is atomic only there), mode FILE_MODE."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.fchmod(fd, FILE_MODE)
    return fd, tmp


@contextlib.contextmanager
def replacing(path):
    """``with replacing(path) as tmp:`` write ``tmp`` (a new file beside ``path``, keeping its
    suffix for the writers that go by it); on success it replaces ``path`` in one step, on an
    error it is removed and ``path`` is untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = mkstemp_beside(path, ".tmp" + path.suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_bytes(path, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = mkstemp_beside(path)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def json_default(o):
    if isinstance(o, Path):
        return str(o)
    if hasattr(o, "tolist"):
        return o.tolist()
    if isinstance(o, set | frozenset):
        return sorted(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def clean_json(obj):
    """NaN and ±inf become None, so that the output is strict JSON."""
    if isinstance(obj, float):
        return obj if obj == obj and obj not in (float("inf"), float("-inf")) else None
    if isinstance(obj, dict):
        return {k: clean_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [clean_json(v) for v in obj]
    return obj


def atomic_write_json(path, obj) -> Path:
    text = json.dumps(clean_json(obj), indent=1, default=json_default, allow_nan=False)
    return atomic_write_text(path, text + "\n")


def link_or_copy(src, dst, link: bool = True) -> Path:
    """Place a cached file at a readable path under --out (a hard link when possible and ``link``),
    atomically. ``link=False`` for files a person may run or edit there (a hard link would let
    them change the cache)."""
    src, dst = Path(src), Path(dst)
    try:  # already this very file, or an untouched copy of it (an unchanged re-run): nothing to do
        a, b = os.stat(src), os.stat(dst)
        same = (a.st_ino, a.st_dev) == (b.st_ino, b.st_dev)
        # a copy keeps its source's mtime (copy2): one edited under --out is copied again
        if same if link else (not same and (a.st_size, a.st_mtime_ns) == (b.st_size, b.st_mtime_ns)):
            return dst
    except OSError:
        pass
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        if tmp.exists():
            tmp.unlink()
        try:
            if not link:
                raise OSError("copy wanted")
            os.link(src, tmp)
        except OSError:
            shutil.copy2(src, tmp)
        os.replace(tmp, dst)
    finally:
        if tmp.exists():
            tmp.unlink()
    return dst
