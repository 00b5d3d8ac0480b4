"""Which tasks a run needs, given the cache: scenes → extract → POV-Ray / Blender → compare.

Every result has a cache key computed up front from its inputs' keys (not from their bytes), so the
whole plan is known before anything runs, and a run whose results are all cached starts no cluster.
A key covers exactly what makes that result (:func:`code_versions`): the stage's own modules and the
add-on code it runs, the renderer's version, the inputs' keys and the settings. So editing the
summary (results.py) or the report re-uses every comparison; editing addon/blender/scene_data.py or changing
Blender re-extracts and re-renders; a changed method definition re-renders that method only.

:func:`make_plan` → :class:`Plan`: one :class:`Node` per result (with its cache manifest when
cached) and one :class:`TaskSpec` per task to run. Task arguments that are other results are
:class:`Ref` placeholders, resolved by the executor to a running task's future or to the cached
files (loaded by :func:`load_input`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import phong_approx
from phong_approx.core.contract import ID_PASS, PASSES

from ..cli import UsageError
from ..stages.registry import get as stage
from . import cache, side_files

PIPELINE = Path(__file__).resolve().parents[1]  # scripts/phong_pipeline
# the extension package: addon/ in a checkout, site-packages/phong_approx when installed from a wheel
ADDON = Path(phong_approx.__file__).resolve().parent


@dataclass
class SceneItem:
    """One scene of the run: built-in or a user's file, with what the run learns about it."""

    name: str
    slug: str
    builtin: bool
    description: str = ""
    blend: Path | None = None  # a user's file; built-in scenes are built by a task
    blend_id: str = ""
    error: str | None = None
    skipped: str | None = None  # why the file was skipped (it renders nothing): not an error
    warnings: list = field(default_factory=list)
    compared: dict | None = None  # what was compared (scene_data "compared"), for results.json
    exponents: list = field(default_factory=list)
    size: tuple = (0, 0)
    pov: dict = field(default_factory=dict)  # pass -> manifest of its POV-Ray entry, or {"ok": False, ...}


@dataclass
class Node:
    stage: str  # its stages.registry name: scene, extract, povray, blender (per method), aovs (per scene), compare
    kind: str  # the cache's folder for it (the stage's)
    key: str
    scene: str
    method: str | None = None
    pass_name: str | None = None
    manifest: dict | None = None  # cached, if not None
    needed: bool = False
    error: str | None = None


@dataclass(frozen=True)
class Ref:
    """A task argument that is another node's result, or ``via(result)`` ("module:function")."""

    key: str
    via: str | None = None


@dataclass
class TaskSpec:
    stage: str
    nodes: list  # keys of the nodes this task produces
    fn: str  # "module:function" under phong_pipeline.stages (the stage's)
    args: tuple
    needs: str | None  # "bpy", "povray" or None (any worker): the stage's
    label: str


@dataclass
class Plan:
    nodes: dict  # key -> Node
    tasks: list
    by: dict  # (stage, scene, method, pass) -> key
    max_blend_bytes: int = side_files.DEFAULT_LIMIT  # reading a user's file for its side images

    def get(self, stage, scene, method=None, pass_name=None) -> Node | None:
        k = self.by.get((stage, scene, method, pass_name))
        return self.nodes.get(k) if k else None


def slug(name: str) -> str:
    """A file-system-safe folder name for a scene name (user file names can hold anything)."""
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._")[:80] or "scene"
    if s != name:
        s = f"{s}-{cache.hash_obj(name)[:6]}"
    return s


def scene_items(cfg) -> list[SceneItem]:
    """The built-in scenes, then the user's files (two files of one name get distinct names)."""
    from ..workers import scenes as scenes_mod

    out = [SceneItem(n, slug(n), True, getattr(scenes_mod.SCENES[n], "description", "")) for n in cfg.scenes]
    used = {s.name for s in out}
    # the files that are no .blend (config.check_blends) are items too: each its own error, no work
    for b, bad in [*((b, None) for b in cfg.blends), *getattr(cfg, "bad_blends", ())]:
        name, k = b.name, 1
        if name in used:  # two files of the same name from different folders
            name = f"{b.parent.name}/{b.name}"
        while name in used:  # …or from folders of the same name, too
            k += 1
            name = f"{b.parent.name}/{b.name} ({k})"
        used.add(name)
        if not bad:
            try:
                bid = side_files.blend_id(b, cache.hash_file, cfg.max_blend_bytes)
            except side_files.BlendTooLarge as e:
                bad = f"--blend {e}"
        if bad:
            out.append(SceneItem(name, slug(name), False, f"user file {b}", blend=b, error=bad))
        else:
            out.append(SceneItem(name, slug(name), False, f"user file {b}", blend=b, blend_id=bid))
    if out and all(s.error for s in out):  # every input given is unusable: nothing would run
        raise UsageError("no usable input: " + "; ".join(s.error for s in out))
    return out


