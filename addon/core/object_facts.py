"""Facts of a scene that can explain where the renderers differ, from its document alone. Pure numpy.

The comparison's breakdown (:mod:`.breakdown`) names, with each object holding much of a
difference, what is known about it: statements of fact, never guesses. Some come from the
extraction (the document's ``object_facts`` records: corner-domain normals, material-less modifier
geometry, adaptive subdivision, left out of the export); these are computed from the document:

* :func:`lights_in_planes` — a light that lies in the plane of some of an object's faces (to
  :data:`PLANE_TOL` of the scene's extent): those faces are lit at grazing incidence, N·L = 0, where
  the two renderers' rounding decides lit or unlit;
* :func:`scene_facts` — facts of the whole scene (the automatic key light);
* :func:`describe` — the document's ``object_facts`` records: per object its name, id, materials
  in use and facts (the extraction's with the lights in its planes), and the objects left out.
"""

from __future__ import annotations

import numpy as np

PLANE_TOL = 1e-5  # of the scene's extent
MAX_TRIANGLES = 2_000_000  # past this many (after instancing) the light-plane test is not made
AUTOMATIC_LIGHT = "the scene is lit by the automatic key light (the file has no light the comparison takes)"


def _light_points(doc: dict) -> list[tuple[str, np.ndarray]]:
    """(light name, location) of every light with a position (sub-lights of an area light: its
    cells, named by their light), once per distinct location."""
    out, seen = [], set()
    for rec in doc.get("lights") or []:
        if rec.get("location") is None:
            continue
        loc = np.asarray(rec["location"], dtype=np.float64)
        name = str(rec.get("light") or rec.get("name"))
        key = (name, tuple(np.round(loc, 9).tolist()))
        if key not in seen:
            seen.add(key)
            out.append((name, loc))
    return out


def lights_in_planes(doc: dict) -> dict:
    """{object id (str): [fact, …]}: each light that lies in the plane of some of the object's faces."""
    from .scene_desc import mesh, triangle_count

    lights = _light_points(doc)
    if not lights or triangle_count(doc) > MAX_TRIANGLES:
        return {}
    verts = np.asarray(doc["mesh_vertices"], dtype=np.float64)
    scale = max(1.0, float(np.max(np.abs(verts))) if verts.size else 0.0)
    for _, p in lights:
        scale = max(scale, float(np.max(np.abs(p))))
    tol = PLANE_TOL * scale
    pts = [p for _, p in lights]
    found: dict = {}
    mats = np.asarray(doc["instance_matrix"], dtype=np.float64)
    for i, (m, s) in enumerate(zip(np.asarray(doc["instance_mesh"]).tolist(),
                                   np.asarray(doc["instance_source"]).tolist(), strict=True)):
        g = mesh(doc, int(m))
        v = np.asarray(g["vertices"], np.float64) @ mats[i][:, :3].T + mats[i][:, 3]
        tri = v[np.asarray(g["faces"], dtype=np.int64)]
        if not len(tri):
            continue
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(n, axis=1)
        ok = length > 1e-300
        n = n[ok] / length[ok, None]
        p0 = tri[ok, 0]
        oid = str(int(doc["sources"][int(s)]["object_id"]))
        for li in range(len(pts)):
            k = int(np.count_nonzero(np.abs(np.einsum("tc,tc->t", n, pts[li] - p0)) <= tol))
            if not k:
                continue
            fact = f"light {lights[li][0]!r} lies in the plane of {k} of its triangles (lit at grazing incidence there)"
            got = found.setdefault(oid, [])
            if not any(f.startswith(f"light {lights[li][0]!r} ") for f in got):
                got.append(fact)
    return found


def scene_facts(doc: dict) -> list[str]:
    """Facts of the whole scene that bear on every object."""
    c = doc.get("compared") or {}
    return [AUTOMATIC_LIGHT] if c.get("automatic_light") else []


def object_materials(doc: dict) -> dict:
    """{object id: sorted names of the materials its faces use} (the default material: "(default)")."""
    from .scene_desc import face_materials, mesh

    mats = doc.get("materials") or []
    used: dict = {}
    out: dict = {}
    for m, s, b in zip(np.asarray(doc["instance_mesh"]).tolist(), np.asarray(doc["instance_source"]).tolist(),
                       np.asarray(doc["instance_binding"]).tolist(), strict=True):
        if (m, b) not in used:
            used[(m, b)] = {int(i) for i in np.unique(face_materials(doc, mesh(doc, int(m))["slots"], int(b)))}
        out.setdefault(int(doc["sources"][int(s)]["object_id"]), set()).update(used[(m, b)])
    return {o: sorted({mats[i].get("name") or "(default)" for i in got if i < len(mats)}) for o, got in out.items()}


def describe(doc: dict, facts: dict | None = None, ids: dict | None = None) -> list[dict]:
    """``[{"name", "object_id", "materials", "facts"}]``, one per object of the document's
    ``sources`` and per object left out with facts of its own. ``facts``: {object name: [fact, …]}
    (the extraction's); ``ids``: {object name: id} for the objects not in ``sources``."""
    facts = facts or {}
    mats = object_materials(doc)
    planes = lights_in_planes(doc)
    out, seen = [], set()
    for src in doc.get("sources") or []:
        oid = int(src["object_id"])
        if oid in seen:
            continue
        seen.add(oid)
        out.append({"name": src["name"], "object_id": oid, "materials": mats.get(oid, []),
                    "facts": list(dict.fromkeys([*facts.get(src["name"], []), *planes.get(str(oid), [])]))})
    for name, fs in sorted(facts.items()):
        oid = (ids or {}).get(name)
        if oid is not None and int(oid) not in seen:
            seen.add(int(oid))
            out.append({"name": name, "object_id": int(oid), "materials": [], "facts": list(fs)})
    return out
