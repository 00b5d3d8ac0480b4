"""The whole pipeline once, for the tests: `python baseline_suite.py OUT_DIR` (needs bpy, povray).

Builds every built-in scene (cached .blend) and the user file of make_user_blend.py, extracts and saves
their scene data, exports both passes to POV-Ray and renders them (2 at a time), renders every scene with
the `exact` method in ONE Blender batch (this process' bpy), and writes OUT_DIR/results.json with the
baseline numbers per (scene, pass), the scene facts the tests check, camera-projection checks against
Blender's own `world_to_camera_view`, and the messages of the error cases (missing / garbage / truncated
.blend). The tests assert on that file; this script asserts nothing.
"""

import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import make_user_blend  # noqa: E402
from phong_approx.blender import scene_data  # noqa: E402
from phong_approx.core import export_pov  # noqa: E402
from phong_pipeline.workers import blender as render_blender  # noqa: E402
from phong_pipeline.workers import povray, scenes  # noqa: E402

WIDTH = 160


def metrics_of(ref, test):
    d = np.abs(np.asarray(ref, np.float64) - np.asarray(test, np.float64))
    return {"mean_abs": float(d.mean()), "max_abs": float(d.max()),
            "fail_fraction": float(np.mean(d.max(axis=-1) > 0.01)),
            "ref_max": float(np.max(ref)), "test_max": float(np.max(test)),
            "ref_mean": float(np.mean(ref))}


def read_exr(path):
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(path))
    px = np.asarray(buf.get_pixels(oiio.FLOAT), dtype=np.float32)
    return px, list(buf.spec().channelnames)


