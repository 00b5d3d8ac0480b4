"""The scene's instances, gathered once per distinct mesh (bpy; used by :mod:`.scene_data`).

:func:`gather` walks the render depsgraph's object instances and adds to a
:class:`phong_approx.core.scene_desc.SceneBuilder` each distinct evaluated mesh ONCE (keyed by its
datablock: geometry-nodes, collection and particle instances and linked duplicates share it) and
each instance as (mesh, matrix, object, material binding); a mesh with one user is stored in world
space, as Cycles applies a single user's transform. Long walks report their progress through
:data:`PROGRESS` (the bpy host sets ``PROGRESS["report"]``).
"""

from __future__ import annotations

import numpy as np

from ..core.scene_desc import bake
from ..core.untrusted import display_name

# progress(done: int, what: str): set by a caller that shows long extractions (the bpy host does)
PROGRESS: dict = {"report": None, "every_s": 1.0, "every_n": 10_000}
HONOUR_VISIBLE_CAMERA = True  # False: such objects exported like the others (the tests' positive control)


def _progress_ticker():
    """A function of the number done that calls PROGRESS["report"] every ``every_n`` done, or after
    ``every_s`` seconds when that comes first."""
    import time

    report = PROGRESS.get("report")
    if report is None:
        return lambda done, what: None
    state = {"next": time.monotonic() + PROGRESS["every_s"]}

    def tick(done, what):
        if done and (done % PROGRESS["every_n"] == 0 or ((done & 255) == 0 and time.monotonic() >= state["next"])):
            report(done, what)
            state["next"] = time.monotonic() + PROGRESS["every_s"]
    return tick


FACT_CORNER_NORMALS = "its mesh has corner-domain normals"
FACT_MODIFIER_NO_MATERIAL = "geometry made by its modifiers has no material (Cycles shades it with its own default surface)"
FACT_ADAPTIVE = ("it has adaptive subdivision, turned off for the comparison (both renderers compare the "
                 "Subdivision modifier's mesh at its render levels)")


def adaptive_subdivision(obj) -> bool:
    """Whether ``obj`` asks Cycles for adaptive subdivision: its last Subdivision Surface modifier's
    ``use_adaptive_subdivision`` (Blender 5.0), or the object's Cycles setting (4.x); or asked for it
    before the working copy turned it off (``user_scene.no_adaptive_subdivision``)."""
    from .user_scene import ADAPTIVE_TURNED_OFF

    if getattr(obj, "name", None) in ADAPTIVE_TURNED_OFF:
        return True
    mods = [m for m in getattr(obj, "modifiers", ()) if m.type == "SUBSURF" and m.show_render]
    if mods and getattr(mods[-1], "use_adaptive_subdivision", False):
        return True
    cy = getattr(obj, "cycles", None)
    return bool(mods and cy is not None and getattr(cy, "use_adaptive_subdivision", False))


def note_fact(facts: dict | None, name: str, fact: str) -> None:
    """Add ``fact`` to the object ``name``'s facts (once each); ``facts`` None: nothing recorded."""
    if facts is not None:
        got = facts.setdefault(name, [])
        if fact not in got:
            got.append(fact)


