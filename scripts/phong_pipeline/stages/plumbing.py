"""The client's side of the built-in stages: what :mod:`..client.plan` and ``phong-approx run`` do with each.

One class per stage (named by its ``stages.registry`` entry), each a :class:`Plumbing`:

* :meth:`~Plumbing.nodes`: the stage's results for one scene, each with the inputs of its cache key
  (``planner.node``), which may name the nodes of the stages above it in the registry;
* :meth:`~Plumbing.tasks`: the tasks that make its needed nodes, with their keyword arguments
  (``planner.task``; an input that is another result is a ``Ref`` to its key);
* :meth:`~Plumbing.load`: the value a task gets for one of its results found in the cache;
* :meth:`~Plumbing.ingest`: what of a finished task's result goes into a node's cache entry;
  :meth:`~Plumbing.account`: the run's figures a task's result adds to (once per task);
* :meth:`~Plumbing.pixels` and :meth:`~Plumbing.publish`: the images the report reads as they
  arrive, and the copies of a scene's cached files under ``--out``.

Everything here is a description: the client alone reads and writes the cache and ``--out``.
This module runs in the client only (no task imports it), so no cache key covers it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from phong_approx.core.contract import ID_PASS, PASSES


@dataclass(frozen=True)
class Publish:
    """One file of a cache entry published under ``--out`` as ``dest`` (relative to it), or skipped
    if ``optional`` and missing; ``key``: the report's name for ``dest`` (``write_report``'s paths)."""

    src: Path | None  # None: ``json`` is the file's content, written by the client
    dest: str
    link: bool = True  # a hard link when it can (else a copy); False: always a copy
    key: tuple | None = None
    optional: bool = False
    json: object = None
    names: str | None = None  # what ``key`` names, if not ``dest`` (the folder it is in)


class Plumbing:
    """The defaults: a result is its task's ``files``; it publishes nothing."""

    def __init__(self, stage):
        self.stage = stage
        self.name = stage.name

    def nodes(self, planner, item) -> None:
        raise NotImplementedError

    def tasks(self, planner, items) -> None:
        raise NotImplementedError

    def load(self, node, read, via: str | None = None) -> dict:
        """``read(names=None)``: the entry's files (all of them, or those named) as bytes; ``via``:
        the function of the result the task gets instead (the Ref's), if any."""
        return {"files": read()}

    def ingest(self, spec, node, result, meta) -> dict:
        """``{"files", "meta"}`` to store for ``node``, or ``{"error"}`` if the task gave it none."""
        return {"files": result["files"], "meta": meta}

    def account(self, spec, result) -> dict:
        """Figures of the run's provenance this task adds to: ``spans``, ``thread_s``, ``warmup_s``."""
        return {}

    def pixels(self, node, files) -> list:
        """``[(key, name)]``: the entry's images the report reads out (key below the scene's slug)."""
        return []

    def publish(self, view, item) -> list:
        """The :class:`Publish` copies of scene ``item``'s results (``view``: the run's plan and records)."""
        return []


def _exrs(who: str, files) -> list:
    return [(f"{who}/{p}", f"{p}.exr") for p in PASSES if f"{p}.exr" in files]


class Scene(Plumbing):
    """A built-in scene's .blend (a user's file is read by the client: :meth:`user_file`)."""

    def nodes(self, planner, item):
        from ..workers import scenes

        if item.builtin:
            n = planner.node(self.name, item.name, dict(name=item.name, scene=scenes.scene_key(item.name),
                                                        code=planner.code(self.name)))
            item.blend_id = n.key

    def tasks(self, planner, items):
        for s in items:
            n = planner.get(self.name, s.name)
            if n is not None and n.needed:
                planner.task(self.name, [n.key], dict(name=s.name), s.name)

    @staticmethod
    def blend_ref(planner, item):
        """The task input that is scene ``item``'s .blend: its build, or the user's file."""
        return planner.ref(planner.get("scene", item.name)) if item.builtin else planner.file_ref(item.blend)

    @staticmethod
    def user_file(data: bytes, side: dict) -> dict:
        """A user's .blend and the images it names beside it, as a build's result gives them."""
        return {"files": {"scene.blend": data}, "side": side}


