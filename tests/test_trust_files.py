"""Hostile files' frames and names (docs/security.md).

* a file framed 4 × 65536 is a failed scene at once, with a message naming the frame limit and the
  options (not 320 × 5,242,880 pixels rendered); in the extension, Compare with POV-Ray refuses it
  the same way;
* names that are rich markup (``[/b]``…) print as themselves in the summary, the progress and the
  errors; results.json, results.csv and the report are written before the summary and a console
  that fails loses none of them. The control: the same name through rich's markup raises
  ``MarkupError``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.pipeline import suite

REPO = Path(__file__).resolve().parents[1]
EXE = REPO / ".venv" / "bin" / "phong-approx"
MARKUP = "[/b][bold red]x[/bold red][link=file:///etc/passwd]y[/link]"
STEM = "[red]x[blink]y[link=https:example.org]z"  # a file name cannot hold "/"


def hostile(tmp_path, kind, name=None) -> Path:
    out = tmp_path / (name or f"{kind}.blend")
    suite.run_script(suite.HERE / "make_hostile_blend.py", kind, out)
    return out


def run(args, timeout=600, **kw):
    env = {k: v for k, v in os.environ.items() if k != "PHONG_APPROX_SCHEDULER"}
    return subprocess.run([str(EXE), "run", *args], capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=REPO, **kw)


def test_a_frame_shape_beyond_the_limits_is_a_failed_scene(tmp_path):
    tall = hostile(tmp_path, "tall")
    out = tmp_path / "out"
    p = run(["--blend", str(tall), "--methods", "exact", "--out", str(out), "--quiet", "--jobs", "1"])
    assert p.returncode == 1, p.stdout[-2000:] + p.stderr[-2000:]
    res = json.loads((out / "results.json").read_text())
    msgs = {r["message"] for r in res["records"]} | set(res["errors"])
    want = "gives a frame of 320 × 5242880 pixels, beyond the limit of 16384 pixels a side"
    assert any(want in m and "--resolution WxH" in m and "--max-pixels" in m for m in msgs), msgs
    # control: the same file at a size within the limits renders and is compared (4 px wide: the
    # baseline's coverage part fails on such a sliver, which is not the point here)
    p = run(["--blend", str(tall), "--methods", "exact", "--out", str(tmp_path / "ok"), "--quiet", "--jobs", "1",
             "--resolution", "4x1024"])
    recs = json.loads((tmp_path / "ok" / "results.json").read_text())["records"]
    assert recs and all(r["status"] != "error" and r["mean_abs"] is not None for r in recs), recs


EXTENSION_FRAME = """
import bpy
from phong_approx.blender import compare
s = bpy.context.scene
s.render.resolution_x, s.render.resolution_y, s.render.resolution_percentage = 4, 65536, 100
try:
    compare.frame_size(s)
except RuntimeError as e:
    print("REFUSED", e)
