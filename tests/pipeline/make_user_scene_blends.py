"""Write one .blend of a user-scene class (issue 18): `python make_user_scene_blends.py KIND OUT.blend`.

* ``zero-normal``: a smooth sheet folded flat onto itself (a shared edge whose two faces point
  opposite ways, so Blender's vertex normals there are zero-length), beside a sphere;
* ``view-layers``: three view layers; the active one ("Viewport", as a 2.7x file converts it) is
  not enabled for rendering, "Render A" excludes the collection "Only in B", "Render B" has it;
* ``scenes``: two scenes with other objects: "Main" (the active one) and "Other";
* ``coinciding``: three tiles (boxes, each its colour, one inside out) whose tops lie in one plane and
  overlap (z-fighting), and a cone resting on one (its base on the top: not coinciding);
* ``sharp-quads`` and ``sharp-quads-layer``: a smooth-shaded grid, displaced (non-planar quads), every
  edge marked sharp; without (Cycles: flat per triangle) and with (Cycles: vertex normals) a
  ``sharp_face`` attribute that says no face is sharp;
* ``linked``: a sphere linked from OUT-lib.blend (its material slot read-only), and an object
  linked from OUT-gone.blend, which is then deleted (a missing library);
* ``legacy``: spheres with a Diffuse BSDF, a Glossy BSDF and a Mix Shader of both (Fac 0.3);
* ``holdout``: a sphere that is a holdout and a collection that is one in the view layer;
* ``clip``: the camera's clip_start cuts into a sphere (its inside shows) and clip_end cuts a
  floor and a far sphere.
"""

import sys

import bpy
from blendkit import aim, mesh_object, node_material, principled


def _camera_and_light(scene, light=True):
    cam = bpy.data.objects.new(f"Camera {scene.name}", bpy.data.cameras.new(f"Camera {scene.name}"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, -7.0, 3.0)
    aim(cam, (0.0, 0.0, 0.0))
    scene.camera = cam
    if light:
        data = bpy.data.lights.new(f"Lamp {scene.name}", "POINT")
        data.energy = 800.0
        ob = bpy.data.objects.new(f"Lamp {scene.name}", data)
        scene.collection.objects.link(ob)
        ob.location = (-3.0, -4.0, 4.0)


def _sphere(name, loc, colour, collection=None):
    import bmesh

    return mesh_object(name, lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=32, v_segments=16, radius=0.8),
                       loc, material=principled(name, colour, 0.35), collection=collection)


def zero_normal(scene):
    _camera_and_light(scene)
    _sphere("Ball", (-1.2, 0.0, 0.0), (0.8, 0.3, 0.2))
    me = bpy.data.meshes.new("Folded sheet")
    # vertex 3 sits on vertex 1: the two faces cover each other, their normals cancel at 0 and 2
    me.from_pydata([(0, 0, 0), (1.5, 0, 0), (0, 0, 1.5), (1.5, 0, 0)], [], [(0, 1, 2), (0, 2, 3)])
    me.shade_smooth()
    me.materials.append(principled("Sheet", (0.3, 0.6, 0.8), 0.3))
    ob = bpy.data.objects.new("Folded sheet", me)
    scene.collection.objects.link(ob)
    ob.location = (0.4, 0.0, -0.6)
    ob.rotation_euler = (0.0, 0.3, 0.5)


def view_layers(scene):
    _camera_and_light(scene)
    _sphere("Always", (-1.2, 0.0, 0.0), (0.8, 0.3, 0.2))
    only_b = bpy.data.collections.new("Only in B")
    scene.collection.children.link(only_b)
    _sphere("B only", (1.2, 0.0, 0.0), (0.2, 0.7, 0.3), collection=only_b)
    first = scene.view_layers[0]
    first.name = "Viewport"
    a = scene.view_layers.new("Render A")
    scene.view_layers.new("Render B")
    a.layer_collection.children["Only in B"].exclude = True
    first.use = False


def scenes(scene):
    scene.name = "Main"
    _camera_and_light(scene)
    _sphere("Main ball", (0.0, 0.0, 0.0), (0.8, 0.3, 0.2))
    other = bpy.data.scenes.new("Other")
    _camera_and_light(other)
    for k in range(2):
        _sphere(f"Other ball {k}", (-1.0 + 2.0 * k, 0.0, 0.0), (0.2, 0.4, 0.8), collection=other.collection)
    other.render.resolution_x, other.render.resolution_y = scene.render.resolution_x, scene.render.resolution_y


def clip(scene):
    import bmesh

    _camera_and_light(scene)
    _sphere("Cut ball", (0.0, -4.5, 1.8), (0.8, 0.3, 0.2))  # ~2.7 in front of the camera: cut at 2.5
    _sphere("Far ball", (1.5, 3.5, 0.0), (0.2, 0.4, 0.8))
    floor = mesh_object("Floor", lambda bm: bmesh.ops.create_grid(bm, x_segments=4, y_segments=4, size=12.0),
                        smooth=False, material=principled("Floor", (0.6, 0.6, 0.6), 0.5))
    floor.location.z = -1.0
    scene.camera.data.clip_start, scene.camera.data.clip_end = 2.5, 10.0


