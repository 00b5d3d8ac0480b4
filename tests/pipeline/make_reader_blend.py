"""`python make_reader_blend.py KIND OUT.blend TARGET`: a small .blend (a sphere, a camera, a light) whose
one reader or writer of outside files aims at TARGET (a file or a folder outside OUT's folder).

* ``import_obj`` ``import_ply`` ``import_stl`` ``import_csv`` ``import_vdb`` ``import_text``: a
  geometry-nodes modifier whose Import node reads TARGET (an absolute path);
* ``import_linked``: an Import OBJ node whose Path comes from a String node (computed in the tree);
* ``ies``: the light's node tree has an IES Texture node reading TARGET;
* ``osl``: the sphere's material has an OSL Script node (external) reading TARGET;
* ``mesh_cache``: a Mesh Cache modifier reading TARGET (an .mdd file);
* ``point_cache``: a cloth whose point cache is external, in the folder TARGET;
* ``disk_cache``: a cloth whose point cache is on disk (``blendcache_*`` beside the file; TARGET unused);
* ``bake``: a simulation zone baked to disk in the folder TARGET;
* ``file_output``: the compositor has a File Output node writing into the folder TARGET.
"""

import shutil
import sys
from pathlib import Path

import bpy
from blendkit import aim, principled

IMPORTS = {"import_obj": "GeometryNodeImportOBJ", "import_ply": "GeometryNodeImportPLY",
           "import_stl": "GeometryNodeImportSTL", "import_csv": "GeometryNodeImportCSV",
           "import_vdb": "GeometryNodeImportVDB", "import_text": "GeometryNodeImportText",
           "import_linked": "GeometryNodeImportOBJ"}


def geometry_group(name):
    ng = bpy.data.node_groups.new(name, "GeometryNodeTree")
    ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    return ng, ng.nodes.new("NodeGroupInput"), ng.nodes.new("NodeGroupOutput")


def import_modifier(ob, kind, target):
    ng, gin, gout = geometry_group("Reader")
    imp = ng.nodes.new(IMPORTS[kind])
    imp.name = "Reader"
    if kind == "import_linked":
        s = ng.nodes.new("FunctionNodeInputString")
        s.string = target
        ng.links.new(s.outputs[0], imp.inputs["Path"])
    else:
        imp.inputs["Path"].default_value = target
    join = ng.nodes.new("GeometryNodeJoinGeometry")
    out = imp.outputs[0]
    if kind == "import_text":  # a string: drawn as curves
        curves = ng.nodes.new("GeometryNodeStringToCurves")
        ng.links.new(out, curves.inputs["String"])
        out = curves.outputs[0]
    elif out.type != "GEOMETRY":
        out = next(o for o in imp.outputs if o.type == "GEOMETRY")
    ng.links.new(out, join.inputs[0])
    ng.links.new(gin.outputs[0], join.inputs[0])
    ng.links.new(join.outputs[0], gout.inputs[0])
    ob.modifiers.new("Reader", "NODES").node_group = ng


def cloth_plane(scene):
    bpy.ops.mesh.primitive_plane_add(size=1.0, location=(0.0, 0.0, 1.5))
    plane = bpy.context.object
    plane.name = "Cloth"
    md = plane.modifiers.new("Cloth", "CLOTH")
    scene.frame_start = scene.frame_current = 1
    return md.point_cache


def main(kind, out, target):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 32, 24, 100
    bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8)
    ob = bpy.context.object
    ob.name = "Sphere"
    mat = principled("Paint", (0.8, 0.3, 0.2))
    ob.data.materials.append(mat)
    light = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    light.location = (3.0, -3.0, 4.0)
    scene.collection.objects.link(light)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.location = (0.0, -6.0, 1.0)
    aim(cam, (0.0, 0.0, 0.0))
    scene.collection.objects.link(cam)
    scene.camera = cam
    if kind in IMPORTS:
        import_modifier(ob, kind, target)
    elif kind == "ies":
        lamp = light.data
        lamp.use_nodes = True
        tree = lamp.node_tree
        ies = tree.nodes.new("ShaderNodeTexIES")
        ies.name = "Reader"
        ies.mode, ies.filepath = "EXTERNAL", target
        emission = next(n for n in tree.nodes if n.type == "EMISSION")
        tree.links.new(ies.outputs[0], emission.inputs["Strength"])
    elif kind == "osl":
        tree = mat.node_tree
        script = tree.nodes.new("ShaderNodeScript")
        script.name = "Reader"
        script.mode, script.filepath = "EXTERNAL", target
        script.outputs.new("NodeSocketColor", "Col")  # the script's output (the wheel has no oslquery)
        principled_node = next(n for n in tree.nodes if n.type == "BSDF_PRINCIPLED")
        tree.links.new(script.outputs[0], principled_node.inputs["Base Color"])
    elif kind == "mesh_cache":
        md = ob.modifiers.new("Reader", "MESH_CACHE")
        md.cache_format, md.filepath = "MDD", target
    elif kind == "point_cache":  # a real cache, written on disk beside the file, moved to TARGET
        pc = cloth_plane(scene)
        pc.name = "hostile"
        bpy.ops.wm.save_as_mainfile(filepath=out, relative_remap=False)  # the disk cache needs a saved file
        pc.use_disk_cache = True
        for frame in (1, 2, 3):
            scene.frame_set(frame)
        cache = Path(out).parent / f"blendcache_{Path(out).stem}"
        Path(target).mkdir(parents=True, exist_ok=True)
        for f in sorted(cache.iterdir()):
            shutil.move(f, Path(target) / f.name)
        cache.rmdir()
        pc.use_external, pc.filepath = True, target
    elif kind == "disk_cache":
        pc = cloth_plane(scene)
        bpy.ops.wm.save_as_mainfile(filepath=out, relative_remap=False)
        pc.use_disk_cache = True
    elif kind == "bake":
        ng, gin, gout = geometry_group("Simulated")
        sim_in = ng.nodes.new("GeometryNodeSimulationInput")
        sim_out = ng.nodes.new("GeometryNodeSimulationOutput")
        sim_in.pair_with_output(sim_out)
        ng.links.new(gin.outputs[0], sim_in.inputs[0])
        ng.links.new(sim_in.outputs[1], sim_out.inputs[1])
        ng.links.new(sim_out.outputs[0], gout.inputs[0])
        md = ob.modifiers.new("Simulated", "NODES")
        md.node_group = ng
        bpy.ops.wm.save_as_mainfile(filepath=out, relative_remap=False)
        md.bake_target, md.bake_directory = "DISK", target
        scene.frame_start, scene.frame_end = 1, 3
        with bpy.context.temp_override(object=ob, active_object=ob):  # a real bake in TARGET
            bpy.ops.object.geometry_node_bake_single(session_uid=ob.session_uid, modifier_name=md.name,
                                                     bake_id=md.bakes[0].bake_id)
    elif kind == "file_output":
        tree = bpy.data.node_groups.new("Compositing", "CompositorNodeTree")
        scene.compositing_node_group = tree
        scene.render.use_compositing = True
        rl = tree.nodes.new("CompositorNodeRLayers")
        fo = tree.nodes.new("CompositorNodeOutputFile")
        fo.directory, fo.file_name = target, "written"
        fo.file_output_items.new("RGBA", "Image")
        tree.links.new(rl.outputs["Image"], fo.inputs["Image"])
    else:
        raise SystemExit(f"unknown kind {kind}")
    bpy.ops.wm.save_as_mainfile(filepath=out, relative_remap=False)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3])
