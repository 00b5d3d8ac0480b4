"""The pipeline's Cycles render contract, in the extension: settings and materials of a render.

Shared by the comparison pipeline (``phong_pipeline.workers.blender``) and the extension's Compare
with POV-Ray, so both render the same pixels from the same file: :func:`open_and_prepare` then
:func:`apply_render_settings`.

:func:`prepare_scene` ``(method_id, warnings)``: user materials that are not Phong Approx materials
are replaced by Phong Approx ones built with ``materials.build_material`` from
:func:`phong_approx.blender.scene_data.params_for_material` (Principled BSDF mapping; empty slots and
material-less objects get the default Principled's), over the scene's lights of the types of ``core.lights`` (others:
warning, skipped); Phong Approx materials driven by other lights are rebuilt over the scene's lights;
then ``materials.set_method`` on all of them. It changes the open file: callers run it on a copy.

:func:`clear_holdouts`: holdouts become ordinary objects in the working copy (they are compared as such;
Cycles would black out only the Combined pass there).

:func:`apply_render_settings` ``(scene, width, height, antialias=False, output=None)``: Cycles CPU,
1 sample, no denoising, no adaptive sampling, filter width 0.01 px (samples at pixel centres, like
POV-Ray without anti-aliasing), view transform Standard, look None, exposure 0, gamma 1, film
opaque, black world, 0 bounces, no clamping, no motion blur / depth of field / compositor /
sequencer / Freestyle, lights invisible to the camera; view-layer AOVs "specular" (COLOR) and "x" (VALUE);
multilayer 32-bit EXR to ``output``. ``antialias=True`` (for viewing only): 64 samples, 1.5 px filter.
"""

from __future__ import annotations

from ..core import lights
from ..core.untrusted import display_name
from .visible import MESH_TYPES

AA_SAMPLES = 64


BLACK_WORLD = "Phong Approx black"
OWN_PREFIX = "Phong Approx"  # every node group and world the pipeline builds is named so
ASIDE_SUFFIX = " (from the file)"


def rename_aside_own_names() -> list[str]:
    """Rename every node group and world of the open file that holds one of the pipeline's names
    (``Phong Approx…``) to ``<name> (from the file)``, and return the old names.

    The pipeline finds its groups and world by name (and a digest the file could copy), so a file
    shipping its own under those names (a highlight scaled inside "Phong Approx Specular: exact", a
    lit "Phong Approx black") would be rendered with them and falsify its own numbers. Renamed
    aside, they keep their users (a user's own material still points at them) and the pipeline
    builds its own. Call it right after opening a file, before any material is built."""
    import bpy

    moved = []
    for coll in (bpy.data.node_groups, bpy.data.worlds):
        for block in list(coll):
            if block.name.startswith(OWN_PREFIX) and block.library is None:
                moved.append(block.name)
                block.name = block.name + ASIDE_SUFFIX
    return moved


def _black_world():
    import bpy

    w = bpy.data.worlds.get(BLACK_WORLD) or bpy.data.worlds.new(BLACK_WORLD)
    w.color = (0.0, 0.0, 0.0)
    if w.node_tree is not None:  # worlds with nodes render their Background node
        for n in w.node_tree.nodes:
            if n.type == "BACKGROUND":
                n.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
                n.inputs["Strength"].default_value = 0.0
    return w


def _ensure_aov(view_layer, name, kind):
    aov = next((a for a in view_layer.aovs if a.name == name), None)
    if aov is None:
        aov = view_layer.aovs.add()
        aov.name = name
    aov.type = kind


def apply_render_settings(scene, width, height, antialias=False, output=None, aovs=None):
    """The contract's render settings on ``scene`` (module doc); ``aovs``: the view layer's AOVs as
    (name, "COLOR" | "VALUE"), default the single-method render's "specular" and "x"."""
    import bpy

    r = scene.render
    r.engine = "CYCLES"
    cy = scene.cycles
    cy.device = "CPU"
    cy.samples = AA_SAMPLES if antialias else 1
    cy.use_adaptive_sampling = False
    cy.use_denoising = False
    cy.seed = 0
    cy.use_animated_seed = False
    for attr in ("max_bounces", "diffuse_bounces", "glossy_bounces", "transmission_bounces",
                 "volume_bounces", "transparent_max_bounces"):
        setattr(cy, attr, 0)
    cy.sample_clamp_direct = 0.0
    cy.sample_clamp_indirect = 0.0
    cy.filter_width = 1.5 if antialias else 0.01
    r.film_transparent = False
    r.use_freestyle = False  # strokes are not part of the comparison (and POV-Ray has none)
    r.use_motion_blur = False
    r.use_border = False
    r.use_compositing = False
    r.use_sequencer = False
    r.resolution_x, r.resolution_y, r.resolution_percentage = int(width), int(height), 100
    r.use_single_layer = True
    vs = scene.view_settings
    vs.view_transform = "Standard"
    vs.look = "None"
    vs.exposure = 0.0
    vs.gamma = 1.0
    vs.use_curve_mapping = False
    scene.world = _black_world()
    if scene.camera is not None and scene.camera.type == "CAMERA":
        scene.camera.data.dof.use_dof = False
    for ob in scene.objects:
        if ob.type == "LIGHT":
            ob.visible_camera = False
    vl = bpy.context.view_layer
    for name, kind in aovs or (("specular", "COLOR"), ("x", "VALUE")):
        _ensure_aov(vl, name, kind)
    if output is not None:
        ims = r.image_settings
        if hasattr(ims, "media_type"):  # Blender 5.0: choose the media type before the format
            ims.media_type = "MULTI_LAYER_IMAGE"
        ims.file_format = "OPEN_EXR_MULTILAYER"
        ims.color_depth = "32"
        ims.exr_codec = "ZIP"
        r.use_file_extension = False
        r.filepath = str(output)


