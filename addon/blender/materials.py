"""Phong Approx materials: one Phong group per light, linked to the lights by drivers.

Layout of a material made by :func:`build_material` (node names are part of the design; the UI,
:func:`set_method` and :func:`material_params` find the nodes by them):

* parameter nodes ``PA Pigment`` (RGB), ``PA Ambient``, ``PA Diffuse``, ``PA Phong``,
  ``PA Phong Size`` (Value), linked to every group node, so one edit changes all lights;
* per (sub-)light *i* (``core.lights``: an area light is several): ``PA Light i`` (group
  ``"Phong Approx: <method>"``) and ``PA Exact i`` (group ``"Phong Approx: exact"``, for the
  previews). Their "Light Vector", "Light Color" and (spot, area) "Spot Axis" inputs are driven
  by the light as ``core.lights.drivers`` says: a point light's world location (TRANSFORMS,
  WORLD_SPACE), an area sub-light's ``matrix_world @ (offset, 0, 1)``, a sun's +Z axis in world
  space (``matrix_world`` column 2, RNA path ``matrix_world[2][k]``, pointing towards the sun), a
  spot's −Z, and ``color·energy·scale`` (the type's scale, times the sub-light's share). "Light
  Type" and the cone ("Spot", "Spot Outer", "Spot Inner", "Spot Tightness") are set when the
  material is built (re-assign after changing a light's type, cone or shape). Ambient is fed to
  light 0 only: POV-Ray adds it once;
* sums over the lights (Vector Math ADD), ``Emission`` (strength 1) → ``Material Output``, and the
  AOV outputs ``specular`` (colour: Σ light·phong·S of the method groups) and ``x`` (value: X of
  the first light's method group);
* previews: ``PA Preview`` (Value: 0 approximation, 1 exact, 2 error heatmap) and
  ``PA Heatmap Gain``. The heatmap is max over RGB of |approximation − exact| (the full colours)
  times the gain, through a ColorRamp holding the one error palette (``core.palette``: inferno,
  black = 0, pale yellow = error·gain ≥ 1; the report's heatmaps use the same). The switch is two Mix nodes whose factors are clamp(P, 0, 1) and
  clamp(P − 1, 0, 1): exactly 0 in the default mode, so the approximation passes through
  bit-exact, and since P is a constant Cycles folds the unused branches away. **The default,
  approximation, is what the pipeline renders**; the AOVs always carry the method's values.
"""

from __future__ import annotations

import warnings

import bpy

from ..core import lights, palette
from . import image_textures, mapping, nodekit, nodes

PROP_MATERIAL = "phong_approx_material"  # custom property marking our materials (value: layout version)
PROP_METHOD = "phong_approx_method"
MATERIAL_VERSION = 1

N_PIGMENT, N_AMBIENT, N_DIFFUSE, N_PHONG, N_SIZE = "PA Pigment", "PA Ambient", "PA Diffuse", "PA Phong", "PA Phong Size"
N_PREVIEW, N_GAIN, N_RAMP = "PA Preview", "PA Heatmap Gain", "PA Heatmap Ramp"
LIGHT_NODE, EXACT_NODE = "PA Light {}", "PA Exact {}"
DEFAULT_GAIN = 10.0


def _light_nodes(nt, prefix):
    out = []
    i = 0
    while (n := nt.nodes.get(prefix.format(i))) is not None:
        out.append(n)
        i += 1
    return out


def is_phong_material(material) -> bool:
    return material is not None and material.get(PROP_MATERIAL) is not None and material.node_tree is not None


def _require(material):
    if not is_phong_material(material):
        name = getattr(material, "name", material)
        raise ValueError(f"material {name!r} is not a Phong Approx material (build it with build_material)")
    return material.node_tree


def light_params(light) -> dict:
    """The shape of a Blender light that its sub-lights depend on (``core.lights.sub_lights``)."""
    return {"spot_size": float(getattr(light, "spot_size", 0.0)), "spot_blend": float(getattr(light, "spot_blend", 0.0)),
            "shape": str(getattr(light, "shape", "SQUARE")), "size": float(getattr(light, "size", 0.0)),
            "size_y": float(getattr(light, "size_y", 0.0))}


