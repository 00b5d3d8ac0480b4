"""References of the open file to files outside its folder: dropped (a warning each) unless allowed.

:func:`guard` ``(blend_path)`` runs right after the file is opened (``scene_data.open_blend``). For
every image, font, volume, cache file, sound, movie clip and linked library whose file is not
packed into the .blend and lies outside the .blend's folder (an absolute path elsewhere, or a
``//../`` path that climbs out: :func:`phong_approx.core.external.outside`), unless
``PHONG_APPROX_ALLOW_EXTERNAL_PATHS=1`` (``--allow-external-paths``): images, volumes, caches,
sounds and clips lose their path (Blender reads them only when used, so they are never read),
text objects get Blender's built-in font, and a linked library is pointed at nothing and reloaded,
so its data is dropped (Blender itself reads linked libraries while it opens the file: their data
never reaches a render or the scene data). Returns the warnings, one per reference, naming it.
"""

from __future__ import annotations

from pathlib import Path

from ..core import external
from ..core.untrusted import display_name

COLLECTIONS = ("images", "fonts", "volumes", "cache_files", "sounds", "movieclips", "libraries")
BLOCKED: dict = {}  # (kind, name) → the path a datablock had before guard() dropped it (for messages)


def references(folder) -> list[tuple[str, object, str]]:
    """(kind, datablock, path) of every unpacked reference of the open file outside ``folder``."""
    import bpy

    out = []
    for kind in COLLECTIONS:
        for block in getattr(bpy.data, kind, []):
            path = getattr(block, "filepath", "") or ""
            if not path or path == "<builtin>" or getattr(block, "packed_file", None) is not None:
                continue
            if getattr(block, "packed_files", None):  # images: packed per view/tile
                continue
            full = bpy.path.abspath(path, library=getattr(block, "library", None))
            if external.outside(folder, full):
                out.append((kind, block, path))
    return out


def guard(blend_path) -> list[str]:
    """Drop the open file's references outside its folder (module doc); the warnings."""
    import bpy

    if external.allowed():
        return []
    folder = Path(blend_path).resolve().parent
    warnings = []
    BLOCKED.clear()
    for kind, block, path in references(folder):
        what = kind[:-1].replace("_", " ")
        warnings.append(f"external file: {what} {display_name(block.name)} refers to {display_name(path)}, "
                        "outside the file's folder: not read (--allow-external-paths reads it)")
        if kind == "libraries":
            BLOCKED[(kind, block.name)] = path
            block.filepath = str(folder / ".phong-approx-blocked-library.blend")
            try:
                block.reload()
            except RuntimeError:
                pass
        elif kind == "fonts":
            builtin = bpy.data.fonts.load("<builtin>", check_existing=True)
            for curve in bpy.data.curves:
                for attr in ("font", "font_bold", "font_italic", "font_bold_italic"):
                    if getattr(curve, attr, None) == block:
                        setattr(curve, attr, builtin)
        else:
            BLOCKED[(kind, block.name)] = path
            block.filepath = ""
    return warnings