def _rendered_objects(scene) -> list:
    """scene.objects and the originals of every instance the depsgraph makes (instanced collections,
    particles, geometry nodes): extraction walks those instances, so Cycles must see them converted."""
    import bpy

    out = {ob.as_pointer(): ob for ob in scene.objects}
    for inst in bpy.context.evaluated_depsgraph_get().object_instances:
        ob = inst.object.original
        if inst.is_instance and ob.as_pointer() not in out:
            out[ob.as_pointer()] = ob
    return list(out.values())


CONVERT_NODE_MATERIALS = True  # False: slot materials only, not those a node tree sets (the tests' positive control)
REACH_MADE_GEOMETRY = True  # False: geometry made by modifiers without a material left so (positive control)


def bare_objects(depsgraph, originals=None) -> dict:
    """{original object pointer: (object, bare, clad)} over the mesh-like instances of ``depsgraph``
    (the objects themselves and what their modifiers instance) of the ``originals`` (pointers; None:
    all): ``bare`` counts instances with faces whose slots give no material, ``clad`` the others."""
    out: dict = {}
    for inst in depsgraph.object_instances:
        ob = inst.object
        if ob.type not in MESH_TYPES or ob.data is None or not inst.show_self \
                or (ob.type == "MESH" and len(ob.data.polygons) == 0):  # instances only: nothing of its own
            continue
        key = ob.original.as_pointer()
        if originals is not None and key not in originals:
            continue
        rec = out.setdefault(key, [ob.original, 0, 0])
        rec[2 if any(sl.material is not None for sl in ob.material_slots) else 1] += 1
    return {k: tuple(v) for k, v in out.items()}


def _reach_made_geometry(objects, convert, warnings: list) -> None:
    """Geometry that an object's geometry nodes build without a material (Curve to Mesh, no Set
    Material; realized or instanced) has no material slots of its own, so the data-linked slot
    holding the converted material does not reach it and Cycles shades it with its default surface
    (no AOVs: object id 0). The extraction reads the evaluated slots (none: the default material).
    When none of the object's geometry has a material, the default's converted material goes into
    an object-linked slot, which reaches whatever its modifiers make. Where some of its geometry has
    one and some not, or the slot cannot be set (read-only), the extraction's warning says so."""
    import bpy

    candidates = {ob.as_pointer(): ob for ob in objects if ob.type in MESH_TYPES and ob.data is not None
                  and any(m.type == "NODES" and m.show_render for m in ob.modifiers)}
    if not candidates:
        return
    for ob in candidates.values():  # evaluate as the render does (the viewport flags may differ)
        for m in ob.modifiers:
            if m.show_viewport != m.show_render and ob.library is None:
                m.show_viewport = m.show_render
    for ob, bare, clad in bare_objects(bpy.context.evaluated_depsgraph_get(), set(candidates)).values():
        if not bare or clad:
            continue
        try:
            if len(ob.material_slots) == 0:
                ob.data.materials.append(None)
            slot = ob.material_slots[0]
            slot.link = "OBJECT"
            slot.material = convert(None)
        except (AttributeError, RuntimeError, TypeError):
            warnings.append(f"object {display_name(ob.name)}: the geometry its modifiers make has no material and "
                            "the comparison's cannot be set on it (read-only data): Cycles renders it with its "
                            "default surface, so the renders differ there")


