"""Where a difference is: one comparison's error split by object and by material. Pure numpy.

The comparison's id images (:mod:`.coverage`: POV-Ray's "id" pass and Cycles' "objid" AOV) say
which object each pixel shows; Cycles' "matid" AOV (:mod:`phong_approx.blender.object_id`) says
which material, per face (a per-face material is counted on the pixels of its faces). Two splits:

* :func:`shading_split` — the shading figure (|test − ref| on the pixels where both renderers show
  the same object, background included) by object and by material. Each row:
  ``{"object", "material", "object_id", "pixels", "mean_abs", "max_abs", "share"}``; ``share`` is
  the row's part of the summed absolute difference (shares add up to 1; all 0 when nothing differs).
  An object showing several materials (per-face) names the one holding most of its difference in
  ``material`` and all of them, in that order, in ``materials``. A material row also has ``n``
  (its phong_size, from the table; None when not known) and ``p99_abs``: the 99th percentile of the
  per-pixel largest channel difference over its pixels (what a few stray pixels do not decide).
* :func:`coverage_split` — the coverage mismatch (pixels where the renderers show different
  objects) by object and by material, both ways: ``povray_only`` (the object is seen by POV-Ray
  and not by Cycles on that many pixels) and ``blender_only``; ``pixels`` is their sum and
  ``share`` its part of all such attributions (a pixel where both show different objects counts for
  each of the two); ``mean_abs``/``max_abs`` are the image difference on those pixels.

Rows are sorted by share, biggest first; after :data:`TOP` rows the rest is one row named
:data:`OTHER` (``object_id`` None, ``count``: how many rows it holds), so records stay small.

``table`` names the ids (:func:`object_table`, from the scene document): ``{"objects": {id:
{"name", "materials", "facts"}}, "materials": {material id: name}, "exponents": {name: phong_size}}``
(keys as strings, as in JSON).
:func:`quantisation_fact` is the one fact a comparison adds: an object whose pixels differ by no more
than POV-Ray's 16-bit output alone does (the floor of
:func:`phong_pipeline.workers.povray.quantisation_floor`, on its pixels).
"""

from __future__ import annotations

import numpy as np

from .contract import MATERIAL_ID_BITS, material_id

TOP = 20
OTHER = "(other)"
BACKGROUND = "(background)"
NO_MATERIAL_PASS = "(not known: no material pass)"
SEVERAL = "(per face: not known where Cycles misses the object)"
DEFAULT_NAME = "(default)"  # the default material of an empty slot (a material record without a name)
FLOOR_FACTOR = 2.0
def object_table(meta: dict) -> dict:
    """The names of a scene document's object and material ids (module doc) with each object's
    materials in use and ``facts``: its ``object_facts`` records (the extraction's,
    :func:`phong_approx.core.object_facts.describe`), or its ``sources`` alone. Reads the small
    part of the document (scene.json) only."""
    objects: dict = {}
    for src in meta.get("sources") or []:
        objects.setdefault(str(int(src["object_id"])), {"name": src["name"], "materials": [], "facts": []})
    for rec in meta.get("object_facts") or []:  # the extraction's, and the objects it left out
        objects[str(int(rec["object_id"]))] = {"name": rec["name"], "materials": list(rec.get("materials") or []),
                                               "facts": list(rec.get("facts") or [])}
    names, exps = {}, {}
    for m in meta.get("materials") or []:
        names[str(int(material_id(m.get("name"))))] = m.get("name") or DEFAULT_NAME
        if isinstance(m.get("phong_size"), int | float):
            exps[m.get("name") or DEFAULT_NAME] = float(m["phong_size"])
    return {"objects": objects, "materials": names, "exponents": exps}


def quantisation_fact(mean_abs: float, floor: float) -> str | None:
    """The statement when an object's mean abs difference is within :data:`FLOOR_FACTOR` of the
    16-bit quantisation floor of the reference on its pixels (``floor``), else None."""
    if floor > 0 and mean_abs <= FLOOR_FACTOR * floor:
        return (f"its pixels sit at the quantisation floor: mean abs {mean_abs:.2e} is within {FLOOR_FACTOR:g}× "
                f"of what POV-Ray's 16-bit output alone gives there ({floor:.2e})")
    return None


