"""`python real_file_check.py BLEND OUT_DIR [WIDTH] [--no-auto-camera] [--corner-normals] [--bracket] [--plain-lights]
[--one-binding-per-mesh] [--slots-only]`: one user file through every stage (--corner-normals: extract with Blender's
corner normals everywhere, as before; --one-binding-per-mesh: every instance of a mesh exported with
the first instance's materials and object id, the positive control of per-instance bindings;
--slots-only: the Blender stage converts slot materials only, not those geometry nodes set;
--plain-lights: POV-Ray gets every spot and area sub-light as a plain point light, no cone, no cosine;
--scene=NAME: compare that scene; --raw-normals: zero-length normals left as Blender gives them, as before;
--every-layer: the file's view layers left as they are, as before; --no-clip: POV-Ray not clipped
to the camera's clip range, as before; --linked-as-is: linked data not made local, as before;
--no-legacy: Diffuse/Glossy materials get the default finish, as before; --polygon-normals: a FACE-domain mesh's triangles get their
polygon's normal, as before; --no-coplanar: objects with coinciding faces are not counted as one;
--coplanar-facing: faces coincide only when they face the same way; --shade-merged: shading also on
pixels where the renderers show different objects of a coinciding group (both as before);
--pano-mirrored / --pano-orthonormal: POV-Ray's spherical camera turned about −up (mirrored), or with
its up made perpendicular to its direction (a plain rotated frame: wrong for a range off-centre in latitude);
--pano-plane-clip: a panorama clipped by the depth planes of a perspective camera;
--mesh-camera-centres: POV-Ray's mesh camera looking each pixel up at its centre (not where POV-Ray 3.7.0 does);
--holdouts-kept: holdouts left as they are in the Blender stage's working copy; --camera-invisible-shown: objects not visible
to camera rays exported like the others (both as before);
--fan-normals: a CORNER-domain mesh's corner normals as Blender gives them (one per fan, not Cycles' one per
vertex of its split copy); --flat-ng: a CORNER-domain mesh's flat faces' triangles flat, each with its own
normal (both as before);
--bracket: also render each shading pass 4 times brighter and merge, render_povray.merge_exposures;
--flat-textures: Base Color image textures replaced by the socket's value, as before; --max-texels=N: the
texture size limit; --simulations-on: physics simulations left on when a file is opened, as before;
--made-geometry-bare: geometry that geometry nodes make without a material left without the comparison's, as before;
--adaptive-kept: Cycles' adaptive subdivision left on, as before; --unexported-shown: point clouds, hair and
volumes left to Cycles, as before; --no-bake: procedural Base Color networks flattened to the socket's value, not
baked, as before; --no-bake-uvs: the Blender stage's copy not given the UV map a bake made where a mesh had none).

Extracts the scene data (automatic camera/light unless --no-auto-camera), writes and renders the
POV-Ray passes beauty, specular and id, renders the `exact` method in this process' bpy (with the
objid AOV), and prints one JSON line: the warnings, the full-frame baseline numbers per pass, the
coverage comparison and the shading numbers on the pixels where both renderers see the same
object (phong_approx.core.coverage). A file that fails prints {"error": ...} and exits 3. One file per
process: a file that crashes Blender costs only its own process. Asserts nothing.
"""

import json
import sys
from pathlib import Path

import numpy as np
from phong_approx.blender import scene_data, user_scene
from phong_approx.core import coverage, export_pov, pov_mesh, scene_desc, textures
from phong_pipeline.compare import metrics
from phong_pipeline.workers import blender as render_blender
from phong_pipeline.workers import povray

BRACKET = 4  # 2× the POV-Ray time; 16 leaves the brightest 13 % of pixels at the coarse step


