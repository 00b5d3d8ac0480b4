"""Opening a user's .blend in the process' bpy: without its UI or embedded scripts, with its simulations
and its readers of outside files made inert before the first evaluation, and Blender's console output
kept apart from the pipeline's."""

from __future__ import annotations

import os
from pathlib import Path

from ..core.scene_desc import SceneDataError

# --- Blender's console chatter -----------------------------------------------------------------

class blender_quiet:
    """Send what Blender prints on stdout (file reads, saves, render progress) to a temp file.

    Blender writes from C straight to file descriptor 1, which would interleave with the pipeline's
    own output; the text is kept in ``.text`` after the block (errors still raise with their message).
    """

    def __enter__(self):
        import sys
        import tempfile

        self.text = ""
        sys.stdout.flush()
        self._tmp = tempfile.TemporaryFile(mode="w+b")
        self._saved = os.dup(1)
        os.dup2(self._tmp.fileno(), 1)
        return self

    def __exit__(self, *exc):
        import sys

        sys.stdout.flush()
        os.dup2(self._saved, 1)
        os.close(self._saved)
        self._tmp.seek(0)
        self.text = self._tmp.read().decode(errors="replace")
        self._tmp.close()
        return False


# --- opening files ---------------------------------------------------------------------------

def open_blend(blend_path) -> list[str]:
    """Open ``blend_path`` in the process' bpy without its UI and without running embedded scripts,
    its physics simulations made inert (``simulations.guard``: fluid domains left out) and its readers
    and writers of outside files turned off (``external_readers``) before its first evaluation; its
    references to files outside its folder are dropped unless allowed (``external_paths.guard``),
    the warnings returned."""
    import bpy

    p = Path(blend_path)
    if not p.is_file():
        raise SceneDataError(f"{p}: no such .blend file")
    with open(p, "rb") as f:
        head = f.read(12)
    # plain .blend files start with BLENDER; compressed ones with gzip/zstd magic
    if not (head.startswith(b"BLENDER") or head[:2] == b"\x1f\x8b" or head[:4] == b"\x28\xb5\x2f\xfd"):
        raise SceneDataError(f"{p}: not a .blend file (bad header)")
    bpy.context.preferences.filepaths.use_scripts_auto_execute = False
    from . import external_paths, external_readers, simulations

    external_readers.arm(p)  # before the first evaluation, which open_mainfile runs
    try:  # its simulations inert before the read's first evaluation too (simulations.guard)
        with blender_quiet(), simulations.guard():
            bpy.ops.wm.open_mainfile(filepath=str(p.resolve()), load_ui=False, use_scripts=False)
    except RuntimeError as e:
        raise SceneDataError(f"{p}: Blender cannot read it: {str(e).strip()}") from None
    finally:
        readers = external_readers.disarm()
    return readers + external_paths.guard(p)