def camera_checks():
    """Max distance (pixels) between our pixel-centre rays and Blender's own projection."""
    import bpy
    from bpy_extras.object_utils import world_to_camera_view

    out = {}
    configs = {
        "user": None,
        "ortho-shift-horizontal": dict(type="ORTHO", ortho_scale=5.0, sensor_fit="HORIZONTAL", shift=(0.2, 0.1),
                                       res=(160, 90), aspect=(1.0, 1.0)),
        "auto-portrait": dict(type="PERSP", lens=28.0, sensor_fit="AUTO", shift=(-0.1, 0.15), res=(90, 160),
                              aspect=(1.0, 1.0)),
        "pixel-aspect-vertical": dict(type="PERSP", lens=50.0, sensor_fit="VERTICAL", shift=(0.05, 0.0),
                                      res=(160, 120), aspect=(2.0, 1.0)),
        "horizontal-wide-pixels": dict(type="PERSP", lens=40.0, sensor_fit="HORIZONTAL", shift=(0.0, -0.2),
                                       res=(120, 160), aspect=(1.0, 1.5)),
    }
    for name, cfg in configs.items():
        scene = bpy.context.scene
        cam_ob = scene.camera
        if cfg is not None:
            cam = cam_ob.data
            cam.type = cfg["type"]
            cam.lens = cfg.get("lens", 50.0)
            cam.ortho_scale = cfg.get("ortho_scale", 6.0)
            cam.sensor_fit = cfg["sensor_fit"]
            cam.sensor_width, cam.sensor_height = 36.0, 24.0
            cam.shift_x, cam.shift_y = cfg["shift"]
            scene.render.resolution_x, scene.render.resolution_y = cfg["res"]
            scene.render.pixel_aspect_x, scene.render.pixel_aspect_y = cfg["aspect"]
        r = scene.render
        W = int(r.resolution_x * r.resolution_percentage / 100)
        H = int(r.resolution_y * r.resolution_percentage / 100)
        cam_rec = scene_data.camera_record(cam_ob, scene)
        org, d = export_pov.pixel_rays(cam_rec, W, H)
        worst = 0.0
        from mathutils import Vector

        for j, i in [(0, 0), (H - 1, W - 1), (H // 2, W // 3), (H // 3, W - 2), (H - 2, 1)]:
            for dist in (2.0, 7.5):
                p = org[j, i] + dist * d[j, i]
                v = world_to_camera_view(scene, cam_ob, Vector(p))
                px, py = v.x * W, (1.0 - v.y) * H  # pixel coordinates from the top-left
                worst = max(worst, abs(px - (i + 0.5)), abs(py - (j + 0.5)))
        out[name] = {"max_pixel_error": worst, "size": [W, H], "fit": cam_rec["sensor_fit"],
                     "type": cam_rec["type"]}
    return out


def error_cases(out):
    msgs = {}
    garbage = out / "garbage.blend"
    garbage.write_bytes(b"this is not a blend file\n" * 10)
    user = out / "user.blend"
    truncated = out / "truncated.blend"
    truncated.write_bytes(user.read_bytes()[:4000])
    for key, path in (("missing", out / "missing.blend"), ("garbage", garbage), ("truncated", truncated)):
        try:
            scene_data.extract(path)
            msgs[key] = None
        except scene_data.SceneDataError as e:
            msgs[key] = {"type": "SceneDataError", "message": str(e), "path": str(path)}
        except Exception as e:  # reported as is: the test wants SceneDataError
            msgs[key] = {"type": type(e).__name__, "message": str(e), "path": str(path)}
    return msgs


def make_ortho_variant(src: Path, dst: Path):
    """The user file seen through a shifted orthographic camera (horizontal fit, 16:9)."""
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(src), load_ui=False, use_scripts=False)
    cam = bpy.context.scene.camera.data
    cam.type, cam.ortho_scale, cam.sensor_fit = "ORTHO", 9.0, "HORIZONTAL"
    cam.shift_x, cam.shift_y = 0.08, -0.05
    bpy.ops.wm.save_as_mainfile(filepath=str(dst))


def main(out):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = {"scenes": {}, "timing": {}}
    make_user_blend.main(str(out / "user.blend"))
    make_ortho_variant(out / "user.blend", out / "user-ortho.blend")
    blends = {}
    for name in scenes.SCENES:
        blends[name] = scenes.ensure_scene_blend(name, out / "cache")
    blends["user"] = out / "user.blend"
    blends["user-ortho"] = out / "user-ortho.blend"
    res["timing"]["build"] = time.perf_counter() - t0

    datas, pov_jobs, bl_jobs = {}, [], []
    for name, blend in blends.items():
        d = scene_data.extract(blend)
        scene_data.save(d, out / name / "data")
        datas[name] = d
        W, H = scene_data.frame_size(d, WIDTH)
        for p in export_pov.PASSES:
            w = export_pov.write_pov(d, out / name / "pov", p, W, H)
            pov_jobs.append((name, p, w))
        bl_jobs.append({"blend": str(blend), "method": "exact", "width": W, "height": H,
                        "out_dir": str(out / name / "blender")})
        res["scenes"][name] = {
            "blend": str(blend), "size": [W, H], "warnings": d["warnings"],
            "materials": [{k: m[k] for k in ("name", "source", "phong_size", "phong", "pigment")}
                          for m in d["materials"]],
            "lights": [{"type": li["type"], "color": li["color"]} for li in d["lights"]],
            "objects": [{"name": o["name"], "triangles": int(len(o["faces"]))} for o in scene_data.objects(d)],
        }
    res["timing"]["extract_export"] = time.perf_counter() - t0

    with ThreadPoolExecutor(2) as ex:
        pov = list(ex.map(lambda j: povray.render(j[2]["ini"], pass_name=j[1]), pov_jobs))
    res["timing"]["povray"] = time.perf_counter() - t0
    for (name, p, w), r in zip(pov_jobs, pov, strict=False):
        res["scenes"][name].setdefault("povray", {})[p] = {"ok": r["ok"], "message": r["message"],
                                                             "seconds": r["seconds"], "scale": w["scale"]}

    bl = render_blender.render_batch(bl_jobs)
    res["timing"]["blender"] = time.perf_counter() - t0
    for name, r in zip(blends, bl, strict=False):
        res["scenes"][name]["blender"] = {"ok": r["ok"], "message": r["message"], "seconds": r["seconds"],
                                          "warnings": r.get("warnings", [])}

    for name in blends:
        base = {}
        for p in export_pov.PASSES:
            sc = res["scenes"][name]
            if not (sc["povray"][p]["ok"] and sc["blender"]["ok"]):
                continue
            ref = povray.load_image(out / name / "pov" / f"{p}.png")
            test, chans = read_exr(out / name / "blender" / f"{p}.exr")
            base[p] = metrics_of(ref, test[..., :3])
            base[p]["channels"] = chans
            base[p]["shape"] = list(test.shape)
        x, xch = read_exr(out / name / "blender" / "x.exr") if (out / name / "blender" / "x.exr").is_file() \
            else (None, None)
        res["scenes"][name]["baseline"] = base
        res["scenes"][name]["x_channels"] = xch
    res["embedded_script_ran"] = Path(str(out / "user.blend") + ".script-ran").exists()
    res["camera_checks"] = camera_checks()
    res["errors"] = error_cases(out)
    res["timing"]["total"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main(sys.argv[1])
