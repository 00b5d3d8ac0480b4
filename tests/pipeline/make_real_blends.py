"""Small synthetic .blend files, one per failure class of real user files (issue 9):
`python make_real_blends.py KIND OUT.blend`; KIND in KINDS.

* freestyle — Freestyle on (the extraction render crashed with SIGSEGV on such files);
* multi-material — a backdrop with two material slots per face that mixes flat and smooth faces
  (no custom normals, no sharp edge): Cycles shades its smooth faces with vertex normals;
* hidden-layer — as a Blender 2.7x file opens: a collection hidden for render and viewport holds
  a point light (never evaluated, so its matrix_world is stale) and a mesh;
* no-camera — an asset file: meshes only, no camera, no light;
* huge-plane — a 2×2 plane scaled by −3162 seen at a grazing angle, clip_end 100: Blender clips the
  far plane, POV-Ray does not (a coverage difference, not a shading one);
* near-threshold — orthographic camera, Emission materials on a subdivided armature-deformed mesh,
  array/displace/shrinkwrap modifiers, a text object whose font file is missing;
* near-threshold-bright — the same under strong lights (POV-Ray's 16-bit scale S ≈ 21).
"""

import math
import shutil
import sys
import tempfile
from pathlib import Path

import bpy
from blendkit import aim, node_material, principled
from blendkit import mesh_object as _mesh_object

KINDS = ("freestyle", "multi-material", "hidden-layer", "no-camera", "huge-plane", "near-threshold",
         "near-threshold-bright")


def reset(res=(160, 90)):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    s = bpy.context.scene
    s.render.resolution_x, s.render.resolution_y, s.render.resolution_percentage = *res, 100
    return s


def link(ob, coll=None):
    (coll or bpy.context.scene.collection).objects.link(ob)
    return ob


def camera(location, target, ortho_scale=None, clip_end=100.0):
    cam = bpy.data.cameras.new("Camera")
    if ortho_scale:
        cam.type, cam.ortho_scale = "ORTHO", ortho_scale
    cam.clip_end = clip_end
    ob = link(bpy.data.objects.new("Camera", cam))
    ob.location = location
    aim(ob, target)
    bpy.context.scene.camera = ob
    return ob


def light(name, kind, energy, location, target=(0, 0, 0), coll=None):
    data = bpy.data.lights.new(name, kind)
    data.energy = energy
    ob = link(bpy.data.objects.new(name, data), coll)
    ob.location = location
    aim(ob, target)
    return ob


def emission(name, colour):
    mat, nt, out = node_material(name)
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = (*colour, 1.0)
    nt.links.new(em.outputs[0], out.inputs["Surface"])
    return mat


def mesh(name, make, location=(0, 0, 0), smooth=True, coll=None):
    return _mesh_object(name, make, location, smooth, collection=coll)


def sphere(name, location, radius=1.0, smooth=True, coll=None):
    import bmesh

    return mesh(name, lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=24, v_segments=12, radius=radius),
                location, smooth, coll)


def make_freestyle():
    s = reset()
    s.render.use_freestyle = True
    camera((0, -6, 2), (0, 0, 0))
    light("Lamp", "POINT", 1000.0, (3, -4, 5))
    sphere("Ball", (0, 0, 0)).data.materials.append(principled("Red", (0.8, 0.1, 0.1)))


