"""Write a .blend whose only content is a collection linked from a library beside it:
`python make_library_blend.py OUT_DIR`.

OUT_DIR/user/lib.blend: a collection ``Props`` holding a UV sphere ``Ball`` with material ``LibRed``
(a Principled BSDF, red) and a quad ``Tile`` whose material ``LibTiled`` reads an image saved as
``//tex/lib.png`` beside the library (a side file that only the library names).
OUT_DIR/user/main.blend: no camera, no light, no mesh of its own; an empty instancing ``Props``
linked from ``//lib.blend`` (a collection instance). Without its library it has nothing to frame.
"""

import sys
from pathlib import Path

import bpy
from blendkit import mesh_object, node_material, principled


def sphere(bm):
    import bmesh

    bmesh.ops.create_uvsphere(bm, u_segments=24, v_segments=12, radius=0.8)


def quad(bm):
    import bmesh

    bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=0.6)


def library(user: Path) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.filepaths.save_version = 0  # no .blend1 files
    bpy.ops.wm.save_as_mainfile(filepath=str(user / "lib.blend"))  # so that // means user/
    props = bpy.data.collections.new("Props")
    bpy.context.scene.collection.children.link(props)
    mesh_object("Ball", sphere, material=principled("LibRed", (0.8, 0.1, 0.05)), collection=props)
    img = bpy.data.images.new("lib", 4, 4, alpha=False)
    img.pixels.foreach_set([v for k in range(16) for v in ((k % 4) / 3, (k // 4) / 3, 0.5, 1.0)])
    img.filepath_raw = str(user / "tex" / "lib.png")
    img.file_format = "PNG"
    img.save()
    img.source, img.filepath = "FILE", "//tex/lib.png"
    mat, nt, out = node_material("LibTiled")
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = img
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    tile = mesh_object("Tile", quad, location=(1.6, 0.0, 0.0), smooth=False, material=mat, collection=props)
    tile.data.uv_layers.new(name="UVMap")
    bpy.ops.wm.save_as_mainfile(filepath=str(user / "lib.blend"))


def main_file(user: Path) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.filepaths.save_version = 0
    bpy.ops.wm.save_as_mainfile(filepath=str(user / "main.blend"))
    with bpy.data.libraries.load("//lib.blend", link=True, relative=True) as (src, dst):
        dst.collections = ["Props"]
    inst = bpy.data.objects.new("Props instance", None)
    inst.instance_type, inst.instance_collection = "COLLECTION", dst.collections[0]
    bpy.context.scene.collection.objects.link(inst)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 160, 120
    bpy.ops.wm.save_as_mainfile(filepath=str(user / "main.blend"), relative_remap=True)


def main(out_dir):
    user = Path(out_dir) / "user"
    (user / "tex").mkdir(parents=True, exist_ok=True)
    library(user)
    main_file(user)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1 if "--" in sys.argv else 1])
