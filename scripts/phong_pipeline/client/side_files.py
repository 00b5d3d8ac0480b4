"""The images and linked libraries a user's .blend names beside it (``//tex/wood.png``,
``//lib.blend``), sent to the workers with it.

Workers share no filesystem with the client, and a task opens its copy of the .blend in a scratch
folder, where ``//tex/wood.png`` names nothing. So the client sends, with the .blend's bytes, the
image files and ``.blend`` libraries it names by a path relative to its own folder that lie inside
that folder (:func:`side_files`: ``core.external.outside`` as the external-paths guard uses it;
``//../`` climbing out is never sent: outside the folder a reference is read only with
``--allow-external-paths``, from where it is), and the extraction and the Blender stage write them
under their copy at the same relative paths (``stages.extract.write_side_files``). Which paths:
every ``//…`` string of the (decompressed) file ending in an image suffix or ``.blend`` — a
superset of its images' and libraries' paths (Blender resolves them, exactly, when it reads the
copy); a string that names no file is ignored. A library sent is read the same way for its own
side files (its ``//`` is its own folder, which Blender follows for a library's data), to
:data:`MAX_DEPTH` levels, each file once. Their bytes are part of the file's cache key
(:func:`blend_id`): editing an image or a library re-extracts the scene.

A compressed .blend is read as a stream, a chunk at a time, and only up to ``limit`` bytes once
decompressed (``--max-blend-size``, default :data:`DEFAULT_LIMIT`): a few kilobytes of zstd can
expand to terabytes (a "zstd bomb"), which would take the client's memory or run for hours. A file
beyond it is :class:`BlendTooLarge`, a message naming the file and the option.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import os
import posixpath
import re
from functools import lru_cache
from pathlib import Path

from phong_approx.core import external

from .. import limits

SUFFIXES = (".png", ".jpg", ".jpeg", ".tga", ".tif", ".tiff", ".exr", ".hdr", ".bmp", ".webp", ".jp2")
LIBRARY_SUFFIX = ".blend"
CONTROL_ENV = "PHONG_APPROX_CONTROL_IMAGES_ONLY"  # = 1: libraries are not sent (the positive control: as before)
MAX_DEPTH = 4  # a library's library's … library: levels read for side files below the user's file
MAX_FILES = 256
MAX_BYTES = 512 << 20  # in all, per .blend: beyond, the rest are not sent (and so "not found")
_REL = re.compile(rb"//([^\x00\r\n]{1,1020}?)\x00")


DEFAULT_LIMIT = limits.LIMITS["max_blend_bytes"].code_default  # bytes, decompressed (module doc)
OPTION = limits.option("max_blend_bytes")
CHUNK = 8 << 20
OVERLAP = 1024  # longer than any match of _REL (2 + 1020 + 1 bytes): none is cut between chunks


class BlendTooLarge(Exception):
    """A compressed .blend that decompresses to more than the limit (module doc)."""


def _stream(data: bytes):
    """A binary stream of the .blend's decompressed bytes (gzip: Blender ≤ 2.9; zstd: 3.0 on)."""
    if data[:2] == b"\x1f\x8b":
        return gzip.GzipFile(fileobj=io.BytesIO(data))
    if data[:4] == b"\x28\xb5\x2f\xfd":
        import zstandard

        return zstandard.ZstdDecompressor().stream_reader(data)
    return io.BytesIO(data)


def chunks(path, limit: int = DEFAULT_LIMIT):
    """The .blend's decompressed bytes in overlapping chunks (:data:`OVERLAP`); :class:`BlendTooLarge`
    once more than ``limit`` bytes came out of a compressed file."""
    data = Path(path).read_bytes()
    compressed = data[:2] == b"\x1f\x8b" or data[:4] == b"\x28\xb5\x2f\xfd"
    total, tail = 0, b""
    with _stream(data) as f:
        while True:
            chunk = f.read(CHUNK)
            if not chunk:
                return
            total += len(chunk)
            if compressed and total > limit:
                raise BlendTooLarge(
                    f"{path}: this compressed .blend decompresses to more than {limit / 2**30:g} GiB (at "
                    f"{len(data):,} bytes compressed); not read. A file that expands this much is likely "
                    f"hostile; {OPTION} GB raises the limit (now {limit / 2**30:g})")
            yield tail + chunk
            tail = (tail + chunk)[-OVERLAP:]


