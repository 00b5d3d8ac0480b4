"""What a render of the open file sees: its mesh-like objects, the objects it includes, its lights.

A leaf (bpy only, lazily): the gather (:mod:`.scene_data`), the automatic camera and light
(:mod:`.auto_frame`) and the object ids (:mod:`.object_id`) all need it, and scene_data needs those two.
"""

from __future__ import annotations

from ..core import lights

MESH_TYPES = {"MESH", "CURVE", "SURFACE", "FONT", "META"}
CURVE_TYPES = {"CURVE", "SURFACE", "FONT"}  # their geometry set may also yield their mesh as an instance


def render_visible_objects(view_layer) -> set:
    """Names of the objects a render of ``view_layer`` includes: not ``hide_render`` and in at least
    one collection reached through layer collections that are neither excluded nor ``hide_render``.

    Files from Blender 2.7x keep their hidden scene layers as collections hidden for render; the
    objects there (lights too) are not rendered, and their ``matrix_world`` is never evaluated.
    """
    out: set = set()

    def walk(lc):
        if lc.exclude or lc.collection.hide_render:
            return
        out.update(o.name for o in lc.collection.objects if not o.hide_render)
        for child in lc.children:
            walk(child)

    walk(view_layer.layer_collection)
    return out


def flagged_collection_objects(view_layer, flag: str) -> set:
    """Names of the objects in a collection whose layer collection has ``flag`` set in ``view_layer``
    (``indirect_only``, ``holdout``; a child collection inherits it, as Cycles takes it)."""
    out: set = set()

    def walk(lc, inherited):
        on = inherited or getattr(lc, flag)
        if on:
            out.update(o.name for o in lc.collection.all_objects)
        for child in lc.children:
            walk(child, on)

    walk(view_layer.layer_collection, False)
    return out


def indirect_only_objects(view_layer) -> set:
    """Names of the objects in a collection that is *Indirect Only* in ``view_layer``: Cycles does
    not show them to camera rays, only to bounces."""
    return flagged_collection_objects(view_layer, "indirect_only")


def supported_lights(scene, warnings: list | None = None, view_layer=None) -> list:
    """Light objects of ``scene`` that the comparison uses (the types of ``core.lights``), visible for render
    (:func:`render_visible_objects` of ``view_layer``, default the context's: the one rendered)."""
    import bpy

    vl = view_layer if view_layer is not None else bpy.context.view_layer
    visible = render_visible_objects(vl)
    out = []
    for obj in scene.objects:
        if obj.type != "LIGHT" or obj.name not in visible:
            continue
        if lights.get(obj.data.type) is not None:
            out.append(obj)
        elif warnings is not None:
            warnings.append(lights.unsupported_warning(obj.name, obj.data.type))
    return out


def nothing_to_render(scene, view_layer, where: str = ""):
    """The :class:`~phong_approx.core.scene_desc.NothingToRender` for a scene whose render shows no
    geometry: its message says what the scene holds instead (by object type, those visible for render)."""
    from ..core.scene_desc import SKIPPED, NothingToRender
    from ..core.untrusted import display_name

    visible = render_visible_objects(view_layer)
    kinds: dict = {}
    for ob in scene.objects:
        if ob.name in visible:
            kinds[ob.type.lower()] = kinds.get(ob.type.lower(), 0) + 1
    held = ", ".join(f"{n} {k}{'s' if n > 1 else ''}" for k, n in sorted(kinds.items())) or "no objects"
    return NothingToRender(f"{where}{SKIPPED}: scene {display_name(scene.name)} shows no mesh, curve, surface, "
                           f"text or metaball object to render (visible for render: {held})")
