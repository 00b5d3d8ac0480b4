"""Where a difference is: one comparison's error split by object and by material. Pure numpy.

The comparison's id images (:mod:`.coverage`: POV-Ray's "id" pass and Cycles' "objid" AOV) say
which object each pixel shows; Cycles' "matid" AOV (:mod:`phong_approx.blender.object_id`) says
which material, per face (a per-face material is counted on the pixels of its faces). Two splits:

* :func:`shading_split` — the shading figure (|test − ref| on the pixels where both renderers show
  the same object, background included) by object and by material. Each row:
  ``{"object", "material", "object_id", "pixels", "mean_abs", "max_abs", "share"}``; ``share`` is
  the row's part of the summed absolute difference (shares add up to 1; all 0 when nothing differs).
  An object showing several materials (per-face) names the one holding most of its difference in
  ``material`` and all of them, in that order, in ``materials``.
* :func:`coverage_split` — the coverage mismatch (pixels where the renderers show different
  objects) by object and by material, both ways: ``povray_only`` (the object is seen by POV-Ray
  and not by Cycles on that many pixels) and ``blender_only``; ``pixels`` is their sum and
  ``share`` its part of all such attributions (a pixel where both show different objects counts for
  each of the two); ``mean_abs``/``max_abs`` are the image difference on those pixels.

Rows are sorted by share, biggest first; after :data:`TOP` rows the rest is one row named
:data:`OTHER` (``object_id`` None, ``count``: how many rows it holds), so records stay small.

``table`` names the ids (:func:`object_table`, from the scene document): ``{"objects": {id:
{"name", "materials", "facts"}}, "materials": {material id: name}}`` (keys as strings, as in JSON).
"""

from __future__ import annotations

import numpy as np

from .contract import MATERIAL_ID_BITS, material_id

TOP = 20
OTHER = "(other)"
BACKGROUND = "(background)"
NO_MATERIAL_PASS = "(not known: no material pass)"
SEVERAL = "(per face: not known where Cycles misses the object)"
def object_table(doc: dict) -> dict:
    """The names of a scene document's object and material ids (module doc), with each object's
    ``facts`` (the document's ``object_facts`` records, extraction's) and its materials in use."""
    from .scene_desc import face_materials, mesh

    mats = doc.get("materials") or []
    objects: dict = {}
    used: dict = {}
    for m, s, b in zip(np.asarray(doc.get("instance_mesh", [])).tolist(),
                       np.asarray(doc.get("instance_source", [])).tolist(),
                       np.asarray(doc.get("instance_binding", [])).tolist(), strict=True):
        src = doc["sources"][int(s)]
        key = (int(m), int(b))
        if key not in used:
            used[key] = sorted({int(i) for i in np.unique(face_materials(doc, mesh(doc, int(m))["slots"], int(b)))})
        o = objects.setdefault(str(int(src["object_id"])), {"name": src["name"], "materials": set(), "facts": []})
        o["materials"].update(used[key])
    for o in objects.values():
        o["materials"] = [mats[i].get("name") or "(default)" for i in sorted(o["materials"]) if i < len(mats)]
    for rec in doc.get("object_facts") or []:  # extraction's facts, and the objects it left out
        o = objects.setdefault(str(int(rec["object_id"])), {"name": rec["name"], "materials": [], "facts": []})
        o["facts"] = list(dict.fromkeys([*o["facts"], *rec.get("facts", [])]))
    by_id = {}
    for m in mats:
        by_id[str(int(m.get("material_id") or material_id(m.get("name"))))] = m.get("name") or "(default)"
    return {"objects": objects, "materials": by_id}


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
    """Per distinct key: (key, pixels, sum, max) of the pixels' summed and largest channel difference."""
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


def _diff_planes(diff):
    d = np.asarray(diff)
    if d.ndim == 2:
        d = d[:, :, None]
    c = d.shape[2]
    total = d[:, :, 0].astype(np.float64) if c == 1 else d.sum(axis=2, dtype=np.float64)
    return total, d.max(axis=2), c


