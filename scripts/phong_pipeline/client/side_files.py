"""The images a user's .blend names beside it (``//tex/wood.png``), sent to the workers with it.

Workers share no filesystem with the client, and a task opens its copy of the .blend in a scratch
folder, where ``//tex/wood.png`` names nothing. So the client sends, with the .blend's bytes, the
image files it names by a path relative to its own folder that lie inside that folder
(:func:`side_files`: ``core.external.outside`` as the external-paths guard uses it; ``//../``
climbing out is never sent), and the extraction writes them under its copy at the same relative
paths (``stages.extract.write_side_files``). Which paths: every ``//…`` string of the (decompressed) file
ending in an image suffix — a superset of its images' paths (Blender resolves them, exactly,
when it reads the copy); a string that names no file is ignored. Their bytes are part of the
file's cache key (:func:`blend_id`): editing an image re-extracts the scene.

A compressed .blend is read as a stream, a chunk at a time, and only up to ``limit`` bytes once
decompressed (``--max-blend-size``, default :data:`DEFAULT_LIMIT`): a few kilobytes of zstd can
expand to terabytes (a "zstd bomb"), which would take the client's memory or run for hours. A file
beyond it is :class:`BlendTooLarge`, a message naming the file and the option.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import re
from functools import lru_cache
from pathlib import Path

from phong_approx.core import external

SUFFIXES = (".png", ".jpg", ".jpeg", ".tga", ".tif", ".tiff", ".exr", ".hdr", ".bmp", ".webp", ".jp2")
MAX_FILES = 256
MAX_BYTES = 512 << 20  # in all, per .blend: beyond, the rest are not sent (and so "not found")
_REL = re.compile(rb"//([^\x00\r\n]{1,1020}?)\x00")


DEFAULT_LIMIT_GB = 4
DEFAULT_LIMIT = DEFAULT_LIMIT_GB << 30  # bytes, decompressed (module doc)
OPTION = "--max-blend-size"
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
    """Relative path → file of each image the .blend names beside it (module doc). Found once per
    version of the file (the plan's key and the task's input both ask: one decompression).
    :class:`BlendTooLarge` beyond ``limit`` bytes decompressed."""
    blend = Path(blend).resolve()
    try:
        st = blend.stat()
    except OSError:
        return {}
    return dict(_found(str(blend), st.st_size, st.st_mtime_ns, int(limit)))


@lru_cache(maxsize=64)
def _found(path: str, file_size: int, file_mtime_ns: int, limit: int) -> tuple:
    """:func:`side_files` of the file at ``path`` as ((relative path, file), …); its size and mtime
    only key the memo (an edited .blend is read again)."""
    blend = Path(path)
    folder = blend.parent
    found: dict = {}
    try:
        for c in chunks(blend, limit):
            found.update(dict.fromkeys(_REL.findall(c)))
    except (OSError, ValueError, ImportError, EOFError):  # unreadable or corrupt: no side files
        return ()
    except Exception as e:  # zstandard's ZstdError (a corrupt frame) is a plain Exception
        if type(e).__name__ != "ZstdError":
            raise
        return ()
    out: dict[str, Path] = {}
    total = 0
    for m in found:
        rel = external.clean_relative(m.decode("utf-8", "replace"))
        if rel is None or not rel.lower().endswith(SUFFIXES) or rel in out:
            continue
        full = folder / rel
        if not full.is_file() or external.outside(folder, full):
            continue
        size = full.stat().st_size
        if len(out) >= MAX_FILES or total + size > MAX_BYTES:
            break
        out[rel] = full
        total += size
    return tuple(out.items())


def blend_id(blend, hash_file, limit: int = DEFAULT_LIMIT) -> str:
    """The cache's id of a user's file: its bytes and those of the images it names beside it."""
    side = side_files(blend, limit)
    if not side:
        return "file:" + hash_file(blend)
    h = hashlib.sha256(hash_file(blend).encode())
    for rel in sorted(side):
        h.update(b"\x00" + rel.encode() + b"\x00" + hash_file(side[rel]).encode())
    return "file:" + h.hexdigest()


def read(blend, limit: int = DEFAULT_LIMIT) -> dict[str, bytes]:
    """Relative path → bytes of the images the .blend names beside it (what a task receives)."""
    return {rel: p.read_bytes() for rel, p in side_files(blend, limit).items()}