def _name(table: dict, oid: int) -> str:
    if oid == 0:
        return BACKGROUND
    o = (table or {}).get("objects", {}).get(str(int(oid)))
    return o["name"] if o else f"(object id {int(oid)})"


def _single_material(table: dict, oid: int) -> str | None:
    o = (table or {}).get("objects", {}).get(str(int(oid)))
    if not o or not o.get("materials"):
        return None
    return o["materials"][0] if len(o["materials"]) == 1 else None


def _mat_name(table: dict, mid: int) -> str:
    return (table or {}).get("materials", {}).get(str(int(mid))) or f"(material id {int(mid)})"


def _groups(keys: np.ndarray, total: np.ndarray, worst: np.ndarray, channels: int):
    """Per distinct key: (key, pixels, sum, max) of the pixels' summed and largest channel difference
    (for the few pixels of a coverage mismatch; the shading pixels use :func:`layout`)."""
    if keys.size == 0:
        return []
    order = np.argsort(keys, kind="stable")
    k = keys[order]
    starts = np.concatenate([[0], np.nonzero(k[1:] != k[:-1])[0] + 1])
    counts = np.diff(np.concatenate([starts, [k.size]]))
    sums = np.add.reduceat(total[order].astype(np.float64), starts)
    maxs = np.maximum.reduceat(worst[order].astype(np.float64), starts)
    return list(zip(k[starts].tolist(), counts.tolist(), sums.tolist(), maxs.tolist(), strict=True))


def _bounded(rows: list, top: int, shares_of) -> list:
    """``rows`` sorted by share (then pixels), the rest past ``top`` as one :data:`OTHER` row."""
    rows.sort(key=lambda r: (-r["share"], -r["pixels"], str(r["object"] if "object" in r else r["material"])))
    if len(rows) <= top + 1:
        return rows
    rest, rows = rows[top:], rows[:top]
    other = shares_of(rest)
    other["count"] = len(rest)
    return [*rows, other]


def diff_planes(diff):
    """(per-pixel sum over the channels, per-pixel largest channel, channels) of |test − ref|
    (H, W, C): what both splits reduce (computed once per comparison)."""
    if isinstance(diff, tuple):
        return diff
    d = np.asarray(diff)
    if d.ndim == 2:
        d = d[:, :, None]
    c = d.shape[2]
    total = d[:, :, 0].astype(np.float64) if c == 1 else d.sum(axis=2, dtype=np.float64)
    return total, d.max(axis=2), c


PAIR_SHIFT = MATERIAL_ID_BITS + 1


def layout(ids, mask, mat_ids=None) -> dict:
    """The shading pixels grouped by (object, material), sorted once: the same for every
    comparison of a scene (its ids and mask), so each comparison only gathers and sums."""
    mask = np.asarray(mask, dtype=bool)
    where = np.flatnonzero(mask)
    oid = np.asarray(ids, dtype=np.int64).ravel()[where]
    mid = np.zeros_like(oid) if mat_ids is None else \
        np.where(oid == 0, 0, np.asarray(mat_ids, dtype=np.int64).ravel()[where])
    key = (oid << PAIR_SHIFT) | mid
    order = np.argsort(key, kind="stable")
    k = key[order]
    starts = np.concatenate([[0], np.nonzero(k[1:] != k[:-1])[0] + 1]) if k.size else np.zeros(0, np.int64)
    heads = k[starts]
    return {"index": where[order], "starts": starts, "oid": (heads >> PAIR_SHIFT).tolist(),
            "mid": (heads & ((1 << PAIR_SHIFT) - 1)).tolist(),
            "counts": np.diff(np.concatenate([starts, [k.size]])).tolist(), "mats": mat_ids is not None}


def group_sums(lay: dict, values) -> list:
    """Per (object, material) group of ``lay``: the sum of ``values`` (H, W) over its pixels."""
    if not lay["counts"]:
        return []
    return np.add.reduceat(np.asarray(values, dtype=np.float64).ravel()[lay["index"]], lay["starts"]).tolist()