class Extract(Plumbing):
    def nodes(self, planner, item):
        cfg, fr = planner.cfg, planner.framing(item)
        # files read outside a .blend's folder change what it gives (a key of its own only when allowed)
        external = {"external_paths": True} if getattr(cfg, "allow_external_paths", False) else {}
        planner.node(self.name, item.name, dict(blend=item.blend_id, source=planner.source(item),
                                                code=planner.code(self.name), blender=planner.versions.get("bpy"),
                                                **fr, **external),
                     reads=[planner.get("scene", item.name)])

    def tasks(self, planner, items):
        for s in items:
            n = planner.get(self.name, s.name)
            if n is not None and n.needed:
                fr = planner.framing(s)
                planner.task(self.name, [n.key], dict(
                    blend=Scene.blend_ref(planner, s), source=planner.source(s), auto_camera=fr["auto_camera"],
                    aspect=fr["aspect"], limits=planner.cfg.budget, scene_name=fr["scene_name"],
                    area_grid=fr["area_grid"]), s.name)

    def load(self, node, read, via=None):
        return {"files": read(["scene.json"] if via else None)}  # the facts a comparison needs: the JSON

    def publish(self, view, item):
        """The scene's id passes under ``renders/<slug>/ids`` (its key ``("ids", scene)``, the report's
        pixel readout, ``report_pixels.IdPlanes``): POV-Ray's ``id.png`` and its sidecar ``id.json``
        (id/65535), Cycles' ``objid.exr`` and ``matid.exr``, and ``names.json``, the names of their ids
        (``core.breakdown.object_table`` of this extraction's scene data)."""
        from phong_approx.core import breakdown, scene_desc

        g = view.plan.get
        pov, aov, ex = g("povray", item.name, pass_name=ID_PASS), g("aovs", item.name), g(self.name, item.name)
        found = [(Path(n.manifest["dir"]) / f, f) for n, names in ((pov, ("id.png", "id.json")),
                                                                   (aov, ("objid.exr", "matid.exr")))
                 if n is not None and n.manifest for f in names if (Path(n.manifest["dir"]) / f).is_file()]
        if not found or ex is None or not ex.manifest:
            return []
        base = f"renders/{item.slug}/ids"
        table = breakdown.object_table(scene_desc.load_meta(Path(ex.manifest["dir"]), item.name))
        names = {"objects": {k: o["name"] for k, o in table["objects"].items()}, "materials": table["materials"]}
        return [*(Publish(src, f"{base}/{name}") for src, name in found),
                Publish(None, f"{base}/names.json", json=names, key=("ids", item.name), names=base)]

    def ingest(self, spec, node, result, meta):
        return {"files": result["files"], "meta": {**meta, "warnings": result.get("warnings", [])}}


class Povray(Plumbing):
    """Each pass its own node; ONE POV-Ray run per scene for its missing passes (per anti-aliasing)."""

    def nodes(self, planner, item):
        cfg = planner.cfg
        ex = planner.get("extract", item.name)
        for p in (*PASSES, ID_PASS):
            planner.node(self.name, item.name, dict(
                data=ex.key, pass_name=p, **{**planner.size(), "antialias": cfg.antialias and p != ID_PASS},
                **({"scale_from": getattr(cfg, "povray_scale", "image")} if p != ID_PASS else {}),
                version=planner.versions["povray"], code=planner.code(self.name)), pass_name=p, reads=[ex])

    def tasks(self, planner, items):
        cfg = planner.cfg
        for s in items:
            runs: dict = {}
            for p in (*PASSES, ID_PASS):
                n = planner.get(self.name, s.name, pass_name=p)
                if n is not None and n.needed:
                    runs.setdefault(cfg.antialias and p != ID_PASS, []).append(p)
            for aa, ps in runs.items():
                planner.task(self.name, [planner.get(self.name, s.name, pass_name=p).key for p in ps], dict(
                    data=planner.ref(planner.get("extract", s.name)), scene=s.name, passes=ps, width=cfg.width,
                    height=cfg.height, antialias=aa, timeout_s=cfg.timeout, limits=cfg.budget,
                    scale_from=getattr(cfg, "povray_scale", "image")), f"{s.name}/{'+'.join(ps)}")

    def load(self, node, read, via=None):
        """A comparison needs only the pass's image (the id pass: the PNG and its scale)."""
        p = node.pass_name
        names = [f"{p}.png", f"{p}.json"] if p == ID_PASS else [f"{p}.exr"]
        return {"passes": {p: {"files": read(names)}}}  # a task's result's shape

    def ingest(self, spec, node, result, meta):
        mine = result["passes"][node.pass_name]
        meta.update({k: mine.get(k) for k in ("scale", "pov", "ini", "size", "seconds", "cpu_s", "exposures",
                                              "quant_floor")},
                    **{k: result.get(k) for k in ("confined", "span", "exported", "thread_s", "exposure_span",
                                                  "exposure_frames")}, **{"pass": node.pass_name},
                    passes=sorted(result["passes"]))
        return {"files": mine["files"], "meta": meta}

    def account(self, spec, result):
        # the POV-Ray processes (a second one: further exposures) and how long the task held a thread
        return {"spans": [tuple(result[k]) for k in ("span", "exposure_span") if result.get(k)],
                "thread_s": float(result.get("thread_s") or 0)}

    def pixels(self, node, files):
        return _exrs("povray", files)

    @staticmethod
    def shown(entry: Path, pass_name: str) -> Path:
        """The image the report shows of a pass's entry (the sRGB preview)."""
        return Path(entry) / "preview.png"

    def publish(self, view, item):
        out = []
        for p in PASSES:
            m = item.pov.get(p) or {}  # the scene's POV-Ray entries, as the run found them
            if not m.get("ok"):
                continue
            d = Path(m["dir"])
            base = f"renders/{item.slug}/povray"
            # the folder is the job itself: `povray <pass>.ini` there renders <pass>.png again
            # (16-bit linear, times the scale in <pass>.json); <pass>_srgb.png is the preview
            out.append(Publish(d / f"{p}.exr", f"{base}/{p}.exr", False, ("exr", item.name, "povray", p), True))
            out.append(Publish(self.shown(d, p), f"{base}/{p}_srgb.png", False, (item.name, "povray", p), True))
            out += [Publish(d / name, f"{base}/{name}", False, None, True)
                    for name in (f"{p}.png", f"{p}.json", f"{p}.log", m.get("pov"), m.get("ini")) if name]
        return out


