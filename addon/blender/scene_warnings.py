"""What the comparison leaves out of a user's file, said to the user (bpy; called by the extraction).

* :func:`material_warnings` — a Diffuse, Glossy or Mix of both is mapped (``legacy_shaders``: what
  was mapped); another material without a Principled BSDF (Emission, Glass…) gets the default
  Principled BSDF's finish; a Principled input fed by a texture or node gives its socket's own value;
* :func:`library_warnings` — a linked library whose file is missing;
* :func:`held_objects`, :func:`holdout_warnings` — the view layer's holdouts (compared as ordinary
  objects: the Blender stage clears them in its working copy);
* :func:`font_warnings` — a text object whose font file is missing is drawn (by Blender, so in
  both renderers) with Blender's built-in font.
"""

from __future__ import annotations

import os

from ..core.untrusted import display_name
from .visible import flagged_collection_objects


def material_warnings(mat, source: str, base_color_done: bool = False) -> list[str]:
    """What the mapping of ``mat`` leaves out, for the user: no Principled BSDF (Emission, Diffuse,
    Glass… → the default Principled's finish), inputs fed by textures or nodes (their socket's own
    value is used; ``base_color_done``: its Base Color texture was compared or is missing, said elsewhere)."""
    from . import legacy_shaders, materials

    if mat is None or source == "phong_approx":
        return []
    if source in legacy_shaders.NOTES:
        return [f"material {mat.name!r}: {legacy_shaders.NOTES[source]}"]
    if source == "default":
        return [f"material {mat.name!r} has no Principled BSDF: the default Principled BSDF's finish is used "
                "(pigment 0.8 grey, phong_size 7.5)"]
    node = materials.find_principled(mat)
    linked = [n for n in ("Base Color", "Roughness") if node is not None and node.inputs[n].is_linked
              and not (n == "Base Color" and base_color_done)]
    if linked:
        return [f"material {mat.name!r}: {' and '.join(linked)} come{'s' if len(linked) == 1 else ''} from "
                "a texture or node: the socket's own value is used"]
    return []


def missing_libraries() -> list[str]:
    """The paths (as the file names them) of the linked libraries whose file is not there; one
    dropped as outside the file's folder (``external_paths``) by its path before."""
    import bpy

    from . import external_paths

    blocked = external_paths.BLOCKED
    out = []
    for lib in bpy.data.libraries:
        if not os.path.exists(bpy.path.abspath(lib.filepath, library=lib.library)):
            out.append(blocked.get(("libraries", lib.name), lib.filepath))
    return out


def library_warnings() -> list[str]:
    """Linked libraries whose file is missing: what they would bring is not in the file's scene."""
    return [f"library {display_name(path)}: file not found, its linked data is missing from the scene "
            "(in both renderers)" for path in missing_libraries()]


def held_objects(scene, view_layer) -> set:
    """Names of the holdouts of ``view_layer``: objects that are one (``is_holdout``) and those in a
    collection that is one in the view layer (a child collection inherits it), as Cycles takes them."""
    held = flagged_collection_objects(view_layer, "holdout")
    held.update(o.name for o in scene.objects if getattr(o, "is_holdout", False))
    return held


def holdout_warnings(held) -> list[str]:
    """Holdouts (:func:`held_objects`): Cycles would render a hole there (black in the opaque film, its
    AOVs still those of the object); the comparison renders them as ordinary objects in both renderers
    (``render_contract.clear_holdouts``), so their shading is compared."""
    return [f"object {display_name(n)} is a holdout: compared as an ordinary object in both renderers "
            "(your render shows a hole there)" for n in sorted(held)]


def font_warnings(scene) -> list[str]:
    """Text objects whose font file is missing: Blender draws them with its built-in font (both
    renderers get that geometry, so nothing differs, but the user sees other letters than designed)."""
    import bpy

    out = []
    for ob in scene.objects:
        if ob.type != "FONT":
            continue
        for f in {ob.data.font, ob.data.font_bold, ob.data.font_italic, ob.data.font_bold_italic} - {None}:
            if f.filepath != "<builtin>" and f.packed_file is None and not os.path.exists(bpy.path.abspath(f.filepath)):
                out.append(f"text {ob.name!r}: font file {f.filepath!r} is missing; Blender's built-in font "
                           "is used instead (the same in both renderers)")
    return out