s.render.resolution_percentage = 10
print("OK", compare.frame_size(s))
"""


@pytest.mark.blender
def test_the_extension_refuses_a_frame_beyond_the_limits():
    p = subprocess.run([sys.executable, "-c", EXTENSION_FRAME], capture_output=True, text=True, timeout=300,
                       env=suite.child_env())
    assert "REFUSED scene 'Scene': the scene's frame shape (4 × 65536 at 100 %) gives a frame of 4 × 65536" in p.stdout
    assert "lower the scene's resolution or its percentage" in p.stdout
    assert "OK (0, 6554)" in p.stdout or "OK (1, 6554)" in p.stdout, p.stdout + p.stderr[-2000:]


def test_markup_names_print_as_text_and_outputs_come_first(tmp_path):
    blend = hostile(tmp_path, "markup", name=f"{STEM}.blend")  # the scene's name in the summary: its stem
    out = tmp_path / "out"
    p = run(["--blend", str(blend), "--methods", "exact", "--out", str(out), "--jobs", "1", "--resolution", "32"])
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert "MarkupError" not in p.stderr and STEM in p.stdout, p.stdout[-3000:]  # as itself, not styled
    for f in ("results.json", "results.csv", "report/index.html"):
        assert (out / f).is_file()
    # a console that fails while the summary prints (its reader gone): every output is there all the same
    out2 = tmp_path / "out2"
    env = {k: v for k, v in os.environ.items() if k != "PHONG_APPROX_SCHEDULER"}
    proc = subprocess.Popen([str(EXE), "run", "--blend", str(blend), "--methods", "exact", "--out", str(out2),
                             "--jobs", "1", "--resolution", "32", "--cache", str(out / "cache")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=600) == 0 and "Traceback" not in err, err[-3000:]
    for f in ("results.json", "results.csv", "report/index.html"):
        assert (out2 / f).is_file()


def test_control_rich_markup_breaks_on_such_a_name():
    from rich.console import Console
    from rich.errors import MarkupError

    with pytest.raises(MarkupError):
        Console(file=open(os.devnull, "w")).print(f"error: {MARKUP}")


def external_blend(tmp_path) -> Path:
    import shutil

    (tmp_path / "file").mkdir()
    (tmp_path / "outside").mkdir()
    font = tmp_path / "outside" / "f.ttf"
    shutil.copy(next(p for p in ("/usr/share/fonts/truetype/dejavu/DejaVuSerif.ttf",
                                 "/usr/share/fonts/truetype/liberation/LiberationSerif-Regular.ttf")
                     if Path(p).is_file()), font)
    out = tmp_path / "file" / "external.blend"
    for png in (tmp_path / "outside" / "secret.png", tmp_path / "up.png"):  # real images, where the file points
        write_png(png)
    suite.run_script(suite.HERE / "make_hostile_blend.py", "external", out, font, tmp_path / "outside" / "secret.png")
    return out


def write_png(path: Path) -> None:
    import numpy as np
    import OpenImageIO as oiio

    px = np.full((4, 4, 3), 0.25, dtype=np.float32)
    px[..., 0] = 0.9
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(4, 4, 3, "uint8"))
    out.write_image(px)
    out.close()


def read_since_1970(paths) -> dict[str, bool]:
    """{name: whether the file was read since :func:`set_1970`} (its access time moved)."""
    return {p.name: os.stat(p).st_atime > 86400 for p in paths}


def set_1970(paths) -> None:
    for p in paths:
        os.utime(p, (0, os.stat(p).st_mtime))


def test_external_files_are_not_read_unless_allowed(tmp_path):
    """A text object's font, an image at an absolute path and one at //../ (outside the file's
    folder): a warning each, not read (the text is drawn with Blender's built-in font); allowed
    (the control), the font file is read and the text's geometry is that font's."""
    blend = external_blend(tmp_path)
    p = suite.run_script(suite.HERE / "external_paths_check.py", blend)
    r = json.loads(p.stdout.strip().splitlines()[-1])
    b, a = r["blocked"], r["allowed"]
    assert len(b["warnings"]) == 3 and all("--allow-external-paths" in w for w in b["warnings"]), b["warnings"]
    assert any("'//../up.png'" in w for w in b["warnings"]) and any("f.ttf" in w for w in b["warnings"])
    assert b["font"] == "<builtin>" and b["paths"]["secret"] == "" and b["paths"]["up"] == ""
    assert a["warnings"] == [] and a["font"].endswith("f.ttf") and a["paths"]["up"] == "//../up.png"
    assert a["label_size"] != b["label_size"]  # the other font's outlines: the file was read only when allowed
    out = tmp_path / "out"
    images = [tmp_path / "outside" / "secret.png", tmp_path / "up.png"]
    set_1970(images)
    p = run(["--blend", str(blend), "--methods", "exact", "--out", str(out), "--quiet", "--jobs", "1",
             "--resolution", "32"])
    scene = json.loads((out / "results.json").read_text())["scenes"][0]
    assert sum("external file" in w for w in scene["warnings"]) == 3, scene["warnings"]
    assert read_since_1970(images) == {"secret.png": False, "up.png": False}  # neither image was opened
    assert scene["compared"]["textures"] == [] and scene["compared"]["textures_missing"] == ["Label paint"]
    p = run(["--blend", str(blend), "--methods", "exact", "--out", str(tmp_path / "allowed"), "--quiet",
             "--jobs", "1", "--resolution", "32", "--allow-external-paths", "--cache", str(out / "cache")])
    scene = json.loads((tmp_path / "allowed" / "results.json").read_text())["scenes"][0]
    assert not any("external file" in w for w in scene["warnings"]), scene["warnings"]
    # the control: allowed, the label's outside image is read and compared as its texture. (The bpy host
    # reads it through its sandbox's read-only view of the file system, which moves no access time.)
    assert scene["compared"]["textures"] == ["Label paint"] and scene["compared"]["textures_missing"] == []