def coinciding(scene):
    import bmesh

    _camera_and_light(scene)
    bpy.data.objects["Lamp Scene"].location = (0.5, 4.0, 3.0)  # behind the tiles: a highlight on their tops
    colours = ((0.6, 0.5, 0.3), (0.2, 0.4, 0.7), (0.7, 0.2, 0.2))  # each its own: z-fighting shows in shading
    for k, (x, y) in enumerate(((-0.6, 0.0), (0.5, 0.3), (0.0, -0.5))):
        def box(bm, k=k):
            bmesh.ops.create_cube(bm, size=2.0)
            for v in bm.verts:
                v.co.z = 0.0 if v.co.z > 0 else -0.4 - 0.1 * k  # equal tops, different depths
            if k == 2:  # inside out (normals in): its top faces down, and z-fights all the same
                bmesh.ops.reverse_faces(bm, faces=bm.faces)
        mesh_object(f"Tile {k}", box, (x, y, 0.0), smooth=False, material=principled(f"Tile {k}", colours[k], 0.4))

    def cone(bm):  # resting on Tile 1: its base coincides with the top, hidden by its own body
        bmesh.ops.create_cone(bm, cap_ends=True, segments=16, radius1=0.3, radius2=0.0, depth=0.6)
        for v in bm.verts:
            v.co.z += 0.3
    mesh_object("Cone", cone, (0.9, 0.6, 0.0), smooth=False, material=principled("Cone", (0.8, 0.8, 0.8), 0.4))


def sharp_quads(scene, layer=False):
    import bmesh

    _camera_and_light(scene)
    bpy.data.objects["Lamp Scene"].location = (0.5, 4.0, 3.0)  # behind: highlights on the bumps

    def bumpy(bm):
        bmesh.ops.create_grid(bm, x_segments=14, y_segments=14, size=2.5)
        for v in bm.verts:
            v.co.z = 0.35 * ((hash((round(v.co.x, 3), round(v.co.y, 3))) % 1000) / 1000.0 - 0.5)

    ob = mesh_object("Bumpy", bumpy, (0.0, 0.0, -0.5), smooth=True, material=principled("Rock", (0.6, 0.6, 0.55), 0.3))
    for e in ob.data.edges:
        e.use_edge_sharp = True
    attr = ob.data.attributes.get("sharp_face")
    if layer and attr is None:
        ob.data.attributes.new("sharp_face", "BOOLEAN", "FACE")  # all False: no face sharp
    elif not layer and attr is not None:
        ob.data.attributes.remove(attr)


def linked(scene, out):
    import os

    for lib, name in ((out[:-6] + "-lib.blend", "Linked ball"), (out[:-6] + "-gone.blend", "Gone ball")):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        _sphere(name, (0.9, 0.0, 0.0), (0.2, 0.5, 0.8))
        bpy.ops.wm.save_as_mainfile(filepath=lib)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    _camera_and_light(scene)
    _sphere("Local ball", (-0.9, 0.0, 0.0), (0.8, 0.3, 0.2))
    for lib, name in ((out[:-6] + "-lib.blend", "Linked ball"), (out[:-6] + "-gone.blend", "Gone ball")):
        with bpy.data.libraries.load(lib, link=True) as (src, dst):
            dst.objects = [name]
        scene.collection.objects.link(dst.objects[0])
    bpy.ops.wm.save_as_mainfile(filepath=out)
    os.unlink(out[:-6] + "-gone.blend")


def legacy(scene):
    import bmesh

    _camera_and_light(scene)
    bpy.data.objects["Lamp Scene"].location = (0.5, -6.0, 4.0)

    def material(name, kinds):
        mat, nt, out = node_material(name)
        made = []
        for kind, colour in kinds:
            n = nt.nodes.new(kind)
            n.inputs["Color"].default_value = (*colour, 1.0)
            if "Roughness" in n.inputs:
                n.inputs["Roughness"].default_value = 0.3
            made.append(n)
        if len(made) == 1:
            nt.links.new(made[0].outputs[0], out.inputs["Surface"])
        else:
            mix = nt.nodes.new("ShaderNodeMixShader")
            mix.inputs[0].default_value = 0.3
            nt.links.new(made[0].outputs[0], mix.inputs[1])
            nt.links.new(made[1].outputs[0], mix.inputs[2])
            nt.links.new(mix.outputs[0], out.inputs["Surface"])
        return mat

    for k, (name, kinds) in enumerate((("Diffuse", [("ShaderNodeBsdfDiffuse", (0.8, 0.2, 0.1))]),
                                       ("Glossy", [("ShaderNodeBsdfGlossy", (0.2, 0.3, 0.9))]),
                                       ("Mixed", [("ShaderNodeBsdfDiffuse", (0.1, 0.7, 0.2)),
                                                  ("ShaderNodeBsdfGlossy", (1.0, 1.0, 1.0))]))):
        mesh_object(name, lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=32, v_segments=16, radius=0.8),
                    (-2.0 + 2.0 * k, 0.0, 0.0), material=material(name, kinds))


def holdout(scene):
    _camera_and_light(scene)
    _sphere("Held ball", (-1.2, 0.0, 0.0), (0.8, 0.3, 0.2)).is_holdout = True
    held = bpy.data.collections.new("Held")
    scene.collection.children.link(held)
    _sphere("Ball in held", (1.2, 0.0, 0.0), (0.2, 0.7, 0.3), collection=held)
    _sphere("Plain ball", (0.0, 1.5, 0.0), (0.3, 0.3, 0.8))
    bpy.context.view_layer.layer_collection.children["Held"].holdout = True


KINDS = {"holdout": holdout, "legacy": legacy, "coinciding": coinciding, "sharp-quads": sharp_quads,
         "sharp-quads-layer": lambda scene: sharp_quads(scene, layer=True), "clip": clip, "zero-normal": zero_normal, "view-layers": view_layers, "scenes": scenes}


def main(kind, out):
    if kind == "linked":  # several files of its own
        return linked(None, out)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    KINDS[kind](bpy.context.scene)
    bpy.ops.wm.save_as_mainfile(filepath=out)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(*args)
