"""A load_post handler: files saved by an older add-on get their Phong Approx groups rebuilt in
place (nodes.GROUP_VERSION / the method digests), so they render with the current definitions, and
their materials' heatmap ramps made the current palette (materials.upgrade_ramps)."""

from __future__ import annotations

import bpy

from . import materials, nodes

classes = ()


@bpy.app.handlers.persistent
def upgrade_groups_on_load(_dummy=None):
    nodes.upgrade_groups()
    materials.upgrade_ramps()


def register():
    if upgrade_groups_on_load not in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.append(upgrade_groups_on_load)


def unregister():
    while upgrade_groups_on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(upgrade_groups_on_load)
