"""The comparison material: every method of a run in ONE material, hence one Cycles render.

The pipeline's Blender stage renders a scene once for all the methods it needs (instead of once
per method, which paid scene loading, sync and BVH building per method for the same pixels). The
artist's material (``materials.build_material``: one method, previews, drivers) is not touched.

A material made by :func:`build_comparison_material` (node names are part of the design) holds:

* the parameter nodes of the artist material (``PA Pigment``, ``PA Ambient``, ``PA Diffuse``,
  ``PA Phong``, ``PA Phong Size``);
* per light *i*: ``PA Terms i``, the group ``"Phong Approx Light Terms"`` (the light's geometry,
  ambient + diffuse, the gate and K; ``ensure_light_terms_group``), driven by the light as
  the artist material's groups are (``materials.drive_light``; an area light is several sub-lights); ambient goes to light 0 only;
* ``PA Compare``: the group of :func:`ensure_compare_group`, one per (methods, number of lights),
  shared by every comparison material of the file. For each method *m* and light *i* it runs the
  specular group of *m* on Cos *i* and the phong size, then ``nodekit.specular_term``
  light·(phong·S)·lit and Base + that term: the float32 operations of the artist material's Phong
  group in the same order, so each method's colour is its single-method render's, bit for bit;
  it sums them over the lights in light order and writes the AOVs of ``phong_approx.core.passes``
  itself (Cycles evaluates AOV Output nodes inside groups): ``beauty_<m>`` (or, with one light,
  ``base_0`` once: ``passes.beauty_is_derived``), ``specular_<m>``,
  per light ``x_<i>`` (X of an ``exact`` specular group, eq. (2)), ``t_<i>`` (Cos), ``K_<i>``,
  and ``n``; its Color output (the first method's) feeds the Emission, what a viewer sees.

Building the per-method part once per file, not once per material, keeps the Python side of a
10-method job short (node creation and links cost ~0.2 ms each).
"""

from __future__ import annotations

import hashlib

import bpy

from ..core import lights, models, passes
from . import image_textures, materials, nodekit, nodes

PROP_COMPARISON = "phong_approx_comparison"  # layout version of a comparison material
PROP_METHODS = "phong_approx_methods"
COMPARISON_VERSION = 2  # 2: one light writes base_0, not every method's beauty
TERMS_NODE, COMPARE_NODE = "PA Terms {}", "PA Compare"
COMPARE_PREFIX = "Phong Approx Compare: "
_FLOAT, _COLOR = nodekit.FLOAT, nodekit.COLOR


# --- the method-free part of one light (nodes' builders, used by the comparison only) ----------

LIGHT_TERMS_INTERFACE = (
    ("INPUT", "Pigment", _COLOR, (0.8, 0.8, 0.8, 1.0)),
    ("INPUT", "Ambient", _FLOAT, 0.1),
    ("INPUT", "Diffuse", _FLOAT, 0.6),
    ("INPUT", "Phong", _FLOAT, 1.0),
    *nodekit.LIGHT_INPUTS,
    ("OUTPUT", "Cos", _FLOAT, None),
    ("OUTPUT", "Lit", _FLOAT, None),
    ("OUTPUT", "Base", _COLOR, None),
    ("OUTPUT", "Light Color", _COLOR, None),
    ("OUTPUT", "K", _COLOR, None),
)
LIGHT_TERMS_GROUP = "Phong Approx Light Terms"


def _build_light_terms(tree, _method):
    """Everything of eq. (1) for one light that does not depend on the method (comparison render)."""
    gin, gout = nodekit.io_nodes(tree)
    gin.location = (-300.0, 0.0)
    b = nodekit.Builder(tree)
    cos, nl0, lit, light = nodekit.light_geometry(b, gin.outputs)
    amb, dif = nodekit.ambient_diffuse(b, gin.outputs["Pigment"], gin.outputs["Ambient"], gin.outputs["Diffuse"],
                                       light, nl0)
    c1 = b.vmath("ADD", amb, dif, label="ambient + diffuse")
    # K = light·(phong·lit): the weight of S in the specular term, gated as the term is
    pl = b.math("MULTIPLY", gin.outputs["Phong"], lit, label="phong·lit")
    k = b.vmath("SCALE", light, pl, label="K")
    b.link(cos, gout.inputs["Cos"])
    b.link(lit, gout.inputs["Lit"])
    b.link(c1, gout.inputs["Base"])
    b.link(light, gout.inputs["Light Color"])
    b.link(k, gout.inputs["K"])
    gout.location = (180.0 * (b.col + 1), 0.0)