def side_files(blend, limit: int = DEFAULT_LIMIT) -> dict[str, Path]:
    """Relative path → file of each image and library the .blend names beside it (module doc). Found once per
    version of the file (the plan's key and the task's input both ask: one decompression).
    :class:`BlendTooLarge` beyond ``limit`` bytes decompressed."""
    blend = Path(blend).resolve()
    try:
        st = blend.stat()
    except OSError:
        return {}
    return dict(_found(str(blend), st.st_size, st.st_mtime_ns, int(limit), os.environ.get(CONTROL_ENV) != "1"))


@lru_cache(maxsize=64)
def _found(path: str, file_size: int, file_mtime_ns: int, limit: int, libraries: bool = True) -> tuple:
    """:func:`side_files` of the file at ``path`` as ((relative path, file), …); its size and mtime
    only key the memo (an edited .blend is read again). Breadth first: the user's file's own
    references, then those of each library found, relative to that library's folder."""
    top = Path(path).parent
    out: dict[str, Path] = {}
    total = 0
    todo = [(Path(path), "", 0)]  # (a .blend, its folder as the copy names it, its level)
    read_first = Path(path).resolve()
    read = {read_first}
    while todo:
        blend, prefix, depth = todo.pop(0)
        for m in _references(blend, limit):
            # where the copy's // finds it: relative to the user's file's folder (a library in a
            # subfolder may climb back up, ``//../tex/a.png``, but not out of that folder)
            key = external.clean_relative(posixpath.join(prefix, m.decode("utf-8", "replace").replace("\\", "/")))
            if key is None or key in out:
                continue
            low = key.lower()
            is_library = low.endswith(LIBRARY_SUFFIX)
            if not ((is_library and libraries) or low.endswith(SUFFIXES)):
                continue
            full = top / key
            if not full.is_file() or external.outside(top, full) or full.resolve() == read_first:
                continue
            size = full.stat().st_size
            if len(out) >= MAX_FILES or total + size > MAX_BYTES:
                return tuple(out.items())
            out[key] = full
            total += size
            if is_library and depth < MAX_DEPTH and full.resolve() not in read:
                read.add(full.resolve())
                todo.append((full, posixpath.dirname(key), depth + 1))
    return tuple(out.items())


def _references(blend: Path, limit: int) -> list[bytes]:
    """Every ``//…`` string of ``blend`` (decompressed), once each, in order; none when it is
    unreadable or corrupt; :class:`BlendTooLarge` beyond ``limit``."""
    found: dict = {}
    try:
        for c in chunks(blend, limit):
            found.update(dict.fromkeys(_REL.findall(c)))
    except (OSError, ValueError, ImportError, EOFError):  # unreadable or corrupt: no side files
        return []
    except Exception as e:  # zstandard's ZstdError (a corrupt frame) is a plain Exception
        if type(e).__name__ != "ZstdError":
            raise
        return []
    return list(found)


def blend_id(blend, hash_file, limit: int = DEFAULT_LIMIT) -> str:
    """The cache's id of a user's file: its bytes and those of the images and libraries it names beside it."""
    side = side_files(blend, limit)
    if not side:
        return "file:" + hash_file(blend)
    h = hashlib.sha256(hash_file(blend).encode())
    for rel in sorted(side):
        h.update(b"\x00" + rel.encode() + b"\x00" + hash_file(side[rel]).encode())
    return "file:" + h.hexdigest()


def read(blend, limit: int = DEFAULT_LIMIT) -> dict[str, bytes]:
    """Relative path → bytes of the images and libraries the .blend names beside it (what a task receives)."""
    return {rel: p.read_bytes() for rel, p in side_files(blend, limit).items()}

