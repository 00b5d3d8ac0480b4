"""Readers and writers of outside files inside the open file: turned off before its first evaluation.

Besides datablocks with a file path (:mod:`external_paths`), a .blend can make Blender read or write
files by settings that act while the file is evaluated, which ``open_mainfile`` already does once:
geometry-nodes Import nodes (OBJ, PLY, STL, CSV, VDB, Text) read their ``Path``; IES texture nodes
(in materials, worlds and lights' node trees) and OSL Script nodes in external mode read their
file when Cycles renders; Mesh Cache and Ocean modifiers read their cache file; point caches
(cloth, soft body, particles, dynamic paint, rigid body) read an external folder and, with the disk
cache on, write ``blendcache_*`` folders beside the file; geometry-node bakes on disk read their
folder. :func:`arm` ``(blend_path)`` installs :func:`on_load` as a ``load_post`` handler, which
Blender runs after reading the file and before evaluating it; :func:`disarm` removes it and returns
its warnings, one per reader naming it. Unless ``PHONG_APPROX_ALLOW_EXTERNAL_PATHS=1``
(``--allow-external-paths``): a reader whose path lies outside the file's folder (an absolute path
elsewhere, ``//../``, or a plain relative path, which Blender takes from the working directory) or
whose path is computed by the node tree (a linked ``Path`` socket: not known before it is read)
loses its path; a disk cache is kept in memory instead, wherever it would go (beside a working copy
is outside the job too); an outside disk bake is pointed at a folder in the file's folder that does not exist, and packed.
"""

from __future__ import annotations

import os
from pathlib import Path

import bpy

from ..core import external
from ..core.untrusted import display_name

IMPORT_NODES = {"GeometryNodeImportOBJ": "Import OBJ", "GeometryNodeImportPLY": "Import PLY",
                "GeometryNodeImportSTL": "Import STL", "GeometryNodeImportCSV": "Import CSV",
                "GeometryNodeImportVDB": "Import VDB", "GeometryNodeImportText": "Import Text"}
FILE_NODES = {"ShaderNodeTexIES": "IES Texture", "ShaderNodeScript": "OSL Script"}  # mode EXTERNAL, filepath
MODIFIER_FILES = {"MESH_CACHE": "Mesh Cache", "OCEAN": "Ocean"}  # modifier type → reader (filepath)
TREE_OWNERS = ("materials", "lights", "worlds", "textures", "linestyles", "scenes")  # embedded node trees
SKIPPED_MODIFIERS = ("FLUID",)  # simulations: turned off as a whole before the first evaluation elsewhere
NO_BAKE = "//.phong-approx-blocked-bake"  # a bake folder in the file's own folder, which does not exist
ADVICE = "not read (--allow-external-paths reads it)"

_state: dict = {"folder": None, "warnings": []}


def _path(path: str) -> str:
    return display_name(path, limit=400)  # paths are long; cut, the file's name would go


def resolve(path: str) -> str:
    """The file Blender opens for ``path``: ``//`` relative to the open file, a plain relative path
    relative to the working directory."""
    full = bpy.path.abspath(path)
    return full if os.path.isabs(full) else os.path.join(os.getcwd(), full)


def is_outside(folder, path: str) -> bool:
    return external.outside(folder, resolve(path))


def node_trees():
    """(owner label, tree) of every node tree of the open file: groups and embedded trees."""
    for tree in bpy.data.node_groups:
        yield f"node group {display_name(tree.name)}", tree
    for kind in TREE_OWNERS:
        for block in getattr(bpy.data, kind, []):
            tree = getattr(block, "node_tree", None)
            if tree is not None:
                yield f"{kind[:-1]} {display_name(block.name)}", tree