def ensure_light_terms_group() -> bpy.types.ShaderNodeTree:
    """``"Phong Approx Light Terms"``: one light's method-free part of eq. (1) (comparison render).

    Inputs as the Phong group's minus Phong Size; outputs Cos (R·L), Lit (1, or 0 when the light
    is behind the surface), Base (ambient·pigment + light·diffuse·pigment·max(N·L, 0)), Light
    Color (attenuated, ``nodekit.light_geometry``) and K = light·(phong·Lit), so that Base + ``nodekit.specular_term`` of a
    method's S equals the Phong group's Color operation for operation.
    """
    return nodes.ensure_group(LIGHT_TERMS_GROUP, "light-terms", None, LIGHT_TERMS_INTERFACE, _build_light_terms)


def _compare_interface(n_lights: int) -> list:
    spec = [("INPUT", "Pigment", _COLOR), ("INPUT", "Ambient", _FLOAT), ("INPUT", "Phong", _FLOAT),
            ("INPUT", "Phong Size", _FLOAT)]
    for i in range(n_lights):
        spec += [("INPUT", f"{name} {i}", kind) for name, kind in
                 (("Cos", _FLOAT), ("Lit", _FLOAT), ("Base", _COLOR), ("Light Color", _COLOR), ("K", _COLOR))]
    return spec + [("OUTPUT", "Color", _COLOR)]


def _build_compare(tree, methods: list, n_lights: int) -> None:
    """Per method and light: S, light·(phong·S)·lit and Base + that; sums; every AOV output."""
    for io, name, kind in _compare_interface(n_lights):
        tree.interface.new_socket(name, in_out=io, socket_type=kind)
    gin, gout = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    gin.location = (-300.0, 0.0)
    b = nodekit.Builder(tree)
    i_ = gin.outputs
    outputs: dict = {}
    exact_nodes = []
    for i in range(n_lights):
        e = b.group(nodes.ensure_specular_group("exact"), label=f"exact, light {i}")
        b.link(i_[f"Cos {i}"], e.inputs["Cos"])
        b.link(i_["Phong Size"], e.inputs["N"])
        exact_nodes.append(e)
        outputs[passes.x(i)] = e.outputs["X"]
        outputs[passes.t(i)] = i_[f"Cos {i}"]
        outputs[passes.k(i)] = i_[f"K {i}"]
    for m in methods:
        col = spc_sum = None
        for i in range(n_lights):
            if m == "exact":
                s = exact_nodes[i]
            else:
                s = b.group(nodes.ensure_specular_group(m), label=f"{m}, light {i}")
                b.link(i_[f"Cos {i}"], s.inputs["Cos"])
                b.link(i_["Phong Size"], s.inputs["N"])
            spc = nodekit.specular_term(b, i_["Phong"], s.outputs["Specular"], i_[f"Lit {i}"], i_[f"Light Color {i}"])
            c = b.vmath("ADD", i_[f"Base {i}"], spc, label=f"colour ({m}, light {i})")
            col = c if col is None else b.vmath("ADD", col, c)
            spc_sum = spc if spc_sum is None else b.vmath("ADD", spc_sum, spc)
        if col is None:  # no light: ambient·pigment, no highlight (as the artist material)
            col = b.vmath("SCALE", i_["Pigment"], i_["Ambient"], label="ambient·pigment")
        outputs[passes.beauty(m)] = col
        outputs[passes.specular(m)] = spc_sum
    outputs[passes.N] = i_["Phong Size"]
    if n_lights:
        outputs[passes.base(0)] = i_["Base 0"]
    x_out = 180.0 * (b.col + 2)
    for row, (aname, kind) in enumerate(passes.comparison_aovs(methods, n_lights)):
        aov = tree.nodes.new("ShaderNodeOutputAOV")
        aov.name = aov.label = f"AOV {aname}"
        aov.location = (x_out, -120.0 * row)
        aov.aov_name = aname
        sock = outputs.get(aname)
        if sock is not None:
            tree.links.new(sock, aov.inputs["Color" if kind == "COLOR" else "Value"])
        elif kind == "COLOR":
            aov.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    tree.links.new(outputs[passes.beauty(methods[0])], gout.inputs["Color"])
    gout.location = (x_out + 300.0, 0.0)