def usable_lights(light_objects, warn=None, grid: int = lights.DEFAULT_AREA_GRID):
    """(object, ``core.lights.SubLight``) for every sub-light of the supported lights, in order
    (an area light gives up to ``grid``²); other objects and light types are reported and skipped."""
    warn = warn or (lambda msg: warnings.warn(msg, stacklevel=3))
    out = []
    for ob in light_objects:
        if ob is None or ob.type != "LIGHT":
            warn(f"Phong Approx: object {getattr(ob, 'name', ob)!r} is not a light; skipped")
            continue
        lt = ob.data.type
        if lights.get(lt) is None:
            warn(f"Phong Approx: {lights.unsupported_warning(ob.name, lt)}")
            continue
        out.extend((ob, sub) for sub in lights.sub_lights(lt, light_params(ob.data), grid))
    return out


def _fresh_driver(nt, path, index, kind):
    """The driver of channel ``index`` of ``path``, emptied (re-assigning must not stack variables)."""
    drv = nt.driver_add(path, index).driver
    drv.type = kind
    while drv.variables:
        drv.variables.remove(drv.variables[0])
    return drv


def drive_light(nt, node, ob, sub) -> None:
    """Drivers from the light object onto the group node's light inputs, and its constant inputs
    (``core.lights.drivers`` and ``node_constants`` of the sub-light ``sub``)."""
    for inp, k, expr, variables in lights.drivers(sub):
        path = node.inputs[inp].path_from_id() + ".default_value"
        single = len(variables) == 1 and expr == variables[0][0]
        drv = _fresh_driver(nt, path, k, "AVERAGE" if single else "SCRIPTED")
        for name, kind, target in variables:
            var = drv.variables.new()
            var.name = name
            if kind == "loc":
                var.type = "TRANSFORMS"
                tgt = var.targets[0]
                tgt.id = ob
                tgt.transform_type = target
                tgt.transform_space = "WORLD_SPACE"
                continue
            var.type = "SINGLE_PROP"
            tgt = var.targets[0]
            tgt.id_type = "OBJECT" if kind == "object" else "LIGHT"
            tgt.id = ob if kind == "object" else ob.data
            tgt.data_path = target
        if not single:  # a "simple expression": evaluated without Python, so it works with auto-run off
            drv.expression = expr
    for inp, v in lights.node_constants(sub).items():
        node.inputs[inp].default_value = v


def fresh_material(name):
    """(material ``name``, its node tree): made if missing, its nodes and their drivers removed;
    the datablock is kept, so objects using it keep it."""
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    if mat.node_tree is None:
        mat.use_nodes = True
    nt = mat.node_tree
    if nt.animation_data is not None:
        nt.animation_data_clear()
    nt.nodes.clear()
    return mat, nt