def code_versions() -> dict:
    """The source each stage's results depend on (see the module doc).

    The scene gather, the SDL writer, the POV-Ray runner, the render contract and their helpers live
    in the extension (addon/blender: scene_data, render_contract, auto_frame, object_id,
    scene_warnings, image_textures; addon/core: export_pov, lights, scene_desc, panorama, povray_run, untrusted,
    coverage, textures); each key
    covers those its stage runs, as it did when they were in scripts/.
    """
    from ..compare import flip as flip_eval
    from ..compare import metrics, prediction
    from ..stages import blender, bpy_host, compare, extract, povray
    from ..workers import aov_files, scenes
    from ..workers import blender as render_blender
    from ..workers import povray as render_povray

    core = ADDON / "core"
    stages_init = PIPELINE / "stages" / "__init__.py"
    bl = ADDON / "blender"
    # everything of the add-on a bpy host runs on every file: framing, object ids, the add-on's
    # materials, nodes, operators (not the gather, the contract or the warnings: their stages' own)
    own = {"scene_data.py", "instances.py", "render_contract.py", "scene_warnings.py"}
    # Compare with POV-Ray and the export (the extension's own use of the same code) run in no stage
    not_run = {"compare.py", "compare_job.py", "pov_ops.py"}
    addon_bpy = sorted(f for f in bl.glob("*.py") if f.name not in own | not_run)
    bpy_side = (bpy_host, stages_init, *addon_bpy, core / "__init__.py", core / "models.py", core / "passes.py",
                core / "palette.py", core / "contract.py", core / "lights.py", core / "external.py",
                core / "private.py", core / "textures.py")
    gather = (bl / "scene_data.py", core / "scene_desc.py", core / "panorama.py", core / "mesh_camera.py")
    return {
        "scene": cache.code_version(scenes, *bpy_side, PIPELINE / "stages" / "scenes.py"),
        "scene_data": cache.code_version(*gather, bl / "instances.py", extract, bl / "scene_warnings.py",
                                         core / "coverage.py", core / "object_facts.py",
                                         core / "untrusted.py", *bpy_side),
        "export_pov": cache.code_version(core / "export_pov.py", core / "pov_mesh.py", core / "scene_desc.py",
                                         core / "textures.py", core / "panorama.py", core / "mesh_camera.py",
                                         core / "untrusted.py", core / "contract.py", core / "lights.py", povray,
                                         extract, stages_init),
        "render_povray": cache.code_version(render_povray, core / "povray_run.py"),
        # the node groups and materials are what Blender renders with; prepare_scene uses scene_data
        "render_blender": cache.code_version(render_blender, aov_files, blender, *gather, bl / "render_contract.py",
                                             core / "grazing.py",
                                             *bpy_side),
        "compare": cache.code_version(metrics, prediction, core / "coverage.py", core / "breakdown.py",
                                      core / "object_facts.py", core / "grazing.py", flip_eval, aov_files, render_povray,
                                      compare, core / "models.py", core / "compare_metrics.py", core / "palette.py",
                                      core / "contract.py",
                                      *(PIPELINE / "compare" / f for f in ("flip_setup.py", "flip_kernel.py", "flipcore.c"))),
    }