def main(argv):
    flags = [a for a in argv if a.startswith("--")]
    args = [a for a in argv if not a.startswith("--")]
    blend, out = Path(args[0]), Path(args[1])
    width = int(args[2]) if len(args) > 2 else 96
    auto = "--no-auto-camera" not in flags
    if "--corner-normals" in flags:  # positive control: the extraction as it was before issue 9
        scene_data.cycles_uses_vertex_normals = lambda mesh: False
    if "--raw-normals" in flags:  # positive controls: as before issue 18
        user_scene.fill_zero_normals = lambda corner_n, ng: (corner_n, 0)
    if "--polygon-normals" in flags:
        user_scene.face_domain_shading = lambda mesh: None
    if "--fan-normals" in flags:  # positive controls: a CORNER-domain mesh's normals as before
        def fan_normals(mesh, tri_corners):
            cn = np.empty(3 * len(mesh.loops), dtype=np.float32)
            mesh.corner_normals.foreach_get("vector", cn)
            return cn.reshape(-1, 3).astype(np.float64)
        user_scene.cycles_corner_normals = fan_normals
    if "--flat-ng" in flags:
        user_scene.corner_domain_smooth = lambda use_smooth: use_smooth
    if "--no-coplanar" in flags:
        coverage.coplanar_overlaps = lambda objects, eye=None: []
        coverage.coplanar_overlaps_doc = lambda doc, eye=None: []
    if "--coplanar-facing" in flags:  # as before issue 18's merge: faces coincide only facing one way
        coverage.ORIENTATION_FREE = False
    if "--shade-merged" in flags:  # as before: shading also where the renderers show different members
        plain = coverage.coverage
        coverage.coverage = lambda ref, test, same=None: {**(c := plain(ref, test, same)), "shading_mask": c["mask"]}
    if "--linked-as-is" in flags:
        from phong_approx.blender import render_contract

        render_contract.make_local = lambda: 0
    if "--no-legacy" in flags:
        from phong_approx.blender import legacy_shaders

        legacy_shaders.legacy_params = lambda material: None
    if "--no-clip" in flags:
        pov_mesh.clip_sdl = lambda cam: ""
    if "--pano-mirrored" in flags or "--pano-orthonormal" in flags:  # positive controls: wrong spherical cameras
        from phong_approx.core import panorama

        right_one = panorama.spherical_vectors

        def wrong(cam):
            sv = right_one(cam)
            if "--pano-mirrored" in flags:  # turned about −up: the panorama mirrored left to right
                return {**sv, "up": -sv["up"]}
            up = sv["up"] - sv["direction"] * (sv["up"] @ sv["direction"])  # "up" made perpendicular
            return {**sv, "up": up / np.linalg.norm(up)}
        panorama.spherical_vectors = wrong
    if "--mesh-camera-centres" in flags:  # positive control: the mesh camera's pixels looked up at their centres
        from phong_approx.core import mesh_camera

        mesh_camera.lookup_uv = lambda w, h: ((np.arange(w) + 0.5) / w, 1.0 - (np.arange(h) + 0.5) / h)
    if "--pano-plane-clip" in flags:  # positive control: a panorama clipped by depth planes, as a perspective camera
        plane_clip, crossing = pov_mesh.clip_sdl, scene_desc.crossing_clip
        pov_mesh.clip_sdl = lambda cam: plane_clip({**cam, "type": "PERSP"})
        scene_desc.crossing_clip = lambda doc: crossing({**doc, "camera": {**doc["camera"], "type": "PERSP"}})
    if "--holdouts-kept" in flags:  # positive controls: as before issue 18, item 8
        from phong_approx.blender import render_contract

        render_contract.clear_holdouts = lambda: 0
    if "--camera-invisible-shown" in flags:
        from phong_approx.blender import instances

        instances.HONOUR_VISIBLE_CAMERA = False
    if "--every-layer" in flags:
        user_scene.choose_view = lambda scene_name=None: []
    if "--unexported-shown" in flags:
        from phong_approx.blender import unexported

        unexported.LEAVE_OUT = False
    if "--adaptive-kept" in flags:
        user_scene.ADAPTIVE_OFF = False
    if "--simulations-on" in flags:
        from phong_approx.blender import simulations

        simulations.SIMULATIONS_OFF = False
    if "--flat-textures" in flags:
        scene_data.TEXTURES["on"] = False
    if "--no-bake" in flags:  # positive control: procedural Base Color flattened, as before
        scene_data.TEXTURES["bake"] = False
    if "--no-bake-uvs" in flags:  # positive control: the Blender stage without the UV map a bake made
        from phong_approx.blender import colour_bake

        colour_bake.ensure_uvs = lambda textures: 0
    for f in flags:
        if f.startswith("--max-texels="):
            scene_data.TEXTURES["max_texels"] = int(f.split("=", 1)[1])
    scene = next((f.split("=", 1)[1] for f in flags if f.startswith("--scene=")), None)
    try:
        data = scene_data.extract(blend, auto_camera=auto, scene=scene)
    except scene_data.SceneDataError as e:
        print(json.dumps({"error": str(e), "kind": "SceneDataError"}))
        return 3
    if "--made-geometry-bare" in flags:  # positive control: no object-linked slot for such geometry
        from phong_approx.blender import render_contract

        render_contract.REACH_MADE_GEOMETRY = False
    if "--slots-only" in flags:  # positive control: geometry nodes' own materials left unconverted
        from phong_approx.blender import render_contract

        render_contract.CONVERT_NODE_MATERIALS = False
    if "--one-binding-per-mesh" in flags:  # positive control: every instance of a mesh as its first
        first = {}
        for i, m in enumerate(data["instance_mesh"].tolist()):
            j = first.setdefault(m, i)
            data["instance_binding"][i] = data["instance_binding"][j]
            data["instance_source"][i] = data["instance_source"][j]
    w, h = scene_data.frame_size(data, width)
    if "--plain-lights" in flags:  # positive control: the renders must differ without the spotlights
        data["lights"] = [{k: li[k] for k in ("name", "color", "location")} | {"type": "POINT"}
                          if "axis" in li else li for li in data["lights"]]
    names = scene_desc.instance_names(data)
    res = {"warnings": data["warnings"], "size": [w, h], "objects": len(names),
           "object_names": sorted(names), "meshes": len(data["meshes"]),
           "triangles": scene_desc.triangle_count(data),
           # per instance: its object, mesh and material binding (materials by name)
           "instances": [{"name": d_src["name"], "object_id": d_src["object_id"], "mesh": int(m),
                          "materials": [data["materials"][k]["name"] for k in data["bindings"][int(b)]]}
                         for d_src, m, b in zip((data["sources"][int(s)] for s in data["instance_source"]),
                                                data["instance_mesh"], data["instance_binding"], strict=True)],
           "lights": [{k: li[k] for k in ("name", "type", "color", "cos_outer", "cos_inner", "tightness") if k in li}
                      for li in data["lights"]],
           "camera": {k: data["camera"][k] for k in ("name", "type", "clip_start", "clip_end")},
           "object_ids": sorted({int(o["object_id"]) for o in data["sources"]}),
           "materials": {m["name"] or "": {k: m[k] for k in ("source", "pigment", "diffuse", "phong", "phong_size",
                                                         "texture") if k in m}
                         for m in data["materials"]}, "compared": data.get("compared")}
    pov, scales = {}, {}
    for p in (*export_pov.PASSES, export_pov.ID_PASS):
        try:
            job = export_pov.write_pov(data, out / "pov", p, w, h)
        except export_pov.ExportError as e:
            print(json.dumps({"error": str(e), "kind": "ExportError"}))
            return 3
        scales[p] = job["scale"]
        r = povray.render(job["ini"], pass_name=p)
        if not r["ok"]:
            print(json.dumps({"error": f"POV-Ray {p}: {r['message']}", "kind": "povray"}))
            return 3
        pov[p] = povray.load_image(out / "pov" / f"{p}.png")
    bl = render_blender.render_batch([{"blend": str(blend), "method": "exact", "width": w, "height": h,
                                       "out_dir": str(out / "blender"), "auto_camera": auto,
                                       "scene_name": scene, "textures": textures.texture_job(
                                           data, data.get(scene_desc.TEXTURE_BYTES) or {}, out / "tex")}])[0]
    if not bl["ok"]:
        print(json.dumps({"error": f"Blender: {bl['message']}", "kind": "blender"}))
        return 3
    res["blender_warnings"] = bl["warnings"]
    ref_ids = coverage.decode_ids(pov[export_pov.ID_PASS], coverage.ID_SCALE)
    test_ids = coverage.decode_ids(metrics.read_image(out / "blender" / "objid.exr"))
    res["ids_seen"] = {"povray": sorted(int(i) for i in np.unique(ref_ids)),
                       "blender": sorted(int(i) for i in np.unique(test_ids))}
    # coverage per object: the pixels each renderer shows of every object id
    res["per_object"] = {str(int(i)): [int(np.sum(ref_ids == i)), int(np.sum(test_ids == i))]
                         for i in np.union1d(np.unique(ref_ids), np.unique(test_ids))}
    res["passes"] = {}
    for p in export_pov.PASSES:
        ref, test = pov[p], metrics.read_image(out / "blender" / f"{p}.exr")[:, :, :3]
        full = metrics.compare(ref, test)
        parts = coverage.baseline_parts(ref, test, ref_ids, test_ids, data.get("same_geometry"))
        if "--bracket" in flags:  # a second POV-Ray render BRACKET times brighter, merged
            job = export_pov.write_pov(data, out / "pov", p, w, h, exposure=BRACKET)
            r = povray.render(job["ini"], pass_name=p)
            assert r["ok"], r["message"]
            bright = povray.load_image(r["image"])
            merged = povray.merge_exposures(ref, bright, job["scale"])
            res.setdefault("bracketed", {})[p] = {
                "mean_abs": metrics.compare(merged, test)["mean_abs"],
                "fraction_from_bright": float(np.mean(np.all(merged == bright, axis=-1))),
                }
        res["passes"][p] = {"full": {k: full[k] for k in ("mean_abs", "max_abs", "fail_fraction")},
                            "ref_max": float(ref.max()), "ref_mean": float(ref.mean()), "scale": scales[p],
                            "quantisation_floor": povray.quantisation_floor(ref, scales[p]), **parts}
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
