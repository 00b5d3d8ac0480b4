"""Stage 5, compare: POV-Ray references and Blender renders (bytes) → metrics and heatmaps (bytes).

One task compares several (method, pass) items of ONE scene (:func:`compare_scene_task`), so what
they share is read and computed once: the references, the object ids and the coverage mask, the
per-light AOVs, exact's specular pass, each method's predicted error (the same for both passes)
and the reference's half of FLIP. Per item: OpenImageIO's comparison with p99 and fail_fraction
(:func:`phong_pipeline.compare.metrics.compare`); the coverage comparison (pixels where the renderers see
different objects, :mod:`phong_approx.core.coverage`) and shading on the others; HDR-FLIP on the
linear beauty pass and LDR-FLIP on its sRGB version (the specular pass alone is not an image anyone
looks at; ``--flip`` chooses); heatmaps at every gain; and the models' *predicted* error
(:func:`phong_pipeline.compare.prediction.prediction_from`): |Σᵢ Kᵢ·(S(xᵢ, n) − 2^xᵢ)| from every light's
x = n·log2(cos γ), eq. (2), weight K and the per-pixel n, beside the measured Blender-vs-exact error.
An item that cannot be compared (an unreadable input) is an error of its own; the others go on.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from phong_approx.core.contract import ID_PASS
from phong_approx.core.untrusted import display_name

from . import TaskFailed, compute_slot, scratch, worker_name
from .extract import write_files
from .povray import pass_files


def _cpu() -> float:
    """CPU time of this thread: a comparison runs on one (OpenImageIO, OpenEXR and FLIP are held to
    one thread in the workers), and the worker's own threads (Dask's messages, the transfers of
    other tasks' bytes) are not its work."""
    return time.thread_time()


def item_key(method: str, pass_name: str) -> str:
    """The name of one (method, pass) item in a :func:`compare_scene_task` result."""
    return f"{method}/{pass_name}"


def method_files(renders, method: str) -> dict:
    """The files of ``method`` in Blender stage results (fresh or loaded from the cache)."""
    for r in renders if isinstance(renders, list | tuple) else [renders]:
        if method in r["methods"]:
            return r["methods"][method]["files"]
    raise TaskFailed(f"no Blender render of {method} among the comparison's inputs")


