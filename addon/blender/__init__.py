"""Blender layer of Phong Approx (bpy at the edge; logic in phong_approx.core)."""


def register():
    pass


def unregister():
    pass
