"""Phong Approx: the Phong model with cheap approximations of its specular term, as node groups.

Outside Blender this package is importable as ``phong_approx`` (its ``core`` needs no bpy);
inside Blender it is the extension ``bl_ext.<repo>.phong_approx``.
"""


def register():
    from . import blender

    blender.register()


def unregister():
    from . import blender

    blender.unregister()