def build_material(name, method_id, pigment, ambient, diffuse, phong, phong_size, light_objects,
                   *, warn=None, area_grid: int = lights.DEFAULT_AREA_GRID, texture: dict | None = None) -> bpy.types.Material:
    """Create (or rebuild, keeping the datablock) the Phong Approx material ``name``.

    POV-Ray's ``finish { ambient a diffuse d phong p phong_size n }`` with pigment ``pigment``
    (RGB or RGBA), summed over ``light_objects`` (the types of ``core.lights``; others: a warning naming
    the light, then skipped; ``warn`` receives the messages, default ``warnings.warn``).
    ``texture`` ({"path", "uv_map"}): the pigment is that converted image's texel
    (``image_textures.add_texture_node``; ``PA Pigment`` stays, unused).
    """
    nodes.ensure_phong_group(method_id)  # validates the method id before anything changes
    entries = usable_lights(light_objects, warn, area_grid)
    mat, nt = fresh_material(name)

    def new(kind, nname, loc, label=None):
        n = nt.nodes.new(kind)
        n.name = nname
        n.label = label or nname
        n.location = loc
        return n

    pig = new("ShaderNodeRGB", N_PIGMENT, (-700, 300), "Pigment")
    rgba = tuple(pigment) + (1.0,) * (4 - len(pigment))
    pig.outputs[0].default_value = rgba[:4]
    pig_out = pig.outputs[0] if texture is None else \
        image_textures.add_texture_node(nt, texture["path"], texture.get("uv_map") or "", (-1000, 300))
    params = {}
    for k, (nname, label, value) in enumerate((
        (N_AMBIENT, "Ambient", ambient), (N_DIFFUSE, "Diffuse", diffuse),
        (N_PHONG, "Phong", phong), (N_SIZE, "Phong Size", phong_size),
    )):
        v = new("ShaderNodeValue", nname, (-700, 100 - 100 * k), label)
        v.outputs[0].default_value = float(value)
        params[label] = v.outputs[0]
    prev = new("ShaderNodeValue", N_PREVIEW, (-700, -400), "Preview (0 approx, 1 exact, 2 heatmap)")
    prev.outputs[0].default_value = 0.0
    gain = new("ShaderNodeValue", N_GAIN, (-700, -500), "Heatmap Gain")
    gain.outputs[0].default_value = DEFAULT_GAIN

    method_tree = nodes.ensure_phong_group(method_id)
    exact_tree = nodes.ensure_phong_group("exact")

    def light_group(fmt, i, tree, ob, sub, y):
        g = new("ShaderNodeGroup", fmt.format(i), (-300, y), f"{ob.name} ({'exact' if fmt == EXACT_NODE else 'method'})")
        g.node_tree = tree
        nt.links.new(pig_out, g.inputs["Pigment"])
        if i == 0:
            nt.links.new(params["Ambient"], g.inputs["Ambient"])
        else:
            g.inputs["Ambient"].default_value = 0.0  # POV-Ray adds the ambient term once
        for label in ("Diffuse", "Phong", "Phong Size"):
            nt.links.new(params[label], g.inputs[label])
        drive_light(nt, g, ob, sub)
        return g

    def vadd(a, b, loc):
        n = nt.nodes.new("ShaderNodeVectorMath")
        n.operation = "ADD"
        n.location = loc
        nt.links.new(a, n.inputs[0])
        nt.links.new(b, n.inputs[1])
        return n.outputs["Vector"]

    approx_c = exact_c = spec_c = x_out = None
    for i, (ob, sub) in enumerate(entries):
        ga = light_group(LIGHT_NODE, i, method_tree, ob, sub, 300 - 450 * i)
        ge = light_group(EXACT_NODE, i, exact_tree, ob, sub, 80 - 450 * i)
        ge.hide = True
        if i == 0:
            approx_c, exact_c, spec_c = ga.outputs["Color"], ge.outputs["Color"], ga.outputs["Specular"]
            x_out = ga.outputs["X"]
        else:
            approx_c = vadd(approx_c, ga.outputs["Color"], (0, 300 - 450 * i))
            exact_c = vadd(exact_c, ge.outputs["Color"], (0, 200 - 450 * i))
            spec_c = vadd(spec_c, ga.outputs["Specular"], (0, 100 - 450 * i))
    if not entries:  # ambient only: colour = ambient·pigment, no specular
        amb = nt.nodes.new("ShaderNodeVectorMath")
        amb.operation = "SCALE"
        amb.location = (-300, 300)
        nt.links.new(pig_out, amb.inputs[0])
        nt.links.new(params["Ambient"], amb.inputs["Scale"])
        approx_c = exact_c = amb.outputs["Vector"]

    # previews: heat = max_c |approx − exact| · gain → false colour
    diff = nt.nodes.new("ShaderNodeVectorMath")
    diff.operation = "SUBTRACT"
    diff.location = (200, -300)
    nt.links.new(approx_c, diff.inputs[0])
    nt.links.new(exact_c, diff.inputs[1])
    absd = nt.nodes.new("ShaderNodeVectorMath")
    absd.operation = "ABSOLUTE"
    absd.location = (350, -300)
    nt.links.new(diff.outputs["Vector"], absd.inputs[0])
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    sep.location = (500, -300)
    nt.links.new(absd.outputs["Vector"], sep.inputs[0])

    def math(op, a, b, loc, clamp=False):
        m = nt.nodes.new("ShaderNodeMath")
        m.operation = op
        m.use_clamp = clamp
        m.location = loc
        for k, v in enumerate((a, b)):
            if isinstance(v, bpy.types.NodeSocket):
                nt.links.new(v, m.inputs[k])
            else:
                m.inputs[k].default_value = v
        return m.outputs[0]

    mx = math("MAXIMUM", math("MAXIMUM", sep.outputs[0], sep.outputs[1], (650, -300)), sep.outputs[2], (800, -300))
    heat = math("MULTIPLY", mx, gain.outputs[0], (950, -300))
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    ramp.name = ramp.label = N_RAMP
    ramp.location = (1100, -300)
    set_ramp(ramp)
    nt.links.new(heat, ramp.inputs["Fac"])

    f_exact = math("SUBTRACT", prev.outputs[0], 0.0, (200, -500), clamp=True)   # clamp(P, 0, 1)
    f_heat = math("SUBTRACT", prev.outputs[0], 1.0, (200, -600), clamp=True)    # clamp(P − 1, 0, 1)

    def vmix(f, a, b, loc, nname):
        m = nt.nodes.new("ShaderNodeMix")
        m.name = m.label = nname
        m.data_type = "VECTOR"
        m.factor_mode = "UNIFORM"
        m.clamp_factor = True
        m.location = loc
        nt.links.new(f, nodekit.sock(m.inputs, "Factor_Float"))
        nt.links.new(a, nodekit.sock(m.inputs, "A_Vector"))
        nt.links.new(b, nodekit.sock(m.inputs, "B_Vector"))
        return nodekit.sock(m.outputs, "Result_Vector")

    c1 = vmix(f_exact, approx_c, exact_c, (1300, 200), "PA Preview Exact")
    final = vmix(f_heat, c1, ramp.outputs["Color"], (1500, 200), "PA Preview Heatmap")
    em = new("ShaderNodeEmission", "PA Emission", (1700, 200), "Emission")
    em.inputs["Strength"].default_value = 1.0
    nt.links.new(final, em.inputs["Color"])
    out = new("ShaderNodeOutputMaterial", "PA Output", (1900, 200), "Material Output")
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    for k, (aname, sock, kind) in enumerate((("specular", spec_c, "Color"), ("x", x_out, "Value"))):
        aov = new("ShaderNodeOutputAOV", f"PA AOV {aname}", (1900, -50 - 150 * k), f"AOV {aname}")
        aov.aov_name = aname
        if sock is not None:
            nt.links.new(sock, aov.inputs[kind])
        elif kind == "Color":
            aov.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    mat[PROP_MATERIAL] = MATERIAL_VERSION
    mat[PROP_METHOD] = method_id
    mat.diffuse_color = rgba[:4]  # the solid-mode viewport colour
    return mat