class _Scene:
    """The scene's inputs of one task, each written and read once, when first needed."""

    def __init__(self, tmp: Path, refs, renders, exact, aovs, ids, facts):
        self.tmp, self.refs, self.renders, self.exact, self.ids, self.facts = tmp, refs, renders, exact, ids, facts
        self.shared = write_files(aovs["shared"]["files"], tmp / "shared")
        self._memo: dict = {}

    def _once(self, key, make):
        if key not in self._memo:
            self._memo[key] = make()
        return self._memo[key]

    def ref(self, p):
        from ..compare import metrics

        return self._once(("ref", p), lambda: metrics.read_image(write_files(
            {f"{p}.exr": pass_files(self.refs[p], p)[f"{p}.exr"]}, self.tmp / f"ref-{p}") / f"{p}.exr"))

    def exposures(self, p):
        """The scales of the exposures the reference ``p`` was merged from (its sidecar), coarsest
        first; None without a sidecar (then no floor is said)."""
        def read():
            side = pass_files(self.refs[p], p).get(f"{p}.json")
            if side is None:
                return None
            meta = json.loads(side)
            return [float(s) for s in meta.get("exposures") or [meta["scale"]]]

        return self._once(("exposures", p), read)

    def test(self, m, p):
        from ..compare import metrics

        def read():
            folder = self.tmp / "test" / m
            if not (folder / f"{p}.exr").is_file():
                write_files(method_files(self.renders if m != "exact" else [self.exact, *self.renders], m), folder)
            return metrics.read_image(folder / f"{p}.exr")

        return self._once(("test", m, p), read)

    def lights(self):
        from ..workers import aov_files

        return self._once("lights", lambda: aov_files.read_light_aovs(self.shared))

    def prepared(self):
        """The scene's part of every method's predicted error (``prediction.prepare``)."""
        from ..compare import prediction

        return self._once("prepared", lambda: prediction.prepare(self.lights(), self.test("exact", "specular")))

    def prediction(self, m):
        from ..compare import prediction

        return self._once(("pred", m), lambda: prediction.prediction_from(
            m, self.lights(), self.test(m, "specular"), self.test("exact", "specular"), self.prepared()))

    def coverage(self):
        """The coverage comparison's mask and counts (method-free), or ``{"coverage_note"}``."""
        return self._once("coverage", self._coverage)

    def _coverage(self):
        import numpy as np
        from phong_approx.core import coverage

        from ..compare import metrics
        from ..workers import aov_files, povray

        if self.ids is None:
            return None
        if not (self.shared / "objid.exr").is_file():
            return {"coverage_note": "no object-id pass in the Blender render"}
        files = pass_files(self.ids, ID_PASS)
        png = write_files({k: files[k] for k in (f"{ID_PASS}.png", f"{ID_PASS}.json")}, self.tmp / "ids") / f"{ID_PASS}.png"
        try:
            ref_ids = coverage.decode_ids(povray.load_image(png), coverage.ID_SCALE)
            test_ids = coverage.decode_ids(metrics.read_image(self.shared / "objid.exr"))
            cov = coverage.coverage(ref_ids, test_ids, self.facts.get("same_geometry"))
            cov = {**cov, "ref_ids": ref_ids, "test_ids": test_ids}
        except ValueError as e:  # anti-aliased ids cannot be decoded: no coverage figure, said so
            return {"coverage_note": str(e)}
        if (self.shared / aov_files.NL).is_file():  # a light in a surface's plane: N·L is rounding noise there
            from phong_approx.core import grazing

            low = aov_files.read_channels(self.shared / aov_files.NL)["NL"] < grazing.EPSILON
            cov["nl_left_out"] = float(np.count_nonzero(low & cov["shading_mask"]) / low.size)
            cov["shading_mask"] = cov["shading_mask"] & ~low
        return cov


    def mat_ids(self):
        """Cycles' material ids (H, W) (``matid.exr``), or None when the render has no such pass."""
        return self._once("matid", self._mat_ids)

    def _mat_ids(self):
        from phong_approx.core import coverage

        from ..compare import metrics

        path = self.shared / "matid.exr"
        if not path.is_file():
            return None
        try:
            return coverage.decode_ids(metrics.read_image(path))
        except ValueError:  # anti-aliased: no material per pixel
            return None

    def scale(self, p) -> float | None:
        """POV-Ray's scale S of pass ``p`` (its sidecar), or None."""
        raw = pass_files(self.refs[p], p).get(f"{p}.json")
        try:
            return float(json.loads(raw)["scale"]) if raw else None
        except (ValueError, KeyError, TypeError):
            return None


def compare_scene_task(refs: dict, renders: list, exact: dict, aovs: dict, facts: dict, ids: dict | None,
                       items: list, flip: str = "hdr,ldr", scene: str = "the scene") -> dict:
    """``{"results": {item_key(m, p): {"metrics", "files"} | {"error"}}, "worker"}`` (module doc).

    ``refs``: the POV-Ray results per pass; ``renders``: Blender stage results holding the items'
    methods (one render or several: the pixels are the same); ``exact``: one holding exact;
    ``aovs``: the scene's per-light AOVs and object ids (``{"shared": {"files"}}``); ``facts``:
    :func:`.extract.compare_facts`; ``ids``: the POV-Ray id pass (PNG and sidecar); ``items``:
    ``[[method, pass], …]``; ``flip``: the ``--flip`` choice (:mod:`phong_pipeline.compare.flip`).
    Each item's ``compare_s`` is its own CPU time plus an equal share of the shared work, so they
    add up to the task's; a beauty item's ``flip_s`` is its share of the one FLIP call. What a
    worker process does once before its first comparison (:func:`phong_pipeline.compare.metrics.warm_up`:
    loading the libraries, the colour maps and the FLIP kernel) is the result's ``warmup_s``.
    One comparison computes at a time per worker process (:func:`.compute_slot`).
    """
    with compute_slot():
        return _compare_scene(refs, renders, exact, aovs, facts, ids, items, flip, scene)


