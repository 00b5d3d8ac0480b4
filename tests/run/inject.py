"""Test-only fault injection, imported by a sitecustomize.py the tests put on PYTHONPATH.

So it reaches the `phong-approx run` process AND any Python worker it starts (a Blender batch
in a subprocess sees the same perturbed method). Driven by environment variables:

* ``PHONG_APPROX_TEST_PERTURB=method_id``: nudge the first constant of the method's first fma
  by +1e-3 (its definition changes, its name does not);
* ``PHONG_APPROX_TEST_BREAK_POV=scene_name``: after the exporter writes that scene's .pov,
  append a syntax error, so that the real POV-Ray fails to parse it.
* ``PHONG_APPROX_TEST_DIM_POV=scene_name``: the exporter's sidecar records a scale 1 % off, so
  that scene's POV-Ray reference is 1 % too bright: a baseline that fails numerically.
* ``PHONG_APPROX_TEST_CRASH=name``: the bpy process that extracts a scene whose source contains
  ``name`` dies of SIGSEGV inside the extraction, as Blender does on some real files.
* ``PHONG_APPROX_TEST_HANG=name``: that process hangs instead (sleeps an hour inside the
  extraction, as Blender does on some files), after writing ``hang <source>`` to
  ``PHONG_APPROX_TEST_CRASH_LOG``.
* ``PHONG_APPROX_TEST_NO_SKIP=1``: a file without a camera and with nothing to frame fails the extraction
  with a plain ``SceneDataError``, as before such files were skipped (the positive control of skipping).
* ``PHONG_APPROX_TEST_SIMULATIONS_ON=1``: files are opened with their physics simulations left on, as
  before they were made inert (``simulations.SIMULATIONS_OFF``: the positive control).
* ``PHONG_APPROX_TEST_MADE_GEOMETRY_BARE=1``: geometry that geometry nodes make without a material is left
  without the comparison's (``render_contract.REACH_MADE_GEOMETRY``), as before: a file that fails on one
  object, for the tests that need one.
* ``PHONG_APPROX_TEST_NO_BPY=1``: importing (or looking up) bpy in this process raises ImportError.
* ``PHONG_APPROX_TEST_STORE_LOG=path``: the client logs each cache entry it stores (pid, time, entry,
  whether another run had stored it first): the events that show two runs overlapping.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path


def _perturb(method_id: str):
    from phong_approx.core import models

    m = models.METHODS[method_id]
    ops = list(m.ops)
    i = next(k for k, o in enumerate(ops) if o.op == "fma" and not isinstance(o.args[0], str))
    o = ops[i]
    ops[i] = models.Op(o.out, o.op, (o.args[0] + 1e-3, *o.args[1:]))
    models.METHODS[method_id] = dataclasses.replace(m, ops=tuple(ops))


def _break_pov(scene_name: str):
    from phong_approx.core import export_pov

    original = export_pov.write_pov

    def write_pov(scene_data, out_dir, pass_name, *a, **kw):
        res = original(scene_data, out_dir, pass_name, *a, **kw)
        if scene_name in Path(str(scene_data.get("source"))).name:
            with open(res["pov"], "a") as f:
                f.write("\nsphere { <0, 0, 0>, 1 pigment { rgb <1, 0, 0> } } }} #injected syntax error\n")
        return res

    export_pov.write_pov = write_pov


def _dim_pov(scene_name: str):
    import json

    from phong_approx.core import export_pov

    original = export_pov.write_pov

    def write_pov(scene_data, out_dir, pass_name, *a, **kw):
        res = original(scene_data, out_dir, pass_name, *a, **kw)
        if scene_name in Path(str(scene_data.get("source"))).name:
            side = Path(res["ini"]).with_suffix(".json")
            meta = json.loads(side.read_text())
            meta["scale"] *= 1.01
            side.write_text(json.dumps(meta))
        return res

    export_pov.write_pov = write_pov


def _during_extraction(name: str, kind: str, fault) -> None:
    """Run ``fault()`` inside the extraction of a scene whose source contains ``name``, after writing
    ``<kind> <source>`` to PHONG_APPROX_TEST_CRASH_LOG."""
    from phong_approx.blender import scene_data

    original = scene_data.extract_current

    def extract_current(source="<current>", *args, **kw):
        if name in str(source):
            log = os.environ.get("PHONG_APPROX_TEST_CRASH_LOG")
            if log:
                with open(log, "a") as f:
                    f.write(f"{kind} {source}\n")
            fault()
        return original(source, *args, **kw)

    scene_data.extract_current = extract_current


def _crash(name: str):
    import signal

    _during_extraction(name, "crash", lambda: os.kill(os.getpid(), signal.SIGSEGV))


def _hang(name: str):
    import time

    _during_extraction(name, "hang", lambda: time.sleep(3600))


def _no_skip():
    from phong_approx.blender import visible
    from phong_approx.core.scene_desc import SceneDataError

    visible.nothing_to_render = lambda scene, view_layer, where="": SceneDataError(
        f"{where}scene {scene.name!r} has no camera and nothing to frame (no mesh, curve or text object visible for render)")


class _NoBpy:
    """A meta-path finder ahead of all others: bpy cannot be found, let alone imported."""

    def find_spec(self, name, path=None, target=None):
        if name == "bpy" or name.startswith("bpy."):
            raise ImportError(f"PHONG_APPROX_TEST_NO_BPY: {name} looked up in process {os.getpid()}")
        return None


def _store_log(path: str):
    """Every cache entry the client stores: one line ``pid time kind key new|kept`` (``kept``: another
    run had stored it first), written when the store returns."""
    import time

    from phong_pipeline.client import cache

    original = cache.Store.put

    def put(self, kind, key, files, meta=None):
        existed = self.get(kind, key) is not None
        got = original(self, kind, key, files, meta)
        with open(path, "a") as f:
            f.write(f"{os.getpid()} {time.time():.6f} {kind} {key} {'kept' if existed else 'new'}\n")
        return got

    cache.Store.put = put


def install():
    if os.environ.get("PHONG_APPROX_TEST_NO_BPY"):
        import sys

        sys.meta_path.insert(0, _NoBpy())
    if os.environ.get("PHONG_APPROX_TEST_PERTURB"):
        _perturb(os.environ["PHONG_APPROX_TEST_PERTURB"])
    if os.environ.get("PHONG_APPROX_TEST_BREAK_POV"):
        _break_pov(os.environ["PHONG_APPROX_TEST_BREAK_POV"])
    if os.environ.get("PHONG_APPROX_TEST_DIM_POV"):
        _dim_pov(os.environ["PHONG_APPROX_TEST_DIM_POV"])
    if os.environ.get("PHONG_APPROX_TEST_CRASH"):
        _crash(os.environ["PHONG_APPROX_TEST_CRASH"])
    if os.environ.get("PHONG_APPROX_TEST_HANG"):
        _hang(os.environ["PHONG_APPROX_TEST_HANG"])
    if os.environ.get("PHONG_APPROX_TEST_NO_SKIP"):
        _no_skip()
    if os.environ.get("PHONG_APPROX_TEST_SIMULATIONS_ON"):
        from phong_approx.blender import simulations

        simulations.SIMULATIONS_OFF = False
    if os.environ.get("PHONG_APPROX_TEST_MADE_GEOMETRY_BARE"):
        from phong_approx.blender import render_contract

        render_contract.REACH_MADE_GEOMETRY = False
    if os.environ.get("PHONG_APPROX_TEST_STORE_LOG"):
        _store_log(os.environ["PHONG_APPROX_TEST_STORE_LOG"])