def shading_split(diff, ids, mask, table: dict | None = None, mat_ids=None, top: int = TOP,
                  lay: dict | None = None) -> tuple[list, list]:
    """(by_object, by_material) of the shading difference (module doc). ``diff``: |test − ref| per
    channel (H, W, C) (or its :func:`diff_planes`); ``ids``: the object ids (H, W); ``mask``: the
    shading pixels; ``mat_ids``: Cycles' material ids (H, W) or None (then an object's material is
    its only one, if it has one); ``lay``: their :func:`layout`, when the caller keeps it."""
    total, worst, c = diff_planes(diff)
    lay = layout(ids, mask, mat_ids) if lay is None else lay
    if lay["counts"]:
        sums = np.add.reduceat(total.ravel()[lay["index"]], lay["starts"]).tolist()
        maxs = np.maximum.reduceat(worst.ravel()[lay["index"]].astype(np.float64), lay["starts"]).tolist()
    else:
        sums, maxs = [], []
    whole = float(sum(sums))

    def share(s):
        return s / whole if whole > 0 else 0.0

    def row(label_key, label, oid_, material, n, s, mx):
        return {label_key: label, **({"material": material} if label_key == "object" else {}),
                "object_id": oid_, "pixels": int(n), "mean_abs": s / (c * n) if n else 0.0,
                "max_abs": float(mx), "share": share(s)}

    objects: dict = {}  # object id → [pixels, sum, max, [(sum, pixels, material id), …]]
    materials: dict = {}  # material name → [pixels, sum, max, [group index, …]]
    for g, (o, m, n, s_, mx) in enumerate(zip(lay["oid"], lay["mid"], lay["counts"], sums, maxs, strict=True)):
        acc = objects.setdefault(o, [0, 0.0, 0.0, []])
        acc[0] += n
        acc[1] += s_
        acc[2] = max(acc[2], mx)
        acc[3].append((s_, n, m))
        name = BACKGROUND if o == 0 else _mat_name(table, m) if lay["mats"] else \
            (_single_material(table, o) or NO_MATERIAL_PASS)
        macc = materials.setdefault(name, [0, 0.0, 0.0, []])
        macc[0] += n
        macc[1] += s_
        macc[2] = max(macc[2], mx)
        macc[3].append(g)
    by_object = []
    for o, (n, s_, mx, parts) in objects.items():
        names = []
        if o == 0:
            material = None
        elif lay["mats"]:  # the material holding most of the object's difference first
            names = [_mat_name(table, m) for _s, _n, m in sorted(parts, key=lambda x: (-x[0], -x[1]))]
            material = names[0]
        else:
            material = _single_material(table, o) or NO_MATERIAL_PASS
        by_object.append(row("object", _name(table, o), int(o), material, n, s_, mx))
        if len(names) > 1:
            by_object[-1]["materials"] = names[:TOP]

    def other(rest):
        n = sum(r["pixels"] for r in rest)
        s_ = sum(r["mean_abs"] * c * r["pixels"] for r in rest)
        return row("object", OTHER, None, None, n, s_, max(r["max_abs"] for r in rest))

    exps = (table or {}).get("exponents") or {}
    mat_rows = [{"material": name, "object_id": None, "pixels": int(n), "mean_abs": s_ / (c * n) if n else 0.0,
                 "max_abs": float(mx), "p99_abs": _p99(worst, lay, groups), "n": exps.get(name), "share": share(s_)}
                for name, (n, s_, mx, groups) in materials.items()]

    def other_m(rest):
        n = sum(r["pixels"] for r in rest)
        s_ = sum(r["mean_abs"] * c * r["pixels"] for r in rest)
        return {"material": OTHER, "object_id": None, "pixels": n, "mean_abs": s_ / (c * n) if n else 0.0,
                "max_abs": max(r["max_abs"] for r in rest), "p99_abs": None, "n": None, "share": share(s_)}

    return _bounded(by_object, top, other), _bounded(mat_rows, top, other_m)