def _compare_scene(refs, renders, exact, aovs, facts, ids, items, flip, scene) -> dict:
    from ..compare import flip as flip_eval
    from ..compare import metrics
    from ..files import clean_json

    t_warm = _cpu()
    metrics.warm_up()  # once per process: not the comparisons' work, reported apart
    t_start = _cpu()
    items = [tuple(i) for i in items]
    out: dict = {}
    own: dict = {}
    with scratch("pa-compare-") as tmp:
        sc = _Scene(Path(tmp), refs, renders, exact, aovs, ids, facts)
        flips: dict = {}
        beauty = [m for m, p in items if p == "beauty"]
        passes = flip_eval.parse_choice(flip)
        if beauty:
            tests = {}
            for m in beauty:  # an unreadable image fails its own item only (below)
                try:
                    tests[m] = sc.test(m, "beauty")
                except (OSError, ValueError, TaskFailed) as e:
                    flips[m] = {"error": str(e)}
            try:
                t0 = _cpu()
                got = metrics.flip_pairs(sc.ref("beauty"), tests, passes=passes, threads=1) if tests else {}
                for f in got.values():
                    f["flip_s"] = (_cpu() - t0) / len(got)  # FLIP's share, for the benchmark
                flips.update(got)
            except (OSError, ValueError, TaskFailed) as e:  # e.g. the reference: every beauty item says so
                flips.update({m: {"error": str(e)} for m in tests})
        for m, p in items:
            t0 = _cpu()
            try:
                res, files = _compare_one(sc, m, p, flips.get(m) if p == "beauty" else None)
            except (OSError, ValueError, TaskFailed) as e:
                out[item_key(m, p)] = {"error": f"comparing {m} ({p}) on {display_name(scene)}: {e}"}
                continue
            own[(m, p)] = _cpu() - t0
            out[item_key(m, p)] = {"metrics": res, "files": files}
        shared = (_cpu() - t_start - sum(own.values())) / max(len(own), 1)
        for (m, p), cpu in own.items():
            r = out[item_key(m, p)]
            r["metrics"]["compare_s"] = cpu + shared
            r["files"]["metrics.json"] = (json.dumps(clean_json(r["metrics"]), indent=1) + "\n").encode()
    return {"results": out, "worker": worker_name(), "warmup_s": t_start - t_warm}


def _compare_one(sc: _Scene, m: str, p: str, flip: dict | None) -> tuple[dict, dict]:
    from phong_approx.core import coverage

    from ..compare import metrics, prediction
    from ..workers import povray

    out = sc.tmp / "out" / m / p
    out.mkdir(parents=True)
    ref_img, test = sc.ref(p), sc.test(m, p)
    res, err, diff = metrics.compare_and_error(ref_img, test)
    cov = sc.coverage()
    mask = cov["shading_mask"] if cov is not None and "mask" in cov else None
    # what POV-Ray's 16-bit steps alone add, on the pixels of the shading figure
    scales = sc.exposures(p)
    res["quant_floor"] = None if scales is None else povray.quantisation_floor(ref_img[:, :, :3], scales, mask)
    if mask is not None:
        sh = coverage.shading_of_diff(diff, mask)
        res.update({"coverage_mismatch": cov["coverage_mismatch"], "hit_fraction": cov["hit_fraction"],
                    "coverage_kinds": {k: cov[k] for k in ("ref_only", "test_only", "different")},
                    "shading_mean_abs": sh["mean_abs"], "shading_max_abs": sh["max_abs"],
                    "shading_fail_fraction": sh["fail_fraction"], "nl_left_out": cov.get("nl_left_out")})
        res.update(_breakdown(sc, p, diff, ref_img, cov))
        if p == "specular":
            res["by_material_vs_exact"] = _vs_exact(sc, m, test, cov)
    elif cov is not None:
        res.update(cov)
    if flip is not None:
        if "error" in flip:
            raise TaskFailed(f"FLIP: {flip['error']}")
        res.update({k: flip[k] for k in ("flip_mean", "flip_median", "flip_ldr_mean", "flip_ldr_median", "flip_s")})
        if flip.get("map") is not None:
            metrics.write_colour_map(out / "flip.png", flip["map"], metrics.FLIP_PALETTE)
    for g in metrics.HEATMAP_GAINS:
        metrics.write_colour_map(out / f"heat_g{g}.png", err * g)
    metrics.write_preview(out / "test.png", test)
    # measured against predicted: the models core at every light's x and the pixel's n, eq. (2)
    prep = sc.prepared()
    res["by_x"] = prediction.error_by_x(None, err, binned=prep["x_bins"])  # the first light's x, for the error-by-x plot
    res["by_n"] = _max_by_n(prep["n_bins"], err)
    res.update(sc.prediction(m))
    return res, {f.name: f.read_bytes() for f in sorted(out.iterdir())}


