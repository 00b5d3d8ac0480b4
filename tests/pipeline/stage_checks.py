"""`python stage_checks.py OUT_DIR BLEND_DIR`: the Blender stage on its own; prints one JSON line.

* in-process batch (this process' bpy): an unreadable .blend between good jobs, two methods, the
  anti-aliased variant; the output files and their channels;
* `blender=PATH` batch through tests/pipeline/bpy_as_blender.py (a wrapper script): one process for
  all jobs, same pixels as in-process.
"""

import json
import os
import stat
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from phong_pipeline.workers import blender as render_blender

out, blends = Path(sys.argv[1]), Path(sys.argv[2])
torus = next(blends.glob("torus-*.blend"))
spheres = next(blends.glob("spheres-*.blend"))
garbage = out / "broken.blend"
garbage.write_bytes(b"BLENDER-v500RENDR" + b"\0" * 64)  # a header, then nothing Blender can read


def read(p):
    buf = oiio.ImageBuf(str(p))
    return np.asarray(buf.get_pixels(oiio.FLOAT)), list(buf.spec().channelnames), buf.spec().format.basetype


def job(blend, method, d, aa=False):
    return {"blend": str(blend), "method": method, "width": 96, "height": 54, "out_dir": str(out / d),
            "antialias": aa}


seen = []
jobs = [job(torus, "exact", "t-exact"), job(garbage, "exact", "broken"), job(torus, "schlick", "t-schlick"),
        job(spheres, "exact", "s-aa", aa=True), job(spheres, "exact", "s-exact")]
res = render_blender.render_batch(jobs, progress=lambda i, r: seen.append(i))
report = {"inprocess": res, "progress": seen, "files": {}}
for d in ("t-exact", "t-schlick", "s-aa", "s-exact"):
    for name in ("beauty", "specular", "x"):
        p = out / d / f"{name}.exr"
        if p.is_file():
            px, ch, fmt = read(p)
            report["files"][f"{d}/{name}"] = {"channels": ch, "float": fmt == oiio.FLOAT, "shape": list(px.shape),
                                              "max": float(px.max()), "sum": float(px.sum())}
    report["files"][f"{d}/leftover_multilayer"] = (out / d / "render.exr").exists()

te, _, _ = read(out / "t-exact" / "specular.exr")
ts, _, _ = read(out / "t-schlick" / "specular.exr")
sa, _, _ = read(out / "s-aa" / "beauty.exr")
se, _, _ = read(out / "s-exact" / "beauty.exr")
report["schlick_vs_exact"] = float(np.abs(te - ts).max())
report["aa_vs_centre"] = {"max": float(np.abs(sa - se).max()), "mean": float(np.abs(sa - se).mean())}

# blender=PATH: a wrapper executable around bpy_as_blender.py, one process for the batch
wrapper = out / "blender"
wrapper.write_text(f"#!/bin/sh\nexec {sys.executable} {Path(__file__).parent / 'bpy_as_blender.py'} \"$@\"\n")
wrapper.chmod(wrapper.stat().st_mode | stat.S_IEXEC)
log = out / "blender-invocations.log"
os.environ["PA_BLENDER_LOG"] = str(log)
sub_jobs = [job(torus, "exact", "sub-t-exact"), job(garbage, "exact", "sub-broken"),
            job(torus, "schlick", "sub-t-schlick")]
sub_seen = []
sub = render_blender.render_batch(sub_jobs, blender=str(wrapper), progress=lambda i, r: sub_seen.append(i))
report["subprocess"] = sub
report["subprocess_progress"] = sub_seen
report["invocations"] = log.read_text().splitlines()
a, _, _ = read(out / "sub-t-exact" / "beauty.exr")
b, _, _ = read(out / "t-exact" / "beauty.exr")
report["sub_vs_inprocess"] = float(np.abs(a - b).max())
report["version_bpy"] = render_blender.blender_version()
report["version_path"] = render_blender.blender_version(str(wrapper))
try:
    render_blender.blender_version(str(out / "no-such-blender"))
    report["missing_blender"] = None
except render_blender.BlenderMissing as e:
    report["missing_blender"] = str(e)
print(json.dumps(report, default=str))
