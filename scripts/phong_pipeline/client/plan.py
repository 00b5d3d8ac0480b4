"""Which tasks a run needs, given the cache: scenes → extract → POV-Ray / Blender → compare.

Every result has a cache key computed up front from its inputs' keys (not from their bytes), so the
whole plan is known before anything runs, and a run whose results are all cached starts no cluster.
A key covers exactly what makes that result (:func:`code_versions`): the code its stage's task
runs (found from the import graph, :mod:`.code_graph`), the renderer's version, the inputs' keys and
the settings. So editing the summary (results.py) or the report re-uses every comparison; editing
addon/blender/scene_data.py or changing Blender re-extracts and re-renders; a changed method
definition re-renders that method only.

:func:`make_plan` → :class:`Plan`: one :class:`Node` per result (with its cache manifest when
cached) and one :class:`TaskSpec` per task to run, both made by the stages' plumbing
(``stages.plumbing``, named by each ``stages.registry`` entry) through a :class:`Planner`. Task
keyword arguments that are other results are :class:`Ref` placeholders, resolved by the executor
to a running task's future or to the cached files (loaded by :func:`load_input`, as the result's
stage says).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import phong_approx
from phong_approx.core.contract import PASSES  # noqa: F401 (the run's passes, plan.PASSES)

from ..cli import UsageError
from ..stages import registry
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
    reads: list = field(default_factory=list)  # keys of the nodes its task reads


@dataclass(frozen=True)
class Ref:
    """A task argument that is another node's result, or ``via(result)`` ("module:function")."""

    key: str
    via: str | None = None


@dataclass
class TaskSpec:
    stage: str
    nodes: list  # keys of the nodes this task produces
    fn: str  # "module:function" (the stage's, stages.registry.resolve)
    kwargs: dict  # the task's keyword arguments (Refs for other results)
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


def code_versions(stages=None) -> dict:
    """Each stage's code version: its ``code`` roots' import graph (:mod:`.code_graph`), by stage name."""
    from . import code_graph

    return {s.name: code_graph.version(s.code, cache.hash_file) if s.code else ""
            for s in (stages or registry.STAGES).values()}


class Planner:
    """What a stage's plumbing (``stages.plumbing``) plans with: the run's settings, its nodes so far
    (:meth:`get`) and :meth:`node` and :meth:`task` to add its own."""

    def __init__(self, cfg, store, versions: dict, codes: dict):
        self.cfg, self.store, self.versions, self.codes = cfg, store, versions, codes
        self.nodes: dict = {}
        self.by: dict = {}
        self.tasks: list = []

    def node(self, name, scene, inputs: dict, method=None, pass_name=None, reads=()) -> Node:
        """The result of stage ``name`` whose key is made of ``inputs`` (and the stage's cache kind);
        ``reads``: the nodes its task reads (a result made on demand is made for those)."""
        kind = stage(name).kind
        key = cache.make_key(kind, **inputs)
        n = Node(name, kind, key, scene, method, pass_name, manifest=self.store.get(kind, key),
                 reads=[r.key for r in reads if r is not None])
        self.nodes[key] = n
        self.by[(name, scene, method, pass_name)] = key
        return n

    def get(self, name, scene, method=None, pass_name=None) -> Node | None:
        k = self.by.get((name, scene, method, pass_name))
        return self.nodes.get(k) if k else None

    def task(self, name, produces: list, kwargs: dict, label: str) -> TaskSpec:
        s = stage(name)
        t = TaskSpec(name, list(produces), s.task, dict(kwargs), s.needs, label)
        self.tasks.append(t)
        return t

    @staticmethod
    def ref(node: Node, via: str | None = None) -> Ref:
        return Ref(node.key, via)

    @staticmethod
    def file_ref(path) -> Ref:
        """A user's file as a task input (:func:`load_input` reads it)."""
        return Ref("file:" + str(path))

    def code(self, name: str) -> str:
        return self.codes[name]

    def fingerprint(self, method: str) -> str:
        from phong_approx.core import models

        return cache.method_fingerprint(models.get(method))

    def size(self) -> dict:
        return {"width": self.cfg.width, "height": self.cfg.height, "antialias": self.cfg.antialias}

    def framing(self, item) -> dict:
        """A file without camera or light is framed automatically, fitted to the run's frame shape;
        ``--scene`` picks a user file's scene only."""
        cfg = self.cfg
        return {"auto_camera": cfg.auto_camera, "aspect": cfg.width / cfg.height if cfg.height else None,
                "scene_name": None if item.builtin else cfg.scene_name, "area_grid": cfg.area_grid}

    @staticmethod
    def source(item) -> str:
        """How the scene data and messages name the file."""
        return item.name if item.builtin else str(item.blend)


def make_plan(cfg, items: list[SceneItem], store: cache.Store, versions: dict, codes: dict) -> Plan:
    """Every node of the run with its key and cache state, and the tasks for the missing ones.

    Every stage of the registry, in its order, adds its nodes for each scene; every missing result is
    needed, but one made on demand (``Stage.on_demand``) only if a needed result reads it; then every
    stage adds the tasks for its needed nodes (a stage's tasks after those of the stages above it)."""
    planner = Planner(cfg, store, versions, codes)
    hooks = [s.hooks() for s in registry.STAGES.values()]
    live = [s for s in items if not s.error]  # a file that is no .blend: nothing to plan
    for s in live:
        for h in hooks:
            h.nodes(planner, s)
    nodes = planner.nodes
    for n in nodes.values():
        n.needed = n.manifest is None and not stage(n.stage).on_demand
    for s in reversed(registry.STAGES.values()):  # a made-on-demand input of one made on demand too
        if s.on_demand:
            wanted = {k for n in nodes.values() if n.needed for k in n.reads}
            for k, n in nodes.items():
                if n.stage == s.name:
                    n.needed = n.manifest is None and k in wanted
    for h in hooks:
        h.tasks(planner, live)
    return Plan(nodes, planner.tasks, planner.by, cfg.max_blend_bytes)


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
    """``"module:function"`` (``stages.registry.resolve``) → the function."""
    return registry.resolve(name)


def _reader(manifest: dict):
    d = Path(manifest["dir"])
    return lambda names=None: {n: (d / n).read_bytes() for n in (names or manifest["files"])}


def load_input(plan: Plan, ref: Ref):
    """The value a task gets for ``ref`` when that result is cached (or a user's file): its stage's
    ``load`` (``stages.plumbing``)."""
    if ref.key.startswith("file:"):  # a user's file, and the images it names beside it
        path = ref.key[5:]
        return stage("scene").hooks().user_file(Path(path).read_bytes(), side_files.read(path, plan.max_blend_bytes))
    n = plan.nodes[ref.key]
    hooks = stage(n.stage).hooks()
    if ref.via:  # a function of the result, computed here from what the stage loads for it
        return task_function(ref.via)(hooks.load(n, _reader(n.manifest), ref.via))
    return hooks.load(n, _reader(n.manifest))
