"""The light types both renderers compare, one entry each: the light-type spec (no bpy here).

Every reader of lights goes through :data:`TYPES`: the scene gatherer (``blender/scene_data``) makes
the scene document's light records with :func:`records`, the exporter (``core/export_pov``) writes
them with :func:`sdl`, and the artist material, the comparison material and the operators
(``blender/materials``, ``blender/comparison``, ``blender/operators``) take their sub-lights, their
driver inputs (:func:`drivers`) and their constant geometry-node inputs (:func:`node_constants`)
from here. A light type the spec does not list is skipped with a warning naming the light.

What both renderers compute for one (sub-)light of colour C, at a shaded point P (the node groups'
"light geometry", ``blender/nodekit``, and POV-Ray's ``Attenuate_Light``, lighting.cpp):

* POINT: L = normalize(position − P), colour C. SUN: L = the unit vector towards the sun, colour C.
* SPOT and AREA: a POV-Ray ``spotlight`` at the position, pointing along the light's −Z (the axis
  A): with c = A·normalize(P − position), the colour is C·a(c),
  ``a(c) = [c > 0]·c^tightness·spline(c)``, spline(c) = 1 for c ≥ cos_inner, 0 for c < cos_outer,
  and x²(3 − 2x) between, x = (c − cos_outer)/(cos_inner − cos_outer) (POV-Ray's cubic_spline).
  - SPOT: tightness 0, cos_outer = cos(spot_size/2) (the cone's edge) and cos_inner =
    cos_outer + (1 − cos_outer)·spot_blend (Blender's smoothstep blend: full strength inside);
  - AREA: a grid of ``grid × grid`` sub-lights at the cell centres of its square, rectangle, disk or
    ellipse (cells whose centre is outside a disk or ellipse are dropped), each of C / count,
    one-sided with Blender's cosine emission: tightness 1, cos_outer = cos_inner = cos 90° (a(c) =
    max(c, 0)). POV-Ray's ``area_light`` would only soften shadows, which the contract has none of.
* Colour C = colour·power·scale: POINT, SPOT and AREA 1/1000 (a 1000 W light has colour 1; for
  SPOT and AREA on their axis), SUN 1 (strength 1 = colour 1). No distance falloff, no shadows.

Cost of the area grid: each sub-light is one light of the comparison material (one Light Terms
group, one specular group per method, three AOVs) and one POV-Ray ``light_source``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .untrusted import display_name, sdl_comment

DEFAULT_AREA_GRID = 2  # 2 × 2 sub-lights per area light (Cycles' shader stack limits the lights, see module doc)
MAX_AREA_GRID = 8
RIGHT_ANGLE_COS = math.cos(math.pi / 2)  # what POV-Ray computes for `radius 90` (6.1e-17)


@dataclass(frozen=True)
class LightType:
    """One Blender light type as the comparison sees it (module doc)."""

    id: str
    scale: float      # POV-Ray colour = Blender colour · power · scale
    parallel: bool    # the light vector is a direction (sun), not a position
    spot: bool        # attenuated by a(c) (spot, area)
    power: str        # what the docs call the power: "power" (W) or "strength"

    def colour(self, color, energy: float) -> tuple:
        return tuple(float(c) * float(energy) * self.scale for c in list(color)[:3])


TYPES = {
    "POINT": LightType("POINT", 1.0 / 1000.0, parallel=False, spot=False, power="power"),
    "SUN": LightType("SUN", 1.0, parallel=True, spot=False, power="strength"),
    "SPOT": LightType("SPOT", 1.0 / 1000.0, parallel=False, spot=True, power="power"),
    "AREA": LightType("AREA", 1.0 / 1000.0, parallel=False, spot=True, power="power"),
}


def get(type_id: str) -> LightType | None:
    return TYPES.get(type_id)


def unsupported_warning(name: str, type_id: str) -> str:
    return (f"light {display_name(name)} is a {type_id} light: not supported, skipped "
            f"(compared: {', '.join(TYPES)})")


@dataclass(frozen=True)
class SubLight:
    """One light as the renderers see it: a Blender light is one, an area light ``grid``² or fewer.

    ``offset``: position in the light's local XY (area cells), ``weight``: its share of the colour,
    ``cone``: (cos_outer, cos_inner, tightness) for SPOT/AREA, else None.
    """

    type_id: str
    index: int
    offset: tuple = (0.0, 0.0)
    weight: float = 1.0
    cone: tuple | None = None


def spot_cone(spot_size: float, spot_blend: float) -> tuple:
    """(cos_outer, cos_inner, tightness) of a Blender spot (spot_size: the full cone angle, rad)."""
    outer = math.cos(min(max(float(spot_size), 0.0), math.pi) / 2.0)
    blend = min(max(float(spot_blend), 0.0), 1.0)
    return outer, outer + (1.0 - outer) * blend, 0.0


def area_cells(shape: str, size_x: float, size_y: float, grid: int) -> list:
    """Cell centres (local x, y) of an area light's ``grid`` × ``grid`` sub-lights (module doc)."""
    k = int(grid)
    if not 1 <= k <= MAX_AREA_GRID:
        raise ValueError(f"area light grid {grid}: must be 1 to {MAX_AREA_GRID}")
    if shape in ("SQUARE", "DISK"):
        size_y = size_x
    round_shape = shape in ("DISK", "ELLIPSE")
    out = []
    for j in range(k):
        for i in range(k):
            u, v = (i + 0.5) / k - 0.5, (j + 0.5) / k - 0.5  # in [−½, ½]
            if round_shape and (2 * u) ** 2 + (2 * v) ** 2 > 1.0:
                continue
            out.append((u * float(size_x), v * float(size_y)))
    return out