def make_multi_material():
    """A cyclorama: a floor and a wall bent into each other, smooth; the back wall is one flat face."""

    reset()
    camera((0, -7, 2.2), (0, 0, 0.8))
    # lights summing to 1.2: POV-Ray's 16-bit scale stays under 2 (quantisation ≈ 7e-6 mean)
    light("Sun", "SUN", 0.8, (2, -3, 5))
    light("Lamp", "POINT", 400.0, (-2.5, -2, 2.5))

    def make(bm):
        profile = [(y, 0.0) for y in (-4.0, -3.0, -2.0, -1.0)]  # the floor, then a quarter circle up
        profile += [(2 * math.sin(a), 2 - 2 * math.cos(a)) for a in (math.radians(d) for d in range(0, 91, 15))]
        rows = [[bm.verts.new((x, y, z)) for x in (-4, -2, 0, 2, 4)] for y, z in profile]
        for r0, r1 in zip(rows, rows[1:], strict=False):
            for j in range(4):
                bm.faces.new((r0[j], r0[j + 1], r1[j + 1], r1[j]))
        top = [bm.verts.new((x, 2.0, 4.0)) for x in (-4, -2, 0, 2, 4)]
        bm.faces.new([*rows[-1], *reversed(top)])  # the flat back wall: one n-gon

    ob = mesh("Backdrop", make)
    me = ob.data
    me.materials.append(principled("Floor", (0.7, 0.3, 0.2), 0.3))
    me.materials.append(principled("Wall", (0.2, 0.4, 0.7), 0.5))
    for p in me.polygons:
        wall = p.center.z > 1.0
        p.material_index = 1 if wall else 0
        p.use_smooth = len(p.vertices) == 4  # the n-gon is flat, its neighbours smooth
    sphere("Ball", (0.5, -1.0, 0.8), 0.8).data.materials.append(principled("Gold", (0.9, 0.7, 0.2), 0.25))


def make_hidden_layer():
    s = reset()
    camera((0, -7, 2.5), (0, 0, 0.5))
    light("Sun", "SUN", 1.5, (1, -3, 4))
    hidden = bpy.data.collections.new("Layer 2")
    s.collection.children.link(hidden)
    hidden.hide_render = hidden.hide_viewport = True
    lamp = light("Hidden lamp", "POINT", 2000.0, (0, 0, 0), coll=hidden)
    lamp.location = (1.5, -2.0, 3.0)  # never evaluated: matrix_world stays at the origin in the file
    sphere("Hidden ball", (2, 0, 0), coll=hidden)
    sphere("Ball", (0, 0, 0.5)).data.materials.append(principled("Green", (0.2, 0.7, 0.3)))


def make_no_camera():
    import bmesh

    reset((1920, 1080))
    sphere("Bun", (0, 0, 0.6), 1.0).data.materials.append(principled("Bun", (0.8, 0.5, 0.2), 0.45))
    patty = mesh("Patty", lambda bm: bmesh.ops.create_cone(bm, cap_ends=True, segments=32, radius1=1.2,
                                                           radius2=1.2, depth=0.3), (0, 0, 0.0), True)
    patty.data.materials.append(principled("Patty", (0.3, 0.15, 0.1), 0.6))
    mesh("Plate", lambda bm: bmesh.ops.create_cube(bm, size=1.0), (1.8, 0.4, -0.2), False).scale = (0.6, 0.6, 0.1)


def make_huge_plane():
    import bmesh

    reset((160, 90))
    camera((0, -6, 2.0), (0, 60, 1.2), clip_end=100.0)
    light("Sun", "SUN", 1.5, (1, -2, 4))
    plane = mesh("Ground", lambda bm: bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=1.0), smooth=False)
    plane.scale = (-3162.0, -3162.0, -3162.0)
    plane.data.materials.append(principled("Ground", (0.5, 0.5, 0.45), 0.6))
    sphere("Ball", (0, 0, 1.0)).data.materials.append(principled("Red", (0.8, 0.1, 0.1), 0.3))