def _render_inputs(planner, item) -> dict:
    cfg = planner.cfg
    return {"data": planner.get("extract", item.name).key, "blend": item.blend_id, **planner.size(),
            "version": planner.versions["blender"], "blender": cfg.blender or "bpy", "code": planner.code("blender"),
            **({} if getattr(cfg, "light_batches", True) else {"light_batches": False})}


class Blender(Plumbing):
    """A node per method; ONE Cycles render per scene for every method it lacks and the shared AOVs."""

    def nodes(self, planner, item):
        reads = [planner.get("scene", item.name), planner.get("extract", item.name)]
        for m in planner.cfg.methods:
            planner.node(self.name, item.name, dict(method=planner.fingerprint(m), **_render_inputs(planner, item)),
                         method=m, reads=reads)

    def tasks(self, planner, items):
        cfg = planner.cfg
        for s in items:
            bl = {m: planner.get(self.name, s.name, m) for m in cfg.methods}
            aov = planner.get("aovs", s.name)
            if aov is None:
                continue
            # any method gives the shared AOVs: exact when they alone are missing
            missing = [m for m, n in bl.items() if n.needed] or (["exact"] if aov.needed else [])
            if not missing:
                continue
            fr = planner.framing(s)
            planner.task(self.name, [bl[m].key for m in missing if bl[m].needed] + ([aov.key] if aov.needed else []),
                         dict(blend=Scene.blend_ref(planner, s), data=planner.ref(planner.get("extract", s.name)),
                              scene=s.name, methods=missing, width=cfg.width, height=cfg.height,
                              antialias=cfg.antialias, blender=cfg.blender, auto_camera=fr["auto_camera"],
                              aspect=fr["aspect"], limits=cfg.budget, timeout_s=cfg.timeout,
                              scene_name=fr["scene_name"], area_grid=fr["area_grid"],
                              light_batches=getattr(cfg, "light_batches", True)),
                         f"{s.name} ({len(missing)} method{'s' if len(missing) > 1 else ''})")

    def load(self, node, read, via=None):
        return {"methods": {node.method: {"ok": True, "files": read()}}}

    def _meta(self, result, meta, method):
        return {**meta, "method": method, "methods": sorted(result["methods"]),
                "warnings": result.get("warnings", []), "size": result["size"],
                "lights": result.get("lights", []), "light_batches": result.get("light_batches"),
                "batch_tries": result.get("batch_tries")}

    def ingest(self, spec, node, result, meta):
        return {"files": result["methods"][node.method]["files"], "meta": self._meta(result, meta, node.method)}

    def pixels(self, node, files):
        return _exrs(node.method, files)

    def publish(self, view, item):
        out = []
        for r in view.records(item):
            b = view.plan.get(self.name, item.name, r["method"]).manifest
            dest = f"renders/{item.slug}/{r['method']}/{r['pass']}.exr"
            out.append(Publish(Path(b["dir"]) / f"{r['pass']}.exr", dest, key=("exr", item.name, r["method"], r["pass"])))
        return out


class Aovs(Blender):
    """The scene's per-light AOVs and object ids: the same pixels whatever methods a render holds
    (made by the blender stage's task)."""

    def nodes(self, planner, item):
        planner.node(self.name, item.name, _render_inputs(planner, item),
                     reads=[planner.get("scene", item.name), planner.get("extract", item.name)])

    def tasks(self, planner, items):
        pass

    def load(self, node, read, via=None):
        return {"shared": {"files": read()}}

    def ingest(self, spec, node, result, meta):
        return {"files": result["shared"]["files"], "meta": self._meta(result, meta, None)}

    def pixels(self, node, files):
        return []

    def publish(self, view, item):
        """The scene's per-light x, eq. (2), n and material ids beside each method."""
        aovs = view.plan.get(self.name, item.name)
        return [Publish(Path(aovs.manifest["dir"]) / name, f"renders/{item.slug}/{r['method']}/{name}", optional=True)
                for r in view.records(item) if r["pass"] == "specular" for name in ("x.exr", "n.exr", "matid.exr")]