def material_method(material) -> str:
    _require(material)
    return str(material.get(PROP_METHOD))


def set_method(material, method_id: str) -> None:
    """Switch the method: the method group nodes get ``"Phong Approx: <id>"``; links stay."""
    nt = _require(material)
    tree = nodes.ensure_phong_group(method_id)
    for g in _light_nodes(nt, LIGHT_NODE):
        g.node_tree = tree
    material[PROP_METHOD] = method_id


def material_params(material) -> dict:
    """pigment (RGB), ambient, diffuse, phong, phong_size, method of a Phong Approx material."""
    nt = _require(material)

    def val(nname):
        node = nt.nodes.get(nname)
        if node is None:
            raise ValueError(f"material {material.name!r} has no node {nname!r}")
        return float(node.outputs[0].default_value)

    pig = nt.nodes.get(N_PIGMENT)
    if pig is None:
        raise ValueError(f"material {material.name!r} has no node {N_PIGMENT!r}")
    return {
        "pigment": tuple(float(c) for c in pig.outputs[0].default_value[:3]),
        "ambient": val(N_AMBIENT),
        "diffuse": val(N_DIFFUSE),
        "phong": val(N_PHONG),
        "phong_size": val(N_SIZE),
        "method": material_method(material),
    }


def set_params(material, **kw) -> None:
    """Set pigment / ambient / diffuse / phong / phong_size of a Phong Approx material."""
    nt = _require(material)
    names = {"ambient": N_AMBIENT, "diffuse": N_DIFFUSE, "phong": N_PHONG, "phong_size": N_SIZE}
    for key, value in kw.items():
        if key == "pigment":
            rgba = tuple(value) + (1.0,) * (4 - len(value))
            nt.nodes[N_PIGMENT].outputs[0].default_value = rgba[:4]
        elif key in names:
            nt.nodes[names[key]].outputs[0].default_value = float(value)
        else:
            raise ValueError(f"unknown material parameter {key!r}")