def sub_lights(type_id: str, params: dict, grid: int = DEFAULT_AREA_GRID) -> list:
    """The sub-lights of one Blender light; ``params``: spot_size, spot_blend (SPOT), shape,
    size, size_y (AREA). Unsupported types: []."""
    if type_id in ("POINT", "SUN"):
        return [SubLight(type_id, 0)]
    if type_id == "SPOT":
        return [SubLight("SPOT", 0, cone=spot_cone(params["spot_size"], params["spot_blend"]))]
    if type_id == "AREA":
        cells = area_cells(params["shape"], params["size"], params["size_y"], grid)
        cone = (RIGHT_ANGLE_COS, RIGHT_ANGLE_COS, 1.0)
        return [SubLight("AREA", i, offset=c, weight=1.0 / len(cells), cone=cone) for i, c in enumerate(cells)]
    return []


def records(name: str, type_id: str, color, energy: float, matrix, params: dict,
            grid: int = DEFAULT_AREA_GRID) -> list:
    """The scene document's light records of one Blender light (world space, ``matrix`` 4×4).

    Each: name, type, color (C·weight), and ``location`` (POINT, SPOT, AREA) or ``direction``
    (SUN: unit, towards the sun); SPOT and AREA also ``axis`` (unit, the light's −Z), ``cos_outer``,
    ``cos_inner``, ``tightness``; AREA ``light`` (the light's name) and ``cell`` (its index).
    """
    lt = TYPES[type_id]
    m = np.asarray(matrix, dtype=np.float64)
    base = lt.colour(color, energy)
    out = []
    for s in sub_lights(type_id, params, grid):
        rec = {"name": name, "type": type_id, "color": [c * s.weight for c in base]}
        if lt.parallel:
            z = m[:3, 2]
            rec["direction"] = (z / np.linalg.norm(z)).tolist()
        else:
            rec["location"] = (m[:3, :3] @ np.array([s.offset[0], s.offset[1], 0.0]) + m[:3, 3]).tolist()
        if s.cone is not None:
            z = m[:3, 2]
            rec["axis"] = (-z / np.linalg.norm(z)).tolist()
            rec["cos_outer"], rec["cos_inner"], rec["tightness"] = (float(v) for v in s.cone)
        if type_id == "AREA":
            rec["light"], rec["cell"] = name, s.index
        out.append(rec)
    return out


# --- POV-Ray --------------------------------------------------------------------------------

def _vec(v) -> str:
    return "<{:.17g}, {:.17g}, {:.17g}>".format(*(float(c) for c in v))


def _b2p(v):
    v = np.asarray(v, dtype=np.float64)
    return v[..., [0, 2, 1]]