class Compare(Plumbing):
    """A node per (method, pass); one task per scene, or a few, by method, when there are fewer
    scenes than ``--jobs``, to keep every worker busy (a scene's comparisons share inputs and work)."""

    def nodes(self, planner, item):
        cfg, g = planner.cfg, planner.get
        pov = {p: g("povray", item.name, pass_name=p) for p in (*PASSES, ID_PASS)}
        aov, ex = g("aovs", item.name), g("extract", item.name)
        for m in cfg.methods:
            for p in PASSES:
                planner.node(self.name, item.name, dict(
                    ref=pov[p].key, test=g("blender", item.name, m).key, exact=g("blender", item.name, "exact").key,
                    aovs=aov.key, ids=pov[ID_PASS].key, pass_name=p, flip=cfg.flip, method=planner.fingerprint(m),
                    code=planner.code(self.name)), m, p,
                    reads=[pov[p], pov[ID_PASS], g("blender", item.name, m), g("blender", item.name, "exact"), aov, ex])

    def tasks(self, planner, items):
        cfg, g = planner.cfg, planner.get
        todo = []
        for s in items:
            mine = [(m, p) for m in cfg.methods for p in PASSES
                    if g(self.name, s.name, m, p) is not None and g(self.name, s.name, m, p).needed]
            if mine:
                todo.append((s, mine))
        chunks = max(1, -(-cfg.jobs // len(todo))) if todo else 1
        for s, items_ in todo:
            methods = list(dict.fromkeys(m for m, _ in items_))
            k = min(chunks, len(methods))
            for c in range(k):
                part = methods[c * len(methods) // k:(c + 1) * len(methods) // k]
                mine = [[m, p] for m, p in items_ if m in part]
                planner.task(self.name, [g(self.name, s.name, m, p).key for m, p in mine], dict(
                    refs={p: planner.ref(g("povray", s.name, pass_name=p)) for p in PASSES
                          if any(q == p for _, q in mine)},
                    renders=[planner.ref(g("blender", s.name, m)) for m in part],
                    exact=planner.ref(g("blender", s.name, "exact")), aovs=planner.ref(g("aovs", s.name)),
                    facts=planner.ref(g("extract", s.name), via="extract:compare_facts"),
                    ids=planner.ref(g("povray", s.name, pass_name=ID_PASS)), items=mine, flip=cfg.flip,
                    scene=s.name), f"{s.name} ({', '.join(part)})")

    def ingest(self, spec, node, result, meta):
        from .compare import item_key

        item = result["results"][item_key(node.method, node.pass_name)]
        if "error" in item:
            return {"error": item["error"]}
        return {"files": item["files"], "meta": {**meta, "method": node.method, "pass": node.pass_name}}

    def account(self, spec, result):
        return {"warmup_s": float(result.get("warmup_s") or 0.0)}  # the comparison workers' one-off start

    def pixels(self, node, files):
        return [(f"{node.method}/{node.pass_name}/flip", "flip.png")] if "flip.png" in files else []

    @staticmethod
    def figures(node) -> dict:
        """The numbers of a cached comparison (its record's fields)."""
        import json

        return json.loads((Path(node.manifest["dir"]) / "metrics.json").read_text())

    @staticmethod
    def shown(entry: Path) -> dict:
        """The images the report shows of a comparison's entry: ``image`` (the method's sRGB
        render), ``heat`` (gain -> heatmap), ``flip`` (FLIP's map, on the passes it ran on)."""
        from ..compare.metrics import HEATMAP_GAINS

        d = Path(entry)
        return {"image": d / "test.png", "heat": {g: d / f"heat_g{g}.png" for g in HEATMAP_GAINS},
                "flip": d / "flip.png"}

    def publish(self, view, item):
        out = []
        for r in view.records(item):
            shown, p = self.shown(r["dir"]), r["pass"]
            out.append(Publish(shown["image"], f"renders/{item.slug}/{r['method']}/{p}_srgb.png"))
            hb = f"heatmaps/{item.slug}/{r['method']}"
            out += [Publish(f, f"{hb}/{p}_g{g}.png") for g, f in shown["heat"].items()]
            out.append(Publish(shown["flip"], f"{hb}/{p}_flip.png", optional=True))
        return out