def _breakdown(sc: _Scene, p: str, diff, ref_img, cov: dict) -> dict:
    """The item's shading and coverage split by object and by material (``core.breakdown``), each
    object row with what is known of it (``facts``; the quantisation floor on its pixels). The
    pixels' grouping by object is the scene's, made once for all its items."""
    from phong_approx.core import breakdown

    table = sc.facts.get("objects") or {}
    mats = sc.mat_ids()
    lay = sc._once("layout", lambda: breakdown.layout(cov["ref_ids"], cov["shading_mask"], mats))
    planes = breakdown.diff_planes(diff)
    by_o, by_m = breakdown.shading_split(planes, cov["ref_ids"], cov["shading_mask"], table, mats, lay=lay)
    cby_o, cby_m = breakdown.coverage_split(planes, cov["ref_ids"], cov["test_ids"], cov["mask"], table, mats)
    scale = sc.scale(p)
    floors = sc._once(("floor", p), lambda: _floors(lay, ref_img, scale))
    for rows, shading in ((by_o, True), (cby_o, False)):
        for r in rows:
            if r["object_id"] is None or r["object_id"] == 0:
                continue
            known = (table.get("objects", {}).get(str(r["object_id"])) or {}).get("facts", [])
            facts = [*known, *(sc.facts.get("scene_facts") or [])]
            if shading and r["object_id"] in floors:
                q = breakdown.quantisation_fact(r["mean_abs"], floors[r["object_id"]])
                if q:
                    facts.append(q)
            r["facts"] = facts
    return {"by_object": by_o, "by_material": by_m, "coverage_by_object": cby_o, "coverage_by_material": cby_m}


def _vs_exact(sc: _Scene, m: str, test, cov: dict) -> list:
    """The method's own error by material: |method − exact|, both rendered by Cycles from the same
    samples (so the renderers' difference, the baseline's business, is not in it), on the shading
    pixels of each material (``core.breakdown.shading_split``'s material rows)."""
    import numpy as np
    from phong_approx.core import breakdown

    exact = sc.test("exact", "specular")
    diff = np.abs(np.asarray(test, np.float64)[:, :, :3] - np.asarray(exact, np.float64)[:, :, :3])
    mats = sc.mat_ids()
    lay = sc._once("layout", lambda: breakdown.layout(cov["ref_ids"], cov["shading_mask"], mats))
    return breakdown.shading_split(diff, cov["ref_ids"], cov["shading_mask"], sc.facts.get("objects") or {},
                                   mats, lay=lay)[1]


def _floors(lay: dict, ref_img, scale: float | None) -> dict:
    """{object id: the mean abs POV-Ray's 16-bit output alone adds on its shading pixels}
    (``workers.povray.quantisation_floor`` per object: step/4 times the fraction of its channel
    values above 0); empty without the pass's scale."""
    import numpy as np
    from phong_approx.core import breakdown

    if not scale:
        return {}
    ref = np.asarray(ref_img)
    ref = ref[:, :, :3] if ref.ndim == 3 else ref[:, :, None]
    positive = np.count_nonzero(ref > 0, axis=2)
    out: dict = {}
    for o, n, k in zip(lay["oid"], lay["counts"], breakdown.group_sums(lay, positive), strict=True):
        acc = out.setdefault(o, [0, 0.0])
        acc[0] += n
        acc[1] += k
    return {o: scale / 65535.0 / 4.0 * k / (ref.shape[2] * n) for o, (n, k) in out.items() if n}


def _max_by_n(binned: dict, err) -> dict:
    """The largest per-pixel error per phong_size n (``binned``: ``prediction.n_bins`` of the per-pixel
    n AOV; n ≤ 0 is the background), for the report's error-against-n plot on every scene, whatever
    mix of n it has."""
    import numpy as np

    worst = np.zeros(binned["values"].size)
    np.maximum.at(worst, binned["inv"], np.asarray(err, dtype=np.float64)[binned["sel"]])
    return {"n": binned["values"].tolist(), "max_abs": worst.tolist()}
