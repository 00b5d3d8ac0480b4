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

import hashlib
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

# the file helpers live in a module every layer may import; the client's modules use them from here
from ..files import (  # noqa: F401
    FILE_MODE,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    clean_json,
    json_default,
    link_or_copy,
    mkstemp_beside,
    replacing,
    umask,
)

CACHE_FORMAT = 1
MANIFEST = "manifest.json"


# --- hashing ---------------------------------------------------------------------------------

def canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=json_default)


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
            (tmp / MANIFEST).write_text(json.dumps(clean_json(manifest), indent=1, default=json_default) + "\n")
            os.chmod(tmp, 0o777 & ~umask())
            try:
                os.rename(tmp, d)
            except OSError:
                if self.get(kind, key) is None:  # a leftover entry without a valid manifest: replace it
                    shutil.rmtree(d, ignore_errors=True)
                    os.rename(tmp, d)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
        got = self.get(kind, key)
        if got is None:
            raise OSError(f"cache entry {d} could not be stored")
        return got
