"""Blender layer of Phong Approx (bpy at the edge; the math is in phong_approx.core.models).

Modules: ``nodes`` (node groups from the models core), ``materials`` (light-linked materials,
previews), ``mapping`` (bpy-free Principled/light mappings), ``operators``, ``props``, ``ui``,
``prefs``, ``panels`` (Material Properties, the Object menu), ``advise`` (Choose Methods for This Scene), ``pov_ops`` (Compare with POV-Ray, POV-Ray export; the work in ``compare``, the child
process ``compare_job``, the gather ``scene_data`` and the pipeline's ``render_contract``); each UI module has ``classes`` and register()/unregister(). This file imports bpy
only inside register()/unregister(), so ``phong_approx.blender.mapping`` works without bpy.
"""

_MODULES = ("prefs", "props", "operators", "ui", "panels", "advise", "pov_ops", "handlers")


def _modules():
    import importlib

    return [importlib.import_module(f"{__name__}.{m}") for m in _MODULES]


def register():
    done = []
    try:
        for mod in _modules():
            mod.register()
            done.append(mod)
    except Exception:
        for mod in reversed(done):  # leave nothing half-registered
            mod.unregister()
        raise


def unregister():
    for mod in reversed(_modules()):
        mod.unregister()