def _guard_nodes(folder, warn) -> None:
    for owner, tree in node_trees():
        for node in tree.nodes:
            where = f"node {display_name(node.name)} of {owner}"
            if node.bl_idname in IMPORT_NODES:
                sock = node.inputs.get("Path")
                if sock is None:
                    continue
                if sock.is_linked:
                    for link in list(sock.links):
                        tree.links.remove(link)
                    sock.default_value = ""
                    warn(f"{IMPORT_NODES[node.bl_idname]} {where} reads a path computed by the node tree, "
                         f"which cannot be checked before it is read: {ADVICE}")
                elif sock.default_value and is_outside(folder, sock.default_value):
                    warn(f"{IMPORT_NODES[node.bl_idname]} {where} refers to {_path(sock.default_value)}, "
                         f"outside the file's folder: {ADVICE}")
                    sock.default_value = ""
            elif node.bl_idname in FILE_NODES and node.mode == "EXTERNAL" and node.filepath \
                    and is_outside(folder, node.filepath):
                warn(f"{FILE_NODES[node.bl_idname]} {where} refers to {_path(node.filepath)}, "
                     f"outside the file's folder: {ADVICE}")
                node.filepath = ""


def point_caches():
    """(label, point cache) of every point cache of the open file (each of a cache's list)."""
    for ob in bpy.data.objects:
        caches = []
        for md in ob.modifiers:
            if md.type in SKIPPED_MODIFIERS:
                continue
            if getattr(md, "point_cache", None) is not None:
                caches.append((f"modifier {display_name(md.name)}", md.point_cache))
            canvas = getattr(md, "canvas_settings", None)
            for surface in getattr(canvas, "canvas_surfaces", []) if canvas else []:
                caches.append((f"dynamic paint surface {display_name(surface.name)}", surface.point_cache))
        for ps in ob.particle_systems:
            caches.append((f"particle system {display_name(ps.name)}", ps.point_cache))
        for label, pc in caches:
            for c in pc.point_caches:
                yield f"object {display_name(ob.name)}'s {label}", c
    for sc in bpy.data.scenes:
        rbw = sc.rigidbody_world
        if rbw is not None and rbw.point_cache is not None:
            for c in rbw.point_cache.point_caches:
                yield f"scene {display_name(sc.name)}'s rigid body world", c


def _guard_caches(folder, warn) -> None:
    for label, c in point_caches():
        if c.use_external:
            warn(f"point cache of {label} reads the external folder {_path(c.filepath)}: {ADVICE}")
            c.use_external = False
            c.use_disk_cache = False
        elif c.use_disk_cache:
            warn(f"point cache of {label} writes to disk beside the file: kept in memory instead "
                 "(--allow-external-paths writes it)")
            c.use_disk_cache = False
    for ob in bpy.data.objects:
        for md in ob.modifiers:
            what = f"object {display_name(ob.name)}'s"
            if md.type in MODIFIER_FILES and md.filepath and is_outside(folder, md.filepath):
                warn(f"{MODIFIER_FILES[md.type]} modifier {display_name(md.name)} of {what[:-2]} refers to "
                     f"{_path(md.filepath)}, outside the file's folder: {ADVICE}")
                md.filepath = ""
            if md.type != "NODES":
                continue
            for bake in getattr(md, "bakes", []):  # Blender 4.1 on
                target = md.bake_target if bake.bake_target == "INHERIT" else bake.bake_target
                directory = bake.directory if bake.use_custom_path else md.bake_directory
                if target == "DISK" and directory and is_outside(folder, directory):
                    warn(f"geometry-nodes bake {bake.bake_id} of {what} modifier {display_name(md.name)} is on disk "
                         f"in {_path(directory)}, outside the file's folder: {ADVICE}")
                    bake.bake_target = "PACKED"  # not enough alone: the folder's bake is read all the same
                    if bake.use_custom_path:
                        bake.directory = NO_BAKE
                    else:
                        md.bake_directory = NO_BAKE


@bpy.app.handlers.persistent
def on_load(*_args) -> None:
    """The load_post handler (module doc): guards the file just read, before it is evaluated."""
    folder = _state["folder"]
    if folder is None or external.allowed():
        return
    warn = _state["warnings"].append
    _guard_nodes(folder, lambda m: warn(f"external file: {m}"))
    _guard_caches(folder, lambda m: warn(f"external file: {m}"))


def arm(blend_path) -> None:
    """Guard the next file opened (``blend_path``) from its ``load_post`` on."""
    _state["folder"], _state["warnings"] = Path(blend_path).resolve().parent, []
    if on_load not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.insert(0, on_load)


def disarm() -> list[str]:
    """Remove the handler; the warnings of the file it guarded."""
    while on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(on_load)
    _state["folder"] = None
    return list(_state["warnings"])