def make_plan(cfg, items: list[SceneItem], store: cache.Store, versions: dict, codes: dict) -> Plan:
    """Every node of the run with its key and cache state, and the tasks for the missing ones."""
    from phong_approx.core import models

    from ..workers import scenes as scenes_mod

    nodes: dict = {}
    by: dict = {}
    tasks: list = []
    compares: list = []
    size = {"width": cfg.width, "height": cfg.height, "antialias": cfg.antialias}
    # a file without camera or light is framed automatically, fitted to the run's frame shape
    framing = {"auto_camera": cfg.auto_camera, "aspect": cfg.width / cfg.height if cfg.height else None,
               "scene_name": cfg.scene_name, "area_grid": cfg.area_grid}
    # files read outside a .blend's folder change what it gives (a key of its own only when allowed)
    external = {"external_paths": True} if getattr(cfg, "allow_external_paths", False) else {}

    def node(name, scene, inputs: dict, method=None, pass_name=None) -> Node:
        """The result of stage ``name`` whose key is made of ``inputs`` (and the stage's cache kind)."""
        kind = stage(name).kind
        key = cache.make_key(kind, **inputs)
        n = Node(name, kind, key, scene, method, pass_name, manifest=store.get(kind, key))
        nodes[key] = n
        by[(name, scene, method, pass_name)] = key
        return n

    def task(name, produces, args, label) -> TaskSpec:
        s = stage(name)
        return TaskSpec(name, produces, s.task, args, s.needs, label)

    for s in items:
        if s.error:  # unusable from the start (a file that is no .blend): nothing to plan
            continue
        if s.builtin:
            sn = node("scene", s.name, dict(name=s.name, scene=scenes_mod.scene_key(s.name), code=codes["scene"]))
            s.blend_id = sn.key
        source = s.name if s.builtin else str(s.blend)  # how the scene data and messages name the file
        fr = dict(framing, scene_name=None if s.builtin else framing["scene_name"])  # --scene: user files only
        ex = node("extract", s.name, dict(blend=s.blend_id, source=source, code=codes["scene_data"],
                                          blender=versions.get("bpy"), **fr, **external))
        pov = {p: node("povray", s.name, dict(
            data=ex.key, pass_name=p, **{**size, "antialias": cfg.antialias and p != ID_PASS},
            **({"scale_from": getattr(cfg, "povray_scale", "image")} if p != ID_PASS else {}),
            export_code=codes["export_pov"], version=versions["povray"], code=codes["render_povray"]),
            pass_name=p) for p in (*PASSES, ID_PASS)}
        render = {"data": ex.key, "blend": s.blend_id, **size, "version": versions["blender"],
                  "blender": cfg.blender or "bpy", "code": codes["render_blender"],
                  **({} if getattr(cfg, "light_batches", True) else {"light_batches": False})}
        bl = {m: node("blender", s.name, dict(method=cache.method_fingerprint(models.get(m)), **render), method=m)
              for m in cfg.methods}
        # the per-light AOVs and object ids: the same pixels whatever methods a render holds
        aov = node("aovs", s.name, render)
        for m in cfg.methods:
            for p in PASSES:
                node("compare", s.name, dict(
                    ref=pov[p].key, test=bl[m].key, exact=bl["exact"].key, aovs=aov.key, ids=pov[ID_PASS].key,
                    pass_name=p, flip=cfg.flip, method=cache.method_fingerprint(models.get(m)),
                    code=codes["compare"]), m, p)

        # what must run: every missing result, and the inputs those need that are missing too
        want = [n for n in (*pov.values(), *bl.values(), aov) if n.manifest is None]
        want += [nodes[by[("compare", s.name, m, p)]] for m in cfg.methods for p in PASSES
                 if nodes[by[("compare", s.name, m, p)]].manifest is None]
        if ex.manifest is None:
            want.append(ex)
        for n in want:
            n.needed = True
        blend_ref = Ref(by[("scene", s.name, None, None)]) if s.builtin else Ref("file:" + str(s.blend))
        if s.builtin:
            sn = nodes[blend_ref.key]
            sn.needed = sn.manifest is None and (ex.needed or aov.needed or any(n.needed for n in bl.values()))
            if sn.needed:
                tasks.append(task("scene", [sn.key], (s.name,), s.name))
        if ex.needed:
            tasks.append(task("extract", [ex.key], (blend_ref, source, fr["auto_camera"], fr["aspect"],
                                                    cfg.budget, fr["scene_name"], fr["area_grid"]), s.name))
        # the scene's missing passes in one POV-Ray run (stages.povray), one per anti-aliasing setting
        runs: dict = {}
        for p, n in pov.items():
            if n.needed:
                runs.setdefault(cfg.antialias and p != ID_PASS, []).append(p)
        for aa, ps in runs.items():
            tasks.append(task("povray", [pov[p].key for p in ps], (Ref(ex.key), s.name, ps, cfg.width, cfg.height,
                                                                   aa, cfg.timeout, cfg.budget,
                                                                   getattr(cfg, "povray_scale", "image")),
                              f"{s.name}/{'+'.join(ps)}"))
        # ONE Cycles render for every method the scene lacks (and its shared AOVs): any method gives those
        missing = [m for m, n in bl.items() if n.needed] or (["exact"] if aov.needed else [])
        if missing:
            tasks.append(task("blender", [bl[m].key for m in missing if bl[m].needed] + ([aov.key] if aov.needed else []),
                              (blend_ref, Ref(ex.key), s.name, missing, cfg.width, cfg.height, cfg.antialias,
                               cfg.blender, fr["auto_camera"], fr["aspect"], cfg.budget, cfg.timeout,
                               fr["scene_name"], fr["area_grid"], getattr(cfg, "light_batches", True)),
                              f"{s.name} ({len(missing)} method{'s' if len(missing) > 1 else ''})"))
        items = [(m, p) for m in cfg.methods for p in PASSES if nodes[by[("compare", s.name, m, p)]].needed]
        if items:
            compares.append((s, items, pov, bl, aov, ex))
    # a scene's comparisons share their inputs and work (stages.compare): one task per scene, or a
    # few, by method, when there are fewer scenes than --jobs to keep every worker busy
    chunks = max(1, -(-cfg.jobs // len(compares))) if compares else 1
    for s, items, pov, bl, aov, ex in compares:
        methods = list(dict.fromkeys(m for m, _ in items))
        k = min(chunks, len(methods))
        for c in range(k):
            part = methods[c * len(methods) // k:(c + 1) * len(methods) // k]
            mine = [[m, p] for m, p in items if m in part]
            tasks.append(task(
                "compare", [by[("compare", s.name, m, p)] for m, p in mine],
                ({p: Ref(pov[p].key) for p in PASSES if any(q == p for _, q in mine)},
                 [Ref(bl[m].key) for m in part], Ref(bl["exact"].key), Ref(aov.key),
                 Ref(ex.key, via="extract:compare_facts"), Ref(pov[ID_PASS].key), mine, cfg.flip, s.name),
                f"{s.name} ({', '.join(part)})"))
    return Plan(nodes, tasks, by, cfg.max_blend_bytes)


def refs_in(value) -> list:
    """Every :class:`Ref` in a task argument (a Ref, or lists, tuples and dicts of them)."""
    if isinstance(value, Ref):
        return [value]
    if isinstance(value, dict):
        value = list(value.values())
    if isinstance(value, list | tuple):
        return [r for v in value for r in refs_in(v)]
    return []


# --- inputs from the cache ---------------------------------------------------------------------

def task_function(name: str):
    """``"module:function"`` of phong_pipeline.stages → the function."""
    import importlib

    mod, fn = name.split(":")
    return getattr(importlib.import_module(f"phong_pipeline.stages.{mod}"), fn)


def _files(manifest: dict, names=None) -> dict:
    d = Path(manifest["dir"])
    return {n: (d / n).read_bytes() for n in (names or manifest["files"])}


def load_input(plan: Plan, ref: Ref):
    """The value a task gets for ``ref`` when that result is cached (or a user's file)."""
    if ref.key.startswith("file:"):  # a user's file, and the images it names beside it
        return {"files": {"scene.blend": Path(ref.key[5:]).read_bytes()}, "side": side_files.read(ref.key[5:], plan.max_blend_bytes)}
    n = plan.nodes[ref.key]
    if ref.via:
        return task_function(ref.via)({"files": _files(n.manifest, ["scene.json"])})
    if n.stage == "blender":
        return {"methods": {n.method: {"ok": True, "files": _files(n.manifest)}}}
    if n.stage == "aovs":
        return {"shared": {"files": _files(n.manifest)}}
    if n.stage == "povray":  # a compare needs only the pass's image (the id pass: the PNG and its scale)
        names = [f"{n.pass_name}.png", f"{n.pass_name}.json"] if n.pass_name == ID_PASS else [f"{n.pass_name}.exr"]
        return {"passes": {n.pass_name: {"files": _files(n.manifest, names)}}}  # a task's result's shape
    return {"files": _files(n.manifest)}
