"""Procedural Base Color baked to an image by Cycles in the working copy, then compared like an image texture.

A material whose colour socket (a Principled BSDF's Base Color, a Diffuse BSDF's Color:
``material_params.colour_socket``) is fed by a network that :func:`image_textures.find` does not take
as it is (a Noise, Wave, Checker, Gradient texture, a node group, an image on other coordinates…)
would give both renderers the socket's own value. :func:`bake_procedural` runs before the
extraction, in the extraction's working copy only: per such material, Cycles bakes the network
(its colour through an Emission shader, ``EMIT``, one sample) to a float image of
:data:`SIZE` × :data:`SIZE` texels on the UV map the mesh renders with, and the material's socket
is then fed by that image on that UV map, so the extraction converts it like any image texture
(``image_textures``: a 16-bit linear PNG that POV-Ray and the comparison material both read with
the nearest texel, repeated). The side is a power of two: ``u · SIZE`` is exact in single and
double precision alike, so both renderers pick the same texel up to the UV's own rounding.

Baked only where the result is one image per material: the material on objects of ONE mesh
(instances of it included) in the view layer; otherwise the socket's value, as before, and a
warning saying why. A mesh without a UV map gets one, :data:`BAKE_UV`, by Smart UV Project
(:func:`make_uvs`) in the working copy; the Blender stage makes the same map in its own copy
(:func:`ensure_uvs`: the same operator on the same mesh gives the same UVs), so both renderers
read the texels at the same UVs. Each bake is said (its size, its seconds, its mesh).
"""

from __future__ import annotations

import time

from ..core.untrusted import display_name

SIZE = 512  # texels per side (module doc: a power of two)
MARGIN = 16  # texels the bake extends past each UV island (a pixel on an island's edge reads no void)
NODE = "PA Baked"  # the Image Texture node added to a baked material (and its UV Map: NODE + " UV")
BAKE_UV = "PA Bake UV"  # the UV map made for a bake where a mesh has none
ANGLE_LIMIT = 1.15192  # Smart UV Project's angle limit (radians: its default, 66°)
ISLAND_MARGIN = 0.01  # of the UV square between islands: the bake's margin lands in no other island
BAKED: list = []  # the last bake_procedural's bakes ({"material", "mesh", "object", "size", "seconds"})


def _candidates():
    """(material, colour socket) of each material whose colour network is not taken as it is."""
    import bpy

    from . import image_textures, material_params

    out = []
    for mat in bpy.data.materials:
        if mat.node_tree is None or mat.library is not None:
            continue
        _, src = material_params.params_for_material(mat)
        sock = material_params.colour_socket(mat, src)
        found = image_textures.find(sock)
        if found is not None and found.status == "flat" and sock.node.id_data == mat.node_tree:
            out.append((mat, sock))
    return out


def _users(mat, view_layer) -> list:
    """The mesh objects of the view layer with ``mat`` in a slot."""
    return [ob for ob in view_layer.objects if ob.type == "MESH"
            and any(s.material == mat for s in ob.material_slots)]


def _uv_name(mesh) -> str | None:
    layer = next((u for u in mesh.uv_layers if u.active_render), None)
    return None if layer is None else layer.name


def make_uvs(ob) -> str:
    """A UV map :data:`BAKE_UV` on ``ob``'s mesh by Smart UV Project (deterministic: the same mesh
    gives the same UVs in every session), the selection, active object and mode restored."""
    import bpy

    me = ob.data
    if BAKE_UV in me.uv_layers:
        return BAKE_UV
    vl = bpy.context.view_layer
    saved_sel = [(o, o.select_get()) for o in vl.objects]
    saved_active = vl.objects.active
    saved_hide = (ob.hide_get(), ob.hide_viewport)
    layer = me.uv_layers.new(name=BAKE_UV)
    me.uv_layers.active = layer
    try:
        for o in vl.objects:
            o.select_set(False)
        ob.hide_set(False)
        ob.hide_viewport = False
        ob.select_set(True)
        vl.objects.active = ob
        bpy.ops.object.mode_set(mode="EDIT")
        try:
            bpy.ops.mesh.select_all(action="SELECT")
            bpy.ops.uv.smart_project(angle_limit=ANGLE_LIMIT, island_margin=ISLAND_MARGIN, scale_to_bounds=False)
        finally:
            bpy.ops.object.mode_set(mode="OBJECT")
    finally:
        for o, sel in saved_sel:
            o.select_set(sel)
        vl.objects.active = saved_active
        ob.hide_set(saved_hide[0])
        ob.hide_viewport = saved_hide[1]
    return BAKE_UV


def ensure_uvs(textures: dict | None) -> int:
    """In the Blender stage's working copy: the :data:`BAKE_UV` map the extraction made, on each mesh
    of the view layer whose material's texture (``textures``: material name → {"uv_map", …}, the
    render job's) reads it. Returns how many meshes got it."""
    import bpy

    names = {m for m, t in (textures or {}).items() if (t or {}).get("uv_map") == BAKE_UV}
    done = set()
    for ob in list(bpy.context.view_layer.objects):
        if ob.type != "MESH" or ob.data.name_full in done or BAKE_UV in ob.data.uv_layers:
            continue
        if any(s.material is not None and s.material.name in names for s in ob.material_slots):
            make_uvs(ob)
            done.add(ob.data.name_full)
    return len(done)


