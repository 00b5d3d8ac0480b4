"""Physics simulations in a user's file, made inert before Blender first evaluates it (bpy).

An unbaked Mantaflow fluid (a liquid or gas domain, its flows and effectors) runs Mantaflow whenever
the depsgraph evaluates the domain: its embedded Python fails in the bpy wheel, Blender aborts
(SIGABRT) then or when the file is closed, or the read runs for minutes; and Mantaflow writes into
the domain's cache folder and deletes its ``config/``, ``data/``… subfolders when the cache is
reset: an absolute path that may be the user's own folder. Switching the modifier off after
``open_mainfile`` is too late: the read itself evaluates the scene.

:func:`guard` (a context manager around ``open_mainfile``; ``scene_data.open_blend`` uses it, so both
stages open files through it) installs a persistent ``load_post`` handler, which Blender calls after
reading the file and before its first evaluation, and removes it after the read. The handler, in
the working copy only:

* switches every FLUID modifier off (viewport and render), domains, flows and effectors alike;
* points every domain's cache folder into the job's own folder (``//`` + :data:`CACHE_DIR`, beside
  the working copy), so that nothing could write into the user's folder even if it ran;
* hides fluid domains from the render (``hide_render``): their surface is the simulation's, which
  does not run, so they are left out of both renderers (the extraction's render depsgraph and Cycles).

Cloth, soft body, dynamic paint and ocean modifiers stay on: they run inside Blender without
external scripts, and their caches are read from, or written next to, the working copy (``//``),
which is the job's own folder. :data:`LAST` says what the last read turned off
(:func:`warnings_and_left_out` for the extraction's report). :data:`SIMULATIONS_OFF` False
(the tests' positive control) leaves simulations as they are.
"""

from __future__ import annotations

import contextlib

from ..core.untrusted import display_name

SIMULATIONS_OFF = True  # False: modifiers left on, the user's cache folder kept (the positive control)
CACHE_DIR = "pa-no-fluid-cache"  # relative to the working copy: the job's own folder
# what the last guarded read changed: domain (name, kind) pairs and (object, modifier, fluid type) of the rest
LAST: dict = {"domains": [], "modifiers": []}


def make_inert() -> dict:
    """Switch the open file's fluid modifiers off, repoint their caches and hide domains (module doc);
    returns what it did (:data:`LAST`'s form). Linked objects (read-only) are left as they are."""
    import bpy

    done: dict = {"domains": [], "modifiers": []}
    for ob in bpy.data.objects:
        for m in ob.modifiers:
            if m.type != "FLUID" or m.fluid_type == "NONE":
                continue
            try:  # a linked object's modifiers are read-only: left as they are
                m.show_viewport = m.show_render = False  # first: nothing evaluates it from here on
            except (AttributeError, RuntimeError):
                continue
            if m.fluid_type == "DOMAIN":
                ds = m.domain_settings
                ds.cache_directory = "//" + CACHE_DIR
                done["domains"].append((ob.name, "liquid" if ds.domain_type == "LIQUID" else "smoke/fire"))
                ob.hide_render = True
            else:
                done["modifiers"].append((ob.name, m.name, m.fluid_type.lower()))
    return done


def _on_load(*_args) -> None:
    LAST.update(make_inert())


@contextlib.contextmanager
def guard():
    """Around ``open_mainfile``: the file's simulations made inert before its first evaluation
    (module doc); :data:`LAST` says what. The handler is removed afterwards (the user's own session
    never keeps it)."""
    import bpy
    from bpy.app.handlers import persistent

    LAST.update({"domains": [], "modifiers": []})
    if not SIMULATIONS_OFF:
        yield
        return
    # a load_post handler survives the read it serves only when persistent
    bpy.app.handlers.load_post.append(persistent(_on_load))
    try:
        yield
    finally:
        while _on_load in bpy.app.handlers.load_post:
            bpy.app.handlers.load_post.remove(_on_load)


def warnings_and_left_out(last: dict | None = None) -> tuple[list[str], list[dict]]:
    """The warnings naming what the last read turned off, and the ``compared["left_out"]`` entries
    of the fluid domains (left out of both renderers)."""
    last = LAST if last is None else last
    warnings, left = [], []
    for name, kind in last["domains"]:
        warnings.append(f"object {display_name(name)} is a fluid simulation domain ({kind}): left out of both "
                        "renderers (the simulation does not run in the comparison; your render shows the "
                        "simulated fluid there)")
        left.append({"name": name, "why": f"a fluid simulation domain ({kind})"})
    if last["modifiers"]:
        names = ", ".join(f"{display_name(o)} ({t})" for o, _m, t in last["modifiers"][:8])
        more = f" and {len(last['modifiers']) - 8} more" if len(last["modifiers"]) > 8 else ""
        warnings.append(f"fluid simulation modifiers turned off on {names}{more}: those objects are compared "
                        "as their own meshes")
    return warnings, left