def _p99(worst, lay: dict, groups: list) -> float:
    """The 99th percentile (linear interpolation) of ``worst`` over the pixels of ``lay``'s ``groups``."""
    ends = [*lay["starts"][1:].tolist(), len(lay["index"])]
    idx = np.concatenate([lay["index"][lay["starts"][g]:ends[g]] for g in groups])
    return float(np.percentile(np.asarray(worst, dtype=np.float64).ravel()[idx], 99)) if idx.size else 0.0


def coverage_split(diff, ref_ids, test_ids, agree, table: dict | None = None, mat_ids=None,
                   top: int = TOP) -> tuple[list, list]:
    """(by_object, by_material) of the coverage mismatch, both ways (module doc). ``agree``: the
    coverage comparison's mask (ids equal once duplicates are merged); ``ref_ids`` POV-Ray's,
    ``test_ids`` and ``mat_ids`` Cycles'. A pixel POV-Ray alone shows gets its object's material
    when the object has one (Cycles' material pass does not reach it), else :data:`SEVERAL`."""
    total, worst, c = diff_planes(diff)
    bad = ~np.asarray(agree, dtype=bool)
    ref = np.asarray(ref_ids, dtype=np.int64)[bad]
    test = np.asarray(test_ids, dtype=np.int64)[bad]
    t, w = total[bad], worst[bad]
    mid = None if mat_ids is None else np.asarray(mat_ids, dtype=np.int64)[bad]
    # attributions: (object, way, material label, pixel index)
    pov = np.nonzero((ref != 0) & (ref != test))[0]
    ble = np.nonzero((test != 0) & (ref != test))[0]
    whole = len(pov) + len(ble)
    objs: dict = {}
    mats: dict = {}

    def add(store, key, way, n, s, mx, extra=None):
        acc = store.setdefault(key, {"povray_only": 0, "blender_only": 0, "sum": 0.0, "px": 0, "max": 0.0,
                                     "extra": extra})
        acc[way] += n
        acc["sum"] += s
        acc["px"] += n
        acc["max"] = max(acc["max"], mx)

    for o, n, s, mx in _groups(ref[pov], t[pov], w[pov], c):
        mat = _single_material(table, o) or SEVERAL
        add(objs, o, "povray_only", n, s, mx, mat)
        add(mats, mat, "povray_only", n, s, mx)
    if mid is not None:
        key = test[ble] * (1 << (MATERIAL_ID_BITS + 1)) + mid[ble]
        for k, n, s, mx in _groups(key, t[ble], w[ble], c):
            o, m = k >> (MATERIAL_ID_BITS + 1), k & ((1 << (MATERIAL_ID_BITS + 1)) - 1)
            add(objs, o, "blender_only", n, s, mx, _mat_name(table, m))
            add(mats, _mat_name(table, m), "blender_only", n, s, mx)
    else:
        for o, n, s, mx in _groups(test[ble], t[ble], w[ble], c):
            mat = _single_material(table, o) or NO_MATERIAL_PASS
            add(objs, o, "blender_only", n, s, mx, mat)
            add(mats, mat, "blender_only", n, s, mx)

    def row(acc):
        n = acc["povray_only"] + acc["blender_only"]
        return {"pixels": n, "povray_only": acc["povray_only"], "blender_only": acc["blender_only"],
                "mean_abs": acc["sum"] / (c * acc["px"]) if acc["px"] else 0.0, "max_abs": float(acc["max"]),
                "share": n / whole if whole else 0.0}

    def other(label_key):
        def make(rest):
            acc = {"povray_only": sum(r["povray_only"] for r in rest), "blender_only": sum(r["blender_only"] for r in rest),
                   "sum": sum(r["mean_abs"] * c * r["pixels"] for r in rest), "px": sum(r["pixels"] for r in rest),
                   "max": max(r["max_abs"] for r in rest)}
            return {label_key: OTHER, **({"material": None} if label_key == "object" else {}), "object_id": None,
                    **row(acc)}
        return make

    by_object = _bounded([{"object": _name(table, o), "material": acc["extra"], "object_id": int(o), **row(acc)}
                          for o, acc in objs.items()], top, other("object"))
    by_material = _bounded([{"material": m, "object_id": None, **row(acc)} for m, acc in mats.items()],
                           top, other("material"))
    return by_object, by_material