# --- the group library: build a compare group once per process, append it in later files -----

_LIBRARY: dict = {"dir": None, "built": 0, "appended": 0, "refused": 0}


def use_group_library(folder) -> None:
    """Keep every compare group this process builds in ``folder`` (one .blend per group) and
    append it from there into later files instead of building it again (None: off, the default).

    Building is the Python side's cost: Blender updates the whole tree at each node and link, so
    a 10-method group of ~500 nodes costs more per file than Cycles' own sync. The
    group is the same nodes either way, so the pixels are too. Only for a process whose code
    cannot change while it runs (the pipeline's bpy host, with a folder of its own): the .blend
    files are keyed by the group's digest, which covers the methods, not the builders' code.
    ``folder`` must be a private folder of this user's (0700, as ``mkdtemp`` makes it): a folder or
    file that another user could have written is never loaded from (the group is built instead).
    """
    _LIBRARY["dir"] = None if folder is None else str(folder)


def library_counts() -> dict:
    """How many compare groups this process built and appended (for tests and the benchmark)."""
    return {k: _LIBRARY[k] for k in ("built", "appended")}


def library_refused() -> int:
    """How many library files this process refused to load (not ours alone: ``_library_untrusted``)."""
    return _LIBRARY["refused"]


def _library_untrusted(path=None) -> str | None:
    """Why the library folder (or a file in it) may hold another user's bytes, or None
    (``core.private.why_untrusted``: ours, no symlink, the folder 0700, the file written by no one else)."""
    from ..core import private

    return private.why_untrusted(_LIBRARY["dir"], private=True) or (path and private.why_untrusted(path))


def _append_from_library(name: str, digest: str):
    import os

    path = os.path.join(_LIBRARY["dir"], f"{digest}.blend")
    if not os.path.lexists(path) or bpy.data.node_groups.get(name) is not None:
        return None  # a stale group of that name stays in charge (rebuilt in place below)
    if _library_untrusted(path):  # never loaded: the group is built (and saved, where the folder is ours)
        _LIBRARY["refused"] += 1
        return None
    with bpy.data.libraries.load(path, link=False) as (src, dst):
        if name not in src.node_groups:
            return None
        dst.node_groups = [name]
    tree = dst.node_groups[0]
    if tree is None or tree.get(nodes.PROP_DIGEST) != digest:
        return None
    tree.use_fake_user = False
    _LIBRARY["appended"] += 1
    return tree


def _save_to_library(tree, digest: str) -> None:
    import os
    import tempfile

    folder = _LIBRARY["dir"]
    if _library_untrusted():
        return  # not a folder of ours alone: nothing is kept there
    fd, tmp = tempfile.mkstemp(prefix=f".{digest}.", suffix=".blend", dir=folder)
    os.close(fd)
    try:  # its nested specular groups come along; the rename makes a half-written file impossible
        bpy.data.libraries.write(tmp, {tree}, fake_user=True, compress=False)
        os.replace(tmp, os.path.join(folder, f"{digest}.blend"))
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def ensure_compare_group(method_ids, n_lights: int) -> bpy.types.ShaderNodeTree:
    """The group computing every method's colour and highlight and writing every AOV, for
    ``n_lights`` lights: one per (methods, light count), shared by all comparison materials."""
    methods = list(dict.fromkeys(method_ids))
    digest = hashlib.sha1(repr((COMPARISON_VERSION, n_lights, [nodes.method_digest(models.get(m), "specular")
                                                             for m in methods], methods)).encode()).hexdigest()[:12]
    name = f"{COMPARE_PREFIX}{n_lights} lights {digest}"
    tree = bpy.data.node_groups.get(name)
    if tree is not None and tree.get(nodes.PROP_DIGEST) == digest:
        return tree
    if _LIBRARY["dir"] is not None:
        got = _append_from_library(name, digest)
        if got is not None:
            return got
    if tree is None:
        tree = bpy.data.node_groups.new(name, "ShaderNodeTree")
    else:
        tree.nodes.clear()
        tree.interface.clear()
    _build_compare(tree, methods, n_lights)
    tree[nodes.PROP_DIGEST] = digest
    tree[nodes.PROP_KIND] = "compare"
    _LIBRARY["built"] += 1
    if _LIBRARY["dir"] is not None:
        _save_to_library(tree, digest)
    return tree