def gather(depsgraph, b, material_slot_index, ids: dict, warnings: list, mesh_arrays,
           compared: dict | None = None, facts: dict | None = None) -> None:
    """Every mesh-like object instance of ``depsgraph`` into the builder ``b`` (module doc).
    ``material_slot_index(material)``: the document's index of a material (None: the default);
    ``ids``: object ids by name (:func:`phong_approx.blender.object_id.object_ids`);
    ``mesh_arrays(mesh, obj)``: a mesh's own arrays (``obj``: whose materials say which UV map)
    (:func:`phong_approx.blender.scene_data.mesh_arrays`);
    ``compared``: what was compared (scene_data's), whose ``left_out`` gains the objects skipped;
    ``facts``: {object name: [fact, …]} gains what the mesh data says of an object that can explain
    a difference between the renderers (corner-domain normals, material-less modifier geometry,
    adaptive subdivision), statements for the comparison's breakdown (``core.breakdown``).
    An object not visible to camera rays (``visible_camera`` off, or in a collection that is
    *Indirect Only* in the view layer; :data:`HONOUR_VISIBLE_CAMERA`) is left out, as Cycles shows it nowhere (no other ray reaches it in the render contract: 0 bounces,
    lights computed without shadows), said in a warning and ``left_out``."""
    from . import object_id
    from .visible import CURVE_TYPES, MESH_TYPES, indirect_only_objects

    # a curve or text object's mesh also comes as a MESH instance of its geometry set: keep one
    realized: dict = {}
    for inst in depsgraph.object_instances:
        if inst.is_instance and inst.parent is not None and inst.object.type == "MESH" \
                and inst.parent.type in CURVE_TYPES:
            realized.setdefault(inst.parent.original.name, set()).add(len(inst.object.data.polygons))
    # instances stay instances: each distinct evaluated mesh is read once (keyed by its datablock),
    # each instance is (mesh, matrix, source object, material binding)
    local: dict = {}  # mesh key → its arrays in its own space, or None (nothing to draw)
    local_corner: dict = {}  # mesh key → its normals domain is CORNER
    binding_of: dict = {}
    bare: dict = {}  # original object name → [object, instances without a material, with one]
    no_material: set = set()  # objects whose made geometry has no material (a fact of theirs)
    unseen: set = set()
    foreign: set = set()  # objects whose geometry nodes make what the export cannot draw (said once)
    indirect = indirect_only_objects(depsgraph.view_layer)
    inst_key, inst_matrix, inst_source, inst_binding = [], [], [], []
    tick = _progress_ticker()
    for n_seen, inst in enumerate(depsgraph.object_instances):
        tick(n_seen, "instances read")
        obj = inst.object
        if obj.type not in MESH_TYPES:
            if obj.type in {"CURVES", "POINTCLOUD", "VOLUME", "GREASEPENCIL"} and obj.original.name not in foreign:
                # geometry nodes made it inside another object (objects of these types are left out
                # of both renderers before: unexported.leave_out): Cycles renders it, POV-Ray cannot
                foreign.add(obj.original.name)
                warnings.append(f"object {display_name(obj.original.name)} makes a {obj.type} (geometry nodes), which "
                                "POV-Ray cannot draw: not exported; Cycles renders it, so the renders differ there")
                if compared is not None:
                    compared["left_out"].append({"name": obj.original.name, "why": f"its {obj.type} (not exported)"})
            continue
        owner = inst.parent if inst.is_instance and inst.parent is not None else obj
        why = None if not HONOUR_VISIBLE_CAMERA else "not visible to camera rays" \
            if not getattr(obj, "visible_camera", True) else "in an Indirect Only collection" \
            if owner.original.name in indirect else None
        if why is not None:
            if obj.original.name not in unseen:
                unseen.add(obj.original.name)
                warnings.append(f"object {display_name(obj.original.name)} is {why}: left out (Cycles does not "
                                "show it to the camera either)")
                if compared is not None:
                    compared["left_out"].append({"name": obj.original.name, "why": why})
            continue
        if not inst.show_self:  # a particle emitter with "Render Emitter" off: only its particles show
            continue
        data_ptr = obj.data.as_pointer() if obj.data is not None else 0
        curve_self = obj.type in CURVE_TYPES and not inst.is_instance
        key = ("mesh", data_ptr) if obj.type == "MESH" and data_ptr else ("object", obj.as_pointer(), data_ptr)
        corner = local_corner.get(key)
        if key not in local or curve_self:
            mesh = obj.to_mesh()
            try:
                corner = local_corner[key] = mesh is not None and mesh.normals_domain == "CORNER"
                drop = mesh is None or len(mesh.polygons) == 0 or \
                    (curve_self and len(mesh.polygons) in realized.get(obj.original.name, ()))
                local[key] = None if drop else mesh_arrays(mesh, obj)
                if local[key] is not None and local[key]["zero_normals"] and len(local[key]["faces"]):
                    warnings.append(f"object {display_name(obj.name)}: {local[key]['zero_normals']} triangle(s) with "
                                    "a zero-length normal, shaded as Cycles shades them (the other corners' normals, "
                                    "or flat)")
            finally:
                obj.to_mesh_clear()
        if local[key] is None or len(local[key]["faces"]) == 0:
            continue
        counts = bare.setdefault(obj.original.name, [obj.original, 0, 0])
        counts[2 if any(s.material is not None for s in obj.material_slots) else 1] += 1
        if corner:
            note_fact(facts, obj.name, FACT_CORNER_NORMALS)
        if adaptive_subdivision(obj.original):
            note_fact(facts, obj.name, FACT_ADAPTIVE)
        bkey = (obj.as_pointer(), obj.original.as_pointer(), data_ptr)
        if bkey not in binding_of:
            made = inst.is_instance and obj.data is not None and obj.data.original != obj.original.data
            if made and not any(s.material for s in obj.material_slots) and obj.original.name not in no_material:
                no_material.add(obj.original.name)  # geometry its modifiers made, with no material
                note_fact(facts, obj.name, FACT_MODIFIER_NO_MATERIAL)
            slots = [s.material for s in obj.material_slots] or [None]
            binding_of[bkey] = b.binding(material_slot_index(m) for m in slots)
        inst_key.append(key)
        inst_matrix.append(np.array(inst.matrix_world, dtype=np.float64))
        inst_source.append(b.source(obj.name, ids.get(obj.original.name_full, object_id.OBJECT_ID_MAX)))
        inst_binding.append(binding_of[bkey])
    warnings.extend(made_geometry_warnings(bare.values()))
    users: dict = {}
    for k in inst_key:
        users[k] = users.get(k, 0) + 1
    mesh_index: dict = {}
    matrices = np.asarray(inst_matrix, dtype=np.float64).reshape(-1, 4, 4)
    for i, k in enumerate(inst_key):
        if k in mesh_index:
            continue
        arr, mirrored = local[k], False
        if users[k] == 1:  # a single-user mesh in world space, as Cycles applies its transform
            mirrored = bool(np.linalg.det(matrices[i][:3, :3]) < 0)
            arr, matrices[i] = bake(arr, matrices[i]), np.eye(4)
        mesh_index[k] = b.add_mesh(f"{len(mesh_index)}", arr["vertices"], arr["normals"], arr["faces"],
                                   arr["normal_indices"], arr["material_index"], arr["smooth"], mirrored,
                                   arr.get("uvs"))
    b.add_instances([mesh_index[k] for k in inst_key], matrices, inst_source, inst_binding)


def made_geometry_warnings(counts) -> list[str]:
    """What geometry that geometry nodes build without a material becomes (``counts``: (original object,
    instances with faces and no material, with one)). Cycles would shade it with its default surface;
    where none of the object's geometry has a material, the Blender stage gives it the default
    material in an object-linked slot (``render_contract``), so both renderers compare it with the default
    finish (said when the object has a material the geometry does not get); where some has one, the
    renders differ there."""
    out = []
    for ob, n_bare, n_clad in counts:
        if not n_bare or not any(m.type == "NODES" and m.show_render for m in ob.modifiers):
            continue
        if n_clad:
            out.append(f"object {display_name(ob.name)}: part of the geometry its modifiers make has no material: "
                       "Cycles shades that part with its own default surface, which the comparison cannot "
                       "reproduce, so the renders differ there (give it a material: a Set Material node)")
        elif any(s.material is not None for s in ob.material_slots):
            out.append(f"object {display_name(ob.name)}: the geometry its modifiers make has no material (its "
                       "slots' material does not reach it, so Cycles would shade it with its default surface): "
                       "compared with the default Principled BSDF's finish in both renderers (give it a material: "
                       "a Set Material node)")
    return out