def make_near_threshold(out: Path, bright=False):
    import bmesh

    reset((160, 90))
    camera((6, -8, 5), (0, 0, 0.5), ortho_scale=9.0)
    light("Key", "POINT", 8000.0 if bright else 1500.0, (4, -5, 6))
    light("Fill", "SUN", 6.0 if bright else 0.5, (-3, -2, 4))
    # subdivided, armature-deformed column with an Emission material
    col = mesh("Column", lambda bm: bmesh.ops.create_cone(bm, cap_ends=True, segments=12, radius1=0.5,
                                                          radius2=0.5, depth=3.0), (-2, 0, 1.5), True)
    col.data.materials.append(emission("Glow", (0.9, 0.4, 0.1)))
    arm = bpy.data.armatures.new("Rig")
    rig = link(bpy.data.objects.new("Rig", arm))
    rig.location = (-2, 0, 0)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    b1 = arm.edit_bones.new("Base")
    b1.head, b1.tail = (0, 0, 0), (0, 0, 1.5)
    b2 = arm.edit_bones.new("Top")
    b2.head, b2.tail, b2.parent = (0, 0, 1.5), (0, 0, 3.0), b1
    bpy.ops.object.mode_set(mode="OBJECT")
    rig.pose.bones["Top"].rotation_mode = "XYZ"
    rig.pose.bones["Top"].rotation_euler = (0.5, 0.0, 0.3)
    col.parent = rig
    col.location = (0, 0, 1.5)
    col.modifiers.new("Armature", "ARMATURE").object = rig
    for name in ("Base", "Top"):
        g = col.vertex_groups.new(name=name)
        for v in col.data.vertices:
            w = min(1.0, max(0.0, (v.co.z + 1.5) / 3.0))
            g.add([v.index], w if name == "Top" else 1 - w, "REPLACE")
    sub = col.modifiers.new("Subdivision", "SUBSURF")
    sub.levels, sub.render_levels = 1, 2
    # array + displace + shrinkwrap
    bar = mesh("Bars", lambda bm: bmesh.ops.create_cube(bm, size=0.6), (0.5, 0.5, 0.3), False)
    arr = bar.modifiers.new("Array", "ARRAY")
    arr.count, arr.relative_offset_displace = 4, (1.3, 0.0, 0.0)
    bar.modifiers.new("Subdivision", "SUBSURF").render_levels = 2
    disp = bar.modifiers.new("Displace", "DISPLACE")
    tex = bpy.data.textures.new("Noise", "CLOUDS")
    tex.noise_scale = 0.4
    disp.texture, disp.strength = tex, 0.15
    bar.data.materials.append(principled("Steel", (0.6, 0.6, 0.65), 0.3))
    ball = sphere("Target", (1.5, 2.5, 0.5), 1.2)
    ball.data.materials.append(principled("Clay", (0.7, 0.5, 0.4), 0.5))
    skin = mesh("Skin", lambda bm: bmesh.ops.create_grid(bm, x_segments=8, y_segments=8, size=1.0), (1.5, 2.5, 2.2))
    sw = skin.modifiers.new("Shrinkwrap", "SHRINKWRAP")
    sw.target, sw.wrap_method, sw.offset = ball, "PROJECT", 0.02
    sw.use_negative_direction = True
    skin.data.materials.append(principled("Skin", (0.3, 0.6, 0.6), 0.4))
    # text whose font file is missing when the file is opened: Blender falls back to its own font
    tmp = Path(tempfile.mkdtemp())
    src = next(Path(bpy.utils.system_resource("DATAFILES", path="fonts")).glob("DejaVuSansMono*"))
    font_file = tmp / ("gone" + src.suffix)
    shutil.copy(src, font_file)
    txt = bpy.data.curves.new("Label", "FONT")
    txt.body, txt.extrude, txt.bevel_depth = "Hi", 0.1, 0.02
    txt.font = bpy.data.fonts.load(str(font_file))
    label = link(bpy.data.objects.new("Label", txt))
    label.location, label.rotation_euler = (-1.0, -2.0, 0.0), (math.radians(60), 0, 0)
    txt.materials.append(principled("Ink", (0.1, 0.1, 0.12), 0.2))
    bpy.ops.wm.save_as_mainfile(filepath=str(out))
    shutil.rmtree(tmp)


def main(kind: str, out: str):
    if kind not in KINDS:
        raise SystemExit(f"unknown kind {kind!r}: one of {', '.join(KINDS)}")
    if kind.startswith("near-threshold"):
        return make_near_threshold(Path(out), bright=kind.endswith("bright"))
    globals()["make_" + kind.replace("-", "_")]()
    bpy.ops.wm.save_as_mainfile(filepath=str(out))


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(args[0], args[1])