def _bake_one(mat, sock, ob, uv: str, size: int):
    """A float image of ``mat``'s colour network baked on ``ob``'s UV map ``uv`` (module doc)."""
    import bpy

    img = bpy.data.images.new(f"{NODE} {mat.name}", size, size, alpha=False, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"  # the baked values are scene linear, kept as they are
    tmp = mat.copy()
    nt = tmp.node_tree
    src = next(s for s in nt.nodes[sock.node.name].inputs if s.identifier == sock.identifier)
    from_socket = src.links[0].from_socket
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Strength"].default_value = 1.0
    nt.links.new(from_socket, em.inputs["Color"])
    out = nt.get_output_node("CYCLES") or nt.nodes.new("ShaderNodeOutputMaterial")
    for name in ("Displacement", "Volume"):
        for link in list(out.inputs[name].links):
            nt.links.remove(link)
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    target = nt.nodes.new("ShaderNodeTexImage")
    target.image = img
    for n in nt.nodes:
        n.select = False
    target.select = True
    nt.nodes.active = target
    slots = [(s, s.material) for s in ob.material_slots]
    scene, vl = bpy.context.scene, bpy.context.view_layer
    r, c = scene.render, scene.cycles
    saved_r = {k: getattr(r, k) for k in ("engine",)}
    saved_c = {k: getattr(c, k) for k in ("samples", "use_denoising", "device") if hasattr(c, k)}
    saved_sel = [(o, o.select_get()) for o in vl.objects]
    saved_active = vl.objects.active
    saved_hide = (ob.hide_get(), ob.hide_viewport, ob.hide_render)
    try:
        for s, _ in slots:
            s.material = tmp
        r.engine = "CYCLES"
        c.samples, c.use_denoising, c.device = 1, False, "CPU"
        for o in vl.objects:
            o.select_set(False)
        ob.hide_set(False)
        ob.hide_viewport = ob.hide_render = False
        ob.select_set(True)
        vl.objects.active = ob
        from .blend_open import blender_quiet

        with blender_quiet():
            bpy.ops.object.bake(type="EMIT", uv_layer=uv, margin=MARGIN, use_clear=True, target="IMAGE_TEXTURES")
    finally:
        for s, m in slots:
            s.material = m
        for k, v in saved_r.items():
            setattr(r, k, v)
        for k, v in saved_c.items():
            setattr(c, k, v)
        for o, sel in saved_sel:
            o.select_set(sel)
        vl.objects.active = saved_active
        ob.hide_set(saved_hide[0])
        ob.hide_viewport, ob.hide_render = saved_hide[1], saved_hide[2]
        bpy.data.materials.remove(tmp)
    return img


def _feed(mat, sock, img, uv: str) -> None:
    """``mat``'s colour socket fed by ``img`` on UV map ``uv`` (what ``image_textures.find`` takes)."""
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.name = tex.label = NODE
    tex.image, tex.interpolation, tex.extension = img, "Closest", "REPEAT"
    uvn = nt.nodes.new("ShaderNodeUVMap")
    uvn.name = uvn.label = NODE + " UV"
    uvn.uv_map = uv
    nt.links.new(uvn.outputs["UV"], tex.inputs["Vector"])
    nt.links.new(tex.outputs["Color"], sock)


def bake_procedural(size: int = SIZE) -> list[str]:
    """Bake every procedural colour network of the open file (module doc); the facts and warnings."""
    import bpy

    vl = bpy.context.view_layer
    said: list[str] = []
    BAKED.clear()
    for mat, sock in _candidates():
        name = display_name(mat.name)
        users = _users(mat, vl)
        meshes = {ob.data.name_full for ob in users}
        if not users:
            continue  # not on a mesh of the view layer: nothing shows it (or geometry nodes set it)
        if len(meshes) > 1:
            said.append(f"material {name}: Base Color network not baked: it is on {len(meshes)} meshes "
                        "(one image per material)")
            continue
        ob = users[0]
        uv = _uv_name(ob.data)
        t0 = time.perf_counter()
        made = uv is None
        try:
            if made:
                uv = make_uvs(ob)
            img = _bake_one(mat, sock, ob, uv, size)
        except (RuntimeError, KeyError, StopIteration) as e:
            said.append(f"material {name}: Base Color network not baked: Cycles could not bake it "
                        f"({str(e).strip()[:200]})")
            continue
        seconds = time.perf_counter() - t0
        _feed(mat, sock, img, uv)
        BAKED.append({"material": mat.name, "mesh": ob.data.name, "object": ob.name, "size": [size, size],
                      "seconds": round(seconds, 3), "uv_map": uv, "uv_made": made})
        how = " (made by Smart UV Project in the working copy: the mesh has none)" if made else ""
        said.append(f"material {name}: Base Color network baked by Cycles to a {size} × {size} image on UV map "
                    f"{display_name(uv)}{how} of mesh {display_name(ob.data.name)} in {seconds:.2f} s, compared as "
                    "an image texture")
    return said
