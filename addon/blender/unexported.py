"""What Cycles renders that the export cannot draw, left out of Blender's render too (bpy).

POV-Ray gets meshes only. Point clouds (Cycles draws spheres), hair curves objects, volumes, and
hair particle systems rendered as paths (strands) would show in Cycles alone: coverage and
shading then differ where the export has nothing. :func:`leave_out` (both stages call it right
after the view is chosen, in the working copy) hides those objects from the render and sets such
particle systems to render nothing (their emitter shows or not as the file says), and returns
(name, why) per thing left out: the extraction names each in a warning and in
``compared["left_out"]``. :data:`LEAVE_OUT` False (the tests' positive control) leaves them as
they are.
"""

from __future__ import annotations

from ..core.untrusted import display_name

LEAVE_OUT = True  # False: left to Cycles, as before (the positive control)
OBJECT_KINDS = {"POINTCLOUD": "a point cloud", "CURVES": "a hair curves object", "VOLUME": "a volume"}


def leave_out(view_layer=None) -> list[tuple[str, str]]:
    """Hide what the export cannot draw from the render of the open file (module doc); (name, why) each."""
    import bpy

    from .visible import render_visible_objects

    if not LEAVE_OUT:
        return []
    vl = view_layer if view_layer is not None else bpy.context.view_layer
    visible = render_visible_objects(vl)
    out = []
    for ob in bpy.context.scene.objects:
        if ob.name not in visible or ob.library is not None:
            continue
        if ob.type in OBJECT_KINDS:
            ob.hide_render = True
            out.append((ob.name, OBJECT_KINDS[ob.type]))
            continue
        for mod in ob.modifiers:
            if mod.type != "PARTICLE_SYSTEM" or not mod.show_render:
                continue
            ps = mod.particle_system.settings
            if ps.type == "HAIR" and ps.render_type == "PATH" and ps.library is None:
                ps.render_type = "NONE"  # the strands; the emitter as the file says (show_instancer_for_render)
                out.append((f"{ob.name}: {mod.particle_system.name}", "hair strands (a particle system)"))
    return out


def warnings(items) -> list[str]:
    """One warning per thing :func:`leave_out` left out."""
    return [f"{display_name(name)}: {why}, which POV-Ray cannot draw: left out of both renderers (your render "
            "shows it)" for name, why in items]