def shading_split(diff, ids, mask, table: dict | None = None, mat_ids=None, top: int = TOP) -> tuple[list, list]:
    """(by_object, by_material) of the shading difference (module doc). ``diff``: |test − ref| per
    channel (H, W, C); ``ids``: the object ids (H, W); ``mask``: the shading pixels; ``mat_ids``:
    Cycles' material ids (H, W) or None (then an object's material is its only one, if it has one)."""
    total, worst, c = _diff_planes(diff)
    mask = np.asarray(mask, dtype=bool)
    ids = np.asarray(ids, dtype=np.int64)
    t, w, oid = total[mask], worst[mask], ids[mask]
    whole = float(t.sum())

    def share(s):
        return s / whole if whole > 0 else 0.0

    def row(label_key, label, oid_, material, n, s, mx):
        return {label_key: label, **({"material": material} if label_key == "object" else {}),
                "object_id": oid_, "pixels": int(n), "mean_abs": s / (c * n) if n else 0.0,
                "max_abs": float(mx), "share": share(s)}

    if mat_ids is not None:
        mid = np.asarray(mat_ids, dtype=np.int64)[mask]
        mid = np.where(oid == 0, 0, mid)
    else:
        mid = None
    # per (object, material): each object's main material and the material rows
    pair_rows, main = [], {}
    if mid is not None:
        key = oid * (1 << (MATERIAL_ID_BITS + 1)) + mid
        for k, n, s, mx in _groups(key, t, w, c):
            o, m = k >> (MATERIAL_ID_BITS + 1), k & ((1 << (MATERIAL_ID_BITS + 1)) - 1)
            pair_rows.append((o, m, n, s, mx))
            main.setdefault(o, []).append((s, n, m))
    by_object = []
    for o, n, s, mx in _groups(oid, t, w, c):
        if o == 0:
            material = None
        elif mid is not None:  # the material holding most of the object's difference first
            names = [_mat_name(table, m_) for _s, _n, m_ in sorted(main[o], key=lambda x: (-x[0], -x[1]))]
            material = names[0]
        else:
            material = _single_material(table, o) or NO_MATERIAL_PASS
        by_object.append(row("object", _name(table, o), int(o), material, n, s, mx))
        if o and mid is not None and len(names) > 1:
            by_object[-1]["materials"] = names[:TOP]

    def other(rest, label_key="object"):
        n = sum(r["pixels"] for r in rest)
        s = sum(r["mean_abs"] * c * r["pixels"] for r in rest)
        return row(label_key, OTHER, None, None, n, s, max(r["max_abs"] for r in rest))

    by_object = _bounded(by_object, top, other)
    by_material: dict = {}
    if mid is not None:
        for o, m, n, s, mx in pair_rows:
            name = BACKGROUND if o == 0 else _mat_name(table, m)
            acc = by_material.setdefault(name, [0, 0.0, 0.0])
            acc[0] += n
            acc[1] += s
            acc[2] = max(acc[2], mx)
    else:
        for o, n, s, mx in _groups(oid, t, w, c):
            name = BACKGROUND if o == 0 else (_single_material(table, o) or NO_MATERIAL_PASS)
            acc = by_material.setdefault(name, [0, 0.0, 0.0])
            acc[0] += n
            acc[1] += s
            acc[2] = max(acc[2], mx)
    mat_rows = [{"material": name, "object_id": None, "pixels": int(n), "mean_abs": s / (c * n) if n else 0.0,
                 "max_abs": float(mx), "share": share(s)} for name, (n, s, mx) in by_material.items()]

    def other_m(rest):
        n = sum(r["pixels"] for r in rest)
        s = sum(r["mean_abs"] * c * r["pixels"] for r in rest)
        return {"material": OTHER, "object_id": None, "pixels": n, "mean_abs": s / (c * n) if n else 0.0,
                "max_abs": max(r["max_abs"] for r in rest), "share": share(s)}

    return by_object, _bounded(mat_rows, top, other_m)


def coverage_split(diff, ref_ids, test_ids, agree, table: dict | None = None, mat_ids=None,
                   top: int = TOP) -> tuple[list, list]:
    """(by_object, by_material) of the coverage mismatch, both ways (module doc). ``agree``: the
    coverage comparison's mask (ids equal once duplicates are merged); ``ref_ids`` POV-Ray's,
    ``test_ids`` and ``mat_ids`` Cycles'. A pixel POV-Ray alone shows gets its object's material
    when the object has one (Cycles' material pass does not reach it), else :data:`SEVERAL`."""
    total, worst, c = _diff_planes(diff)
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
