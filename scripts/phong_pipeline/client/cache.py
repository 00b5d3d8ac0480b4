"""Content-addressed cache of every render and comparison.

A result lives in ``<root>/<kind>/<key[:2]>/<key>/``; ``key`` is the SHA-256 of a canonical JSON of
everything that can change the result: the content hash of its input files (the .blend, the
extracted scene data), the method's *definition* (its ops, constants and output — not its name),
the render settings and resolution, the renderer's version, and the source code of the stage
that made it. So an unchanged batch renders nothing, a changed method re-renders only that
method, and a new Blender or POV-Ray re-renders its own side only.

A result is valid only if its ``manifest.json`` exists: it is written last, atomically (temp
file in the same folder, then ``os.replace``), so a run killed half-way leaves no half result
that could be taken as finished; the next run redoes exactly the entries without a manifest.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import threading
import time
from pathlib import Path

CACHE_FORMAT = 1
MANIFEST = "manifest.json"


# --- atomic writes ---------------------------------------------------------------------------

def _umask() -> int:
    um = os.umask(0)
    os.umask(um)
    return um


# mkstemp makes files 0600; results are for people to read, so they get the usual mode
FILE_MODE = 0o666 & ~_umask()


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


def _json_default(o):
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
    text = json.dumps(clean_json(obj), indent=1, default=_json_default, allow_nan=False)
    return atomic_write_text(path, text + "\n")


# --- hashing ---------------------------------------------------------------------------------

def canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_json_default)


def hash_obj(obj) -> str:
    return hashlib.sha256(canonical(obj).encode("utf-8")).hexdigest()


_FILE_HASHES: dict = {}


def hash_file(path) -> str:
    """SHA-256 of a file's bytes (memoised on path, size and mtime for the run)."""
    path = Path(path)
    st = path.stat()
    memo = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if memo not in _FILE_HASHES:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        _FILE_HASHES[memo] = h.hexdigest()
    return _FILE_HASHES[memo]


def hash_tree(root) -> str:
    """Hash of a folder: every file's relative name and content, in sorted order (hidden files skipped)."""
    root = Path(root)
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        parts = p.relative_to(root).parts
        # hidden files and Python's byte-code caches are not content (they come and go with imports)
        if p.is_file() and not any(x.startswith(".") or x == "__pycache__" for x in parts) and p.suffix != ".pyc":
            h.update(str(p.relative_to(root)).encode() + b"\0" + hash_file(p).encode() + b"\n")
    return h.hexdigest()


def method_fingerprint(method) -> str:
    """Hash of what a method computes: its ops (names, op kinds, constants), output and parameters.

    The id, title and documentation are left out on purpose: renaming or re-documenting a
    method must not re-render it, changing one coefficient must.
    """
    ops = [[o.out, o.op, [a if isinstance(a, str) else repr(float(a)) for a in o.args]] for o in method.ops]
    return hash_obj({"ops": ops, "output": method.output, "params": method.params})


def code_version(*modules) -> str:
    """Hash of the source of the given modules (module objects or dotted names), or of files/folders."""
    import importlib

    h = hashlib.sha256()
    for m in modules:
        if isinstance(m, str | Path) and Path(m).exists():
            p = Path(m)
            h.update(hash_tree(p).encode() if p.is_dir() else hash_file(p).encode())
            continue
        mod = importlib.import_module(m) if isinstance(m, str) else m
        src = getattr(mod, "__file__", None)
        if src is None:
            continue
        src = Path(src)
        if src.name == "__init__.py":  # a package: all of it
            h.update(hash_tree(src.parent).encode())
        else:
            h.update(hash_file(src).encode())
    return h.hexdigest()


def make_key(kind: str, **inputs) -> str:
    return hash_obj({"kind": kind, "format": CACHE_FORMAT, **inputs})


# --- the store -------------------------------------------------------------------------------

class Store:
    """Entries ``<root>/<kind>/<key[:2]>/<key>/`` made valid by their manifest."""

    def __init__(self, root):
        self.root = Path(root)

    def path(self, kind: str, key: str) -> Path:
        return self.root / kind / key[:2] / key

    def get(self, kind: str, key: str) -> dict | None:
        """The manifest of a finished entry whose files are all there, else None."""
        d = self.path(kind, key)
        try:
            manifest = json.loads((d / MANIFEST).read_text())
        except (OSError, ValueError):
            return None
        for name, size in manifest.get("files", {}).items():
            try:
                if (d / name).stat().st_size != size:
                    return None
            except OSError:
                return None
        manifest["dir"] = str(d)
        return manifest

    def put(self, kind: str, key: str, files: dict, meta: dict | None = None) -> dict:
        """Store a finished entry from bytes (``files``: name → bytes) in one atomic step.

        The files and the manifest are written into a private folder beside the entry, which is
        then renamed into place: a reader sees the whole entry or none, a full disk leaves no
        partial entry (the private folder is removed), and two runs storing the same entry at
        once both succeed (the second finds the first's entry, equal by construction, and keeps it).
        """
        d = self.path(kind, key)
        got = self.get(kind, key)
        if got is not None:
            return got
        d.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{key[:16]}.", suffix=".tmp", dir=d.parent))
        try:
            for name, data in files.items():
                (tmp / name).parent.mkdir(parents=True, exist_ok=True)
                with open(tmp / name, "wb") as f:
                    f.write(data)
                os.chmod(tmp / name, FILE_MODE)
            manifest = {"kind": kind, "key": key, "files": {n: len(b) for n, b in files.items()},
                        "created": time.time(), **(meta or {})}
            (tmp / MANIFEST).write_text(json.dumps(clean_json(manifest), indent=1, default=_json_default) + "\n")
            os.chmod(tmp, 0o777 & ~_umask())
            try:
                os.rename(tmp, d)
            except OSError:
                if self.get(kind, key) is None:  # a leftover of an interrupted begin(): replace it
                    shutil.rmtree(d, ignore_errors=True)
                    os.rename(tmp, d)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        got = self.get(kind, key)
        if got is None:
            raise OSError(f"cache entry {d} could not be stored")
        return got

    def begin(self, kind: str, key: str) -> Path:
        """A clean folder for a new entry: leftovers of an interrupted attempt are removed."""
        d = self.path(kind, key)
        if d.exists():
            shutil.rmtree(d)
        d.mkdir(parents=True)
        return d

    def commit(self, kind: str, key: str, files, meta: dict | None = None) -> dict:
        """Mark an entry finished: writes the manifest last, listing ``files`` (names in its folder)."""
        d = self.path(kind, key)
        sizes = {}
        for name in files:
            p = d / name
            if not p.is_file():
                raise FileNotFoundError(f"cache entry {kind}/{key[:12]}: expected output {name} is missing")
            sizes[name] = p.stat().st_size
        manifest = {"kind": kind, "key": key, "files": sizes, "created": time.time(), **(meta or {})}
        atomic_write_json(d / MANIFEST, manifest)
        manifest["dir"] = str(d)
        return manifest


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