def material_lights(material) -> list:
    """The light objects driving a Phong Approx material, in light order.

    Read from the "Light Vector" driver, whose target is the light *object* (several objects may
    share one light datablock, so the colour driver's Light target cannot tell them apart).
    """
    nt = _require(material)
    out = []
    for g in _light_nodes(nt, LIGHT_NODE):
        path = g.inputs["Light Vector"].path_from_id() + ".default_value"
        ob = None
        if nt.animation_data is not None:
            fc = nt.animation_data.drivers.find(path, index=0)
            if fc is not None and fc.driver.variables:
                target = fc.driver.variables[0].targets[0].id
                ob = target if isinstance(target, bpy.types.Object) else None
        out.append(ob)
    return out


def get_preview(material) -> str:
    nt = _require(material)
    return mapping.preview_mode(nt.nodes[N_PREVIEW].outputs[0].default_value)


def set_preview(material, mode: str) -> None:
    """Preview ``mode``: "approximation" (default, what the pipeline renders), "exact", "heatmap"."""
    nt = _require(material)
    nt.nodes[N_PREVIEW].outputs[0].default_value = mapping.preview_value(mode)


def set_ramp(ramp) -> bool:
    """Make a ColorRamp node the error palette (``core.palette.STOPS``); False if it already was."""
    els, stops = ramp.color_ramp.elements, palette.STOPS
    same = len(els) == len(stops) and all(
        abs(el.position - pos) < 1e-6 and all(abs(a - b) < 1e-6 for a, b in zip(el.color, col, strict=True))
        for el, (pos, col) in zip(els, stops, strict=True))
    if same:
        return False
    while len(els) > len(stops):
        els.remove(els[-1])
    while len(els) < len(stops):
        els.new(0.5)
    ramp.color_ramp.interpolation = "LINEAR"
    for el, (pos, col) in zip(els, stops, strict=True):
        el.position = pos
        el.color = col
    return True


def upgrade_ramps() -> list[str]:
    """The heatmap ramp of every Phong Approx material of the file made the current palette (a file
    saved by an older add-on had another); returns the materials changed."""
    done = []
    for mat in bpy.data.materials:
        if mat.library is None and is_phong_material(mat):
            ramp = mat.node_tree.nodes.get(N_RAMP)
            if ramp is not None and ramp.bl_idname == "ShaderNodeValToRGB" and set_ramp(ramp):
                done.append(mat.name)
    return done


def get_heatmap_gain(material) -> float:
    return float(_require(material).nodes[N_GAIN].outputs[0].default_value)


def set_heatmap_gain(material, gain: float) -> None:
    _require(material).nodes[N_GAIN].outputs[0].default_value = float(gain)


def principled_to_params(principled_node) -> dict:
    """Principled BSDF → POV-Ray finish parameters.

    base colour → pigment (its RGB default value; a linked texture is not followed);
    roughness → phong_size by :func:`mapping.roughness_to_phong_size`: n = (1/r⁴ − 1)/2, clamped
    to [1, 10000] (Blinn-Phong's 2/α² − 2 with α = r², quartered for Phong's R·L; r = 0.5 → 7.5);
    ambient 0.1, diffuse 0.6, phong 1.0 (POV-Ray-like defaults; the Principled BSDF has no
    equivalent). ``None`` gives the defaults of a default Principled BSDF.
    """
    if principled_node is None:
        pigment, rough = (0.8, 0.8, 0.8), 0.5
    else:
        if getattr(principled_node, "type", None) != "BSDF_PRINCIPLED":
            raise ValueError(f"node {getattr(principled_node, 'name', principled_node)!r} is not a Principled BSDF")
        pigment = tuple(float(c) for c in principled_node.inputs["Base Color"].default_value[:3])
        rough = float(principled_node.inputs["Roughness"].default_value)
    return {
        "pigment": pigment,
        "ambient": mapping.DEFAULT_AMBIENT,
        "diffuse": mapping.DEFAULT_DIFFUSE,
        "phong": mapping.DEFAULT_PHONG,
        "phong_size": mapping.roughness_to_phong_size(rough),
    }


def find_principled(material):
    """The Principled BSDF of a material (the one feeding the output if several), or None."""
    if material is None or material.node_tree is None:
        return None
    nt = material.node_tree
    for out in nt.nodes:
        if out.type == "OUTPUT_MATERIAL" and out.is_active_output:
            for link in out.inputs["Surface"].links:
                if link.from_node.type == "BSDF_PRINCIPLED":
                    return link.from_node
    return next((n for n in nt.nodes if n.type == "BSDF_PRINCIPLED"), None)