def build_comparison_material(name, method_ids, pigment, ambient, diffuse, phong, phong_size,
                              light_objects, *, warn=None, area_grid: int = lights.DEFAULT_AREA_GRID,
                              texture: dict | None = None, light_range=None) -> bpy.types.Material:
    """Create (or rebuild) the comparison material ``name`` for ``method_ids`` (module doc).

    Parameters as ``materials.build_material``; ``method_ids``: one or more method ids (duplicates
    dropped, order kept). Raises KeyError for an unknown method before anything changes.
    ``texture`` ({"path", "uv_map"}): the pigment is that converted image's texel instead
    (``image_textures.add_texture_node``: the file POV-Ray reads, sampled the same way).
    ``light_range`` (a, b): only the sub-lights a … b−1 of the material's order (a batch of a render
    that sums batches: the render is linear in the lights), the ambient term only in the batch with
    sub-light 0.
    """
    methods = list(dict.fromkeys(method_ids))
    if not methods:
        raise ValueError("build_comparison_material needs at least one method")
    for m in methods:
        models.get(m)
    entries = materials.usable_lights(light_objects, warn, area_grid)
    first = 0
    if light_range is not None:
        first = int(light_range[0])
        entries = entries[first:int(light_range[1])]
    compare_tree = ensure_compare_group(methods, len(entries))
    terms_tree = ensure_light_terms_group()
    mat, nt = materials.fresh_material(name)

    def new(kind, nname, label, loc):
        n = nt.nodes.new(kind)
        n.name, n.label, n.location = nname, label, loc
        return n

    pig = new("ShaderNodeRGB", materials.N_PIGMENT, "Pigment", (-900, 300))
    rgba = tuple(pigment) + (1.0,) * (4 - len(pigment))
    pig.outputs[0].default_value = rgba[:4]
    params = {"Pigment": pig.outputs[0]}
    if texture is not None:
        params["Pigment"] = image_textures.add_texture_node(nt, texture["path"], texture.get("uv_map") or "")
    for k, (nname, label, v) in enumerate(((materials.N_AMBIENT, "Ambient", ambient),
                                           (materials.N_DIFFUSE, "Diffuse", diffuse),
                                           (materials.N_PHONG, "Phong", phong),
                                           (materials.N_SIZE, "Phong Size", phong_size))):
        node = new("ShaderNodeValue", nname, label, (-900, 100 - 100 * k))
        node.outputs[0].default_value = float(v)
        params[label] = node.outputs[0]
    cmp_node = new("ShaderNodeGroup", COMPARE_NODE, "Compare", (0, 300))
    cmp_node.node_tree = compare_tree
    for label in ("Pigment", "Ambient", "Phong", "Phong Size"):
        nt.links.new(params[label], cmp_node.inputs[label])
    for i, (ob, sub) in enumerate(entries):
        g = new("ShaderNodeGroup", TERMS_NODE.format(i), f"{ob.name} (terms)", (-500, 300 - 250 * i))
        g.node_tree = terms_tree
        for label in ("Pigment", "Diffuse", "Phong"):
            nt.links.new(params[label], g.inputs[label])
        if i == 0 and first == 0:
            nt.links.new(params["Ambient"], g.inputs["Ambient"])
        else:
            g.inputs["Ambient"].default_value = 0.0  # POV-Ray adds the ambient term once
        materials.drive_light(nt, g, ob, sub)
        for out in ("Cos", "Lit", "Base", "Light Color", "K"):
            nt.links.new(g.outputs[out], cmp_node.inputs[f"{out} {i}"])
    em = new("ShaderNodeEmission", "PA Emission", "Emission", (300, 300))
    em.inputs["Strength"].default_value = 1.0
    nt.links.new(cmp_node.outputs["Color"], em.inputs["Color"])
    out = new("ShaderNodeOutputMaterial", "PA Output", "Material Output", (500, 300))
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    mat[PROP_COMPARISON] = COMPARISON_VERSION
    mat[PROP_METHODS] = methods
    mat.diffuse_color = rgba[:4]
    return mat