def sdl(rec: dict, scale: float) -> str:
    """One light record as a POV-Ray ``light_source`` (colour divided by the pass scale)."""
    lt = TYPES.get(rec.get("type"))
    if lt is None:
        raise ValueError(f"light {display_name(rec.get('name'))}: unsupported type {display_name(rec.get('type'))}")
    col = np.asarray(rec["color"], dtype=np.float64) / scale
    note = sdl_comment(rec["name"]) + ("" if lt.id == "POINT" else f" ({lt.id.lower()})")
    if lt.parallel:
        d = np.asarray(rec["direction"], dtype=np.float64)
        return (f"light_source {{ {_vec(_b2p(d * 1000.0))} color rgb {_vec(col)} parallel "
                f"point_at <0, 0, 0> }}  // {note}")
    loc = np.asarray(rec["location"], dtype=np.float64)
    if not lt.spot:
        return f"light_source {{ {_vec(_b2p(loc))} color rgb {_vec(col)} }}  // {note}"
    # POV-Ray takes the cone in degrees and turns them back into cosines (cos(deg·π/180))
    deg = [math.degrees(math.acos(min(max(rec[k], -1.0), 1.0))) for k in ("cos_inner", "cos_outer")]
    axis = np.asarray(rec["axis"], dtype=np.float64)
    return (f"light_source {{ {_vec(_b2p(loc))} color rgb {_vec(col)} spotlight "
            f"point_at {_vec(_b2p(loc + axis))} radius {deg[0]:.17g} falloff {deg[1]:.17g} "
            f"tightness {rec['tightness']:.17g} }}  // {note}")


def attenuation(rec: dict, points) -> np.ndarray:
    """a(c) of a record at world ``points`` (…, 3): 1 for POINT and SUN (module doc); for tests."""
    pts = np.asarray(points, dtype=np.float64)
    if not TYPES[rec["type"]].spot:
        return np.ones(pts.shape[:-1])
    d = pts - np.asarray(rec["location"], dtype=np.float64)
    c = (d / np.linalg.norm(d, axis=-1, keepdims=True)) @ np.asarray(rec["axis"], dtype=np.float64)
    lo, hi = rec["cos_outer"], rec["cos_inner"]
    x = np.clip((c - lo) / (hi - lo), 0.0, 1.0) if hi > lo else np.zeros_like(c)
    spline = np.where(c >= hi, 1.0, np.where(c < lo, 0.0, x * x * (3 - 2 * x)))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(c > 0, np.power(np.maximum(c, 0.0), rec["tightness"]) * spline, 0.0)


# --- Blender: the node inputs of one sub-light ------------------------------------------------

def node_constants(sub: SubLight) -> dict:
    """Constant inputs of the Phong / Light Terms group for a sub-light (set when it is built)."""
    lt = TYPES[sub.type_id]
    outer, inner, tight = sub.cone if sub.cone is not None else (0.0, 0.0, 0.0)
    return {"Light Type": 1.0 if lt.parallel else 0.0, "Spot": 1.0 if lt.spot else 0.0,
            "Spot Outer": float(outer), "Spot Inner": float(inner), "Spot Tightness": float(tight)}


def _num(v: float) -> str:
    return f"({float(v)!r})"


def drivers(sub: SubLight) -> list:
    """Driver definitions for one sub-light's inputs: (input, channel, expression, variables).

    A variable is (name, kind, path): kind "loc" (world location channel ``path``, TRANSFORMS),
    "object" or "light" (a property of the light object / its light data). Expressions are
    Blender's *simple expressions* (evaluated without Python, so they work with auto-run off).
    ``matrix_world[j][k]`` is column j, row k (RNA indexes the column-major storage).
    """
    lt = TYPES[sub.type_id]
    out = []
    for k in range(3):
        if lt.parallel:  # towards the sun: the +Z axis
            out.append(("Light Vector", k, "v", [("v", "object", f"matrix_world[2][{k}]")]))
        elif sub.offset == (0.0, 0.0):
            out.append(("Light Vector", k, "v", [("v", "loc", ("LOC_X", "LOC_Y", "LOC_Z")[k])]))
        else:  # matrix_world @ (ox, oy, 0, 1): the object's scale sizes the area light, as in Blender
            out.append(("Light Vector", k, f"x * {_num(sub.offset[0])} + y * {_num(sub.offset[1])} + t",
                        [("x", "object", f"matrix_world[0][{k}]"), ("y", "object", f"matrix_world[1][{k}]"),
                         ("t", "object", f"matrix_world[3][{k}]")]))
        if lt.spot:
            out.append(("Spot Axis", k, "-z", [("z", "object", f"matrix_world[2][{k}]")]))
        f = lt.scale * sub.weight
        expr = "c * e" if f == 1.0 else (f"c * e / {round(1.0 / f)}" if float(round(1.0 / f)) * f == 1.0
                                         else f"c * e * {_num(f)}")
        out.append(("Light Color", k, expr, [("c", "light", f"color[{k}]"), ("e", "light", "energy")]))
    return out