def _convert_materials(warnings: list, make) -> list:
    """Replace what the scene renders by ``make(material, lights)`` (``material`` None for an empty
    slot or a material-less object; ``lights`` the scene's supported light objects); returns the
    materials now in use. Each source material is converted once (keyed by its name). Materials
    that geometry nodes set (a Set Material node's, any material input of a geometry node tree) are
    replaced there too (:data:`CONVERT_NODE_MATERIALS`): instanced geometry carries them."""
    import bpy

    from . import object_id, scene_data

    lights = scene_data.supported_lights(bpy.context.scene, warnings)
    converted: dict = {}
    made: dict = {}  # pointer → a material this conversion produced

    def convert(mat):
        # objects sharing a mesh share its DATA slots: the second one already shows the converted
        # material, which must stay (converting it again gave the default Principled's finish)
        if mat is not None and mat.as_pointer() in made:
            return mat
        key = None if mat is None else mat.name
        if key not in converted:
            converted[key] = make(mat, lights)
            made[converted[key].as_pointer()] = converted[key]
            converted[key][object_id.SOURCE_KEY] = key or ""  # the material-id pass's name ("": the default)
        return converted[key]

    objects = _rendered_objects(bpy.context.scene)
    for ob in objects:
        if ob.type not in MESH_TYPES or ob.data is None:
            continue
        if len(ob.material_slots) == 0:
            ob.data.materials.append(convert(None))
            continue
        for slot in ob.material_slots:
            new = convert(slot.material)
            if slot.material is not new:
                slot.material = new
    if REACH_MADE_GEOMETRY:
        _reach_made_geometry(objects, convert, warnings)
    # materials that geometry nodes set (Set Material, a material input): converted there too
    for tree in bpy.data.node_groups if CONVERT_NODE_MATERIALS else ():
        if tree.bl_idname != "GeometryNodeTree" or tree.library is not None:
            continue
        for node in tree.nodes:
            for sock in node.inputs:
                if sock.bl_idname == "NodeSocketMaterial" and sock.default_value is not None:
                    new = convert(sock.default_value)
                    if sock.default_value is not new:
                        sock.default_value = new
    return list({m.name: m for m in converted.values()}.values())


def _same_lights(mat, lights) -> list | None:
    """A Phong Approx material's own light order when it is driven by exactly ``lights``, else None."""
    from . import materials

    own = list({o.name: o for o in materials.material_lights(mat) if o is not None}.values())  # sub-lights: once
    return own if sorted(o.name for o in own) == sorted(o.name for o in lights) else None


def rgb_exr_output(scene, path) -> None:
    """Write the render to ``path`` as one plain RGB float32 EXR (no layers: what a viewer or
    ``idiff`` reads), instead of the contract's multilayer file."""
    ims = scene.render.image_settings
    if hasattr(ims, "media_type"):  # Blender 5.0: the media type before the format
        ims.media_type = "IMAGE"
    ims.file_format = "OPEN_EXR"
    ims.color_mode = "RGB"
    ims.color_depth = "32"
    scene.render.use_file_extension = False
    scene.render.filepath = str(path)


def prepare_scene(method_id: str, warnings: list, area_grid: int = lights.DEFAULT_AREA_GRID,
                  textures: dict | None = None) -> list:
    """Phong Approx materials with ``method_id`` on everything the scene renders (module doc);
    ``textures``: material name → {"path", "uv_map"} of its converted Base Color image (the extraction's)."""
    from . import materials, scene_data

    def make(mat, lights):
        def build(name, params):
            p = {k: params[k] for k in ("pigment", "ambient", "diffuse", "phong", "phong_size")}
            return materials.build_material(name, method_id, light_objects=lights, warn=warnings.append,
                                            area_grid=area_grid, texture=(textures or {}).get(getattr(mat, "name", None)),
                                            **p)

        if materials.is_phong_material(mat):
            return mat if _same_lights(mat, lights) is not None else build(mat.name, materials.material_params(mat))
        params, _src = scene_data.params_for_material(mat)
        return build("PA:" + ("<default>" if mat is None else mat.name), params)

    used = _convert_materials(warnings, make)
    for mat in used:
        materials.set_method(mat, method_id)
    return used


