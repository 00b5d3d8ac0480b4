"""`python batch_checks.py OUT_DIR BLEND_DIR USER_BLEND`: several-method Blender jobs; prints one JSON line.

For every built-in scene (its cached .blend in BLEND_DIR), the user file USER_BLEND and a two-light
file with several n (make_two_light_blend.py), in ONE in-process batch: a job with every method and
one single-method job per method (today's path). Reports, per (scene, method), the largest pixel
difference between the two renders' beauty and specular passes, the Blender error against `exact`
(same render), the predicted error and its variants the tests use as positive controls (t rebuilt
from x; the first light only). Also: the files and channels of a several-method job, the shared AOVs
of two jobs with different methods, a job with an unknown method in the batch, and a several-method
job through `blender=PATH` (tests/pipeline/bpy_as_blender.py).
"""

import json
import stat
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import make_two_light_blend  # noqa: E402
from phong_approx.core import models  # noqa: E402
from phong_pipeline.compare import metrics, prediction  # noqa: E402
from phong_pipeline.workers import aov_files, scenes  # noqa: E402
from phong_pipeline.workers import blender as render_blender  # noqa: E402

out, blend_dir, user_blend = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
W, H = 40, 24
METHODS = list(models.METHODS)
two = out / "two-light.blend"
make_two_light_blend.main(str(two))
files = {name: scenes.ensure_scene_blend(name, blend_dir) for name in scenes.SCENES}
files["user"] = user_blend
files["two-light"] = two


def job(blend, d, **kw):
    return {"blend": str(blend), "width": W, "height": H, "out_dir": str(out / d), **kw}


jobs, where = [], []
for name, blend in files.items():
    jobs.append(job(blend, f"{name}/all", methods=METHODS))
    where.append((name, None))
    for m in METHODS:
        jobs.append(job(blend, f"{name}/single-{m}", method=m))
        where.append((name, m))
jobs.append(job(files["torus"], "torus/some", methods=["schlick", "refit-2"]))
jobs.append(job(files["torus"], "torus/bad", methods=["exact", "no-such-method"]))
res = render_blender.render_batch(jobs)
report = {"results": {f"{w[0]}/{w[1] or 'all'}": {k: r.get(k) for k in ("ok", "message", "lights", "seconds")}
                      for w, r in zip(where, res, strict=False)},
          "some": res[-2], "bad": res[-1], "scenes": {}}


def read(p):
    return metrics.read_image(p).astype(np.float64)


for name in files:
    d = out / name / "all"
    lights = aov_files.read_light_aovs(d)
    spec_exact = read(d / "exact" / "specular.exr")
    n = np.maximum(lights["n"].astype(np.float64), prediction.N_MIN)
    via_x = dict(lights, t=np.exp2(np.minimum(lights["x"].astype(np.float64), 0.0) / n))
    first = {k: (v[:1] if k != "n" else v) for k, v in lights.items()}
    rows = {}
    for m in METHODS:
        row = {}
        for p in ("beauty", "specular"):
            a, b = read(d / m / f"{p}.exr"), read(out / name / f"single-{m}" / f"{p}.exr")
            row[f"{p}_vs_single"] = float(np.abs(a - b).max())
        spec = read(d / m / "specular.exr")
        row["blender_vs_exact"] = float(np.abs(spec - spec_exact).mean())
        pred = prediction.predicted_error(m, lights, spec)
        row.update({k: v for k, v in pred.items() if k != "predicted_map"})
        row["predicted_via_x"] = prediction.predicted_error(m, via_x)["predicted_mean_abs"]
        row["predicted_first_light"] = prediction.predicted_error(m, first)["predicted_mean_abs"]
        rows[m] = row
    # other methods against exact's single render: shows the comparison can fail
    rows["control_other_vs_exact_single"] = max(float(np.abs(
        read(d / m / "beauty.exr") - read(out / name / "single-exact" / "beauty.exr")).max()) for m in METHODS[1:])
    report["scenes"][name] = {
        "methods": rows, "lights": int(lights["x"].shape[0]),
        "n_values": sorted({round(float(v), 3) for v in np.unique(lights["n"]) if v > 0}),
        "files": sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file()),
        "channels": {f: sorted(aov_files.read_channels(d / f)) for f in aov_files.SHARED_FILES},
        "method_channels": sorted(aov_files.read_channels(d / "refit-3" / "beauty.exr")),
    }

# the shared AOVs do not depend on the methods rendered
a, b = out / "torus" / "all", out / "torus" / "some"
report["shared_identical"] = {f: bool(np.array_equal(metrics.read_image(a / f), metrics.read_image(b / f)))
                              for f in aov_files.SHARED_FILES}
report["some_files"] = sorted(str(p.relative_to(b)) for p in b.rglob("*") if p.is_file())

# blender=PATH: the same several-method job through a Blender command line
wrapper = out / "blender"
wrapper.write_text(f"#!/bin/sh\nexec {sys.executable} {HERE / 'bpy_as_blender.py'} \"$@\"\n")
wrapper.chmod(wrapper.stat().st_mode | stat.S_IEXEC)
sub = render_blender.render_batch([job(files["two-lights"], "sub", methods=METHODS)], blender=str(wrapper))
report["subprocess"] = sub
report["sub_vs_inprocess"] = max(
    float(np.abs(read(out / "sub" / m / p) - read(out / "two-lights" / "all" / m / p)).max())
    for m in METHODS for p in ("beauty.exr", "specular.exr")) if sub[0]["ok"] else None
print(json.dumps(report, default=str))