def prepare_comparison(method_ids: list, warnings: list, area_grid: int = lights.DEFAULT_AREA_GRID,
                       textures: dict | None = None, light_range=None) -> list:
    """Comparison materials (:mod:`comparison`) for ``method_ids`` on everything the
    scene renders, from the same parameters and in the same light order as :func:`prepare_scene`
    uses, so each method's pixels are those of its single-method render. ``light_range`` (a, b):
    their sub-lights a … b−1 only (one batch of a render summed over batches)."""
    import bpy

    from . import comparison, materials, scene_data

    def fresh(base):  # never rebuild a user's material that happens to have our name
        name, k = base, 0
        while name in bpy.data.materials:
            k += 1
            name = f"{base}.{k:03d}"
        return name

    def make(mat, lights):
        order = lights
        if materials.is_phong_material(mat):
            params = materials.material_params(mat)
            order = _same_lights(mat, lights) or lights
        else:
            params, _src = scene_data.params_for_material(mat)
        p = {k: params[k] for k in ("pigment", "ambient", "diffuse", "phong", "phong_size")}
        name = fresh("PA compare:" + ("<default>" if mat is None else mat.name))
        tex = None if mat is None or materials.is_phong_material(mat) else (textures or {}).get(mat.name)
        return comparison.build_comparison_material(name, method_ids, light_objects=order, warn=warnings.append,
                                                    area_grid=area_grid, texture=tex, light_range=light_range, **p)

    return _convert_materials(warnings, make)


def make_local() -> int:
    """Make linked and library-override data local in the working copy (collections, objects, their
    data and materials), so the conversion may set their material slots (linked slots are read-only).
    Collections first, a parent before its children: an object (or collection) made local while a
    linked collection still holds it stays linked there and gets a local copy beside it, so the
    instanced one would stay read-only. Returns how many datablocks were made local. The user's
    file is never touched."""
    import bpy

    def linked(idb):
        return idb.library is not None or idb.override_library is not None

    done = 0

    def local(idb):
        nonlocal done
        try:
            idb.make_local()
            done += 1
        except RuntimeError:
            pass  # left as it is: the conversion names it if it then fails

    todo = [c for c in bpy.data.collections if linked(c)]
    while todo:
        held = {ch.name_full for c in todo for ch in c.children}
        top = [c for c in todo if c.name_full not in held] or todo
        for c in top:
            local(c)
        todo = [c for c in todo if c not in top]
    for coll in (bpy.data.objects, bpy.data.meshes, bpy.data.curves, bpy.data.metaballs, bpy.data.materials):
        for idb in list(coll):
            if linked(idb):
                local(idb)
    return done


def clear_holdouts() -> int:
    """Holdouts made ordinary objects in the working copy: every object's ``is_holdout`` and every layer
    collection's ``holdout`` of the view layer rendered. Cycles leaves a holdout's AOVs (the comparison
    material's passes, the object ids) as the object's own but blacks out its Combined pass, so one
    method's render and the comparison material's would disagree there; cleared, both show the object,
    as POV-Ray does (``scene_warnings.holdout_warnings`` names each). Returns how many were cleared."""
    import bpy

    done = 0
    for ob in bpy.data.objects:
        if getattr(ob, "is_holdout", False) and ob.library is None:
            ob.is_holdout = False
            done += 1

    def walk(lc):
        nonlocal done
        if lc.holdout:
            lc.holdout = False
            done += 1
        for child in lc.children:
            walk(child)

    walk(bpy.context.view_layer.layer_collection)
    return done


def open_and_prepare(blend, method_id, auto_camera: bool = True, aspect: float | None = None,
                     scene: str | None = None, area_grid: int = lights.DEFAULT_AREA_GRID,
                     textures: dict | None = None, light_range=None):
    """Open ``blend`` (no UI, no scripts), frame it like the extraction (:func:`auto_frame.prepare_file`,
    same arguments; ``scene`` and ``area_grid`` as given to ``scene_data.extract``), convert its materials (:func:`prepare_scene` for one method id, or
    :func:`prepare_comparison` for a list of them; ``textures``: theirs; ``light_range``: a batch of
    their sub-lights) and add the object-ID pass; returns
    (scene, warnings, materials). What the pipeline's Blender stage and Compare with POV-Ray both render."""
    import bpy

    from . import auto_frame, colour_bake, object_id, scene_data, unexported, user_scene

    external = scene_data.open_blend(blend)
    rename_aside_own_names()  # the file's copies of our groups and world are never used
    try:  # the same scene, view layer, automatic camera/light as the extraction (same file, same arguments)
        warnings = user_scene.choose_view(scene) + user_scene.no_adaptive_subdivision()
        unexported.leave_out()  # what the export cannot draw, out of Cycles' render too (same as the extraction)
        warnings += [*auto_frame.prepare_file(auto_camera, aspect), *external]
    except scene_data.SceneDataError as e:
        raise type(e)(f"{blend}: {e}") from None
    make_local()
    clear_holdouts()
    colour_bake.ensure_uvs(textures)  # the UV map a bake made in the extraction's copy, made here too
    scene = bpy.context.scene
    if isinstance(method_id, list | tuple):
        mats = prepare_comparison(list(method_id), warnings, area_grid, textures, light_range)
    else:
        mats = prepare_scene(method_id, warnings, area_grid, textures)
    object_id.add_pass(mats, bpy.context.view_layer)
    return scene, warnings, mats
