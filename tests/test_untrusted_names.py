"""Hostile names cannot change what POV-Ray renders (tests/pipeline/hostile_suite.py, real bpy and POV-Ray).

A .blend whose objects, lights, materials, camera, scene and file name are made of quotes, newlines,
braces, ``#`` directives, ``//`` and ``/*``, control characters, 255-byte and non-Latin text renders
the same scene as the file with plain names, and the baseline (Blender exact vs POV-Ray) holds on
it. The positive control puts the same injecting name through the old, unencoded formatting: it adds
a sphere to the POV-Ray scene.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from phong_approx.blender import scene_data
from phong_approx.core import export_pov, pov_mesh, untrusted
from phong_pipeline.workers import povray

from tests.pipeline import hostile_suite, suite

_RUN: dict = {}


def hostile_run() -> tuple[Path, dict]:
    if "out" not in _RUN:
        out = suite.temp_folder("pa-hostile-")
        suite.run_script(suite.HERE / "hostile_suite.py", out)
        import json

        _RUN["out"] = (out, json.loads((out / "results.json").read_text()))
    return _RUN["out"]


def _skeleton(sdl: str) -> str:
    """The SDL without comments and with every number replaced: what a name could change."""
    no_comments = "\n".join(line.split("//", 1)[0].rstrip() for line in sdl.splitlines())
    return re.sub(r"-?\d+(\.\d+)?(e[-+]?\d+)?", "#", no_comments)


def test_blender_keeps_the_hostile_names():
    _out, res = hostile_run()
    kept = "\n".join(res["kept_names"])
    for needle in ("\nsphere {", '#include "/etc/passwd"', "/* unterminated", "\x1b[31m", "\u2028",
                   "\u7403\u4f53", "\U0001f642", "#declare Scene"):
        assert needle in kept, needle  # the test really feeds these to the exporter
    assert max(len(n.encode()) for n in res["kept_names"]) >= 250


@pytest.mark.parametrize("pass_name", export_pov.PASSES)
def test_hostile_names_render_the_users_scene(pass_name):
    out, res = hostile_run()
    hostile = res["files"]["hostile"]
    assert hostile["povray"][pass_name]["ok"], hostile["povray"][pass_name]["message"]
    assert hostile["blender"]["ok"], hostile["blender"]["message"]
    assert len(hostile["objects"]) == 2 and len(hostile["lights"]) == 2 and len(hostile["materials"]) == 2
    # the baseline holds on the hostile file, and the scene is lit (not an empty image passing trivially)
    b = hostile["baseline"][pass_name]
    assert b["mean_abs"] <= 1e-4 and b["fail_fraction"] <= 0.002, b
    assert b["lit_fraction"] > (0.2 if pass_name == "beauty" else 0.005)
    # same SDL as the plain-named file but for comments (and last-digit float noise of the normals)
    sdl = (out / "hostile" / "pov" / f"{pass_name}.pov").read_text()
    plain = (out / "plain" / "pov" / f"{pass_name}.pov").read_text()
    assert _skeleton(sdl) == _skeleton(plain)
    # every comment is one line of safe ASCII (names escaped as \\uXXXX); the export's own fixed
    # comments ("POV-Ray <x, z, y>") are the only others, the same lines as in the plain file's SDL
    assert not unsafe_comments(sdl) - unsafe_comments(plain), unsafe_comments(sdl) - unsafe_comments(plain)
    assert unsafe_comments(sdl.replace("\\u002a", "*")) - unsafe_comments(plain) or "\\u002a" not in sdl
    # and POV-Ray's image is the plain file's image
    a = povray.load_image(out / "hostile" / "pov" / f"{pass_name}.png")
    p = povray.load_image(out / "plain" / "pov" / f"{pass_name}.png")
    assert np.abs(a - p).max() <= 1e-4


def unsafe_comments(sdl: str) -> set[str]:
    """The ``//`` comment lines of ``sdl`` with a character outside untrusted.SAFE and the escape's backslash."""
    return {line for line in sdl.splitlines()
            if "//" in line and not (set(body := line.split("//", 1)[1]) <= untrusted.SAFE | {"\\"} and body.isascii())}


def test_unsafe_comments_sees_an_unescaped_name():
    fixed = "// Blender (x, y, z) -> POV-Ray <x, z, y>"
    plain = f"{fixed}\nmesh {{ // object {untrusted.sdl_comment('floor')}\n"
    hostile = f"{fixed}\nmesh {{ // object {untrusted.sdl_comment('a */ #declare x')}\n"
    assert unsafe_comments(hostile) - unsafe_comments(plain) == set()
    # the control: the same name written as it is
    assert unsafe_comments(hostile.replace(untrusted.sdl_comment("a */ #declare x"), "a */ #declare x")) \
        - unsafe_comments(plain) == {"mesh { // object a */ #declare x"}


def _control_scene(out: Path) -> dict:
    """The hostile file's scene data with every name plain except the injecting object name."""
    d = scene_data.load(out / "hostile" / "data")
    d["source"], d["scene"], d["camera"]["name"] = "control", "control", "camera"
    for i, li in enumerate(d["lights"]):
        li["name"] = f"light {i}"
    for i, m in enumerate(d["materials"]):
        m["name"] = f"material {i}"
    inject = [o for o in d["sources"] if o["name"] == hostile_suite.INJECT]
    assert len(inject) == 1
    for o in d["sources"]:
        if o is not inject[0]:
            o["name"] = "box"
    return d


def test_positive_control_unencoded_name_injects_geometry(tmp_path, monkeypatch):
    out, res = hostile_run()
    d = _control_scene(out)
    w, h = res["files"]["hostile"]["size"]
    ref = povray.load_image(out / "plain" / "pov" / "beauty.png")
    # with the encoding: the user's scene
    export_pov.write_pov(d, tmp_path / "encoded", "beauty", w, h)
    r = povray.render(tmp_path / "encoded" / "beauty.ini")
    assert r["ok"], r["message"]
    assert np.abs(povray.load_image(r["image"]) - ref).max() <= 1e-4
    # the old formatting (the name written into the comment as it is): a sphere appears
    for writer in (export_pov, pov_mesh):  # the job's writer and its meshes' (the names' comments)
        monkeypatch.setattr(writer, "sdl_comment", lambda text, limit=0: str(text))
    export_pov.write_pov(d, tmp_path / "raw", "beauty", w, h)
    sdl = (tmp_path / "raw" / "beauty.pov").read_text()
    assert re.search(r"^sphere \{ <0, 0, 0>, 50", sdl, re.M)
    r = povray.render(tmp_path / "raw" / "beauty.ini")
    assert r["ok"], r["message"]
    img = povray.load_image(r["image"])
    assert np.mean(np.abs(img - ref).max(axis=-1) > 0.5) > 0.5  # most of the frame is now the intruder


def test_sdl_comment_encoding():
    for name in ("a\nb", "x\r#include", "*/ /* //", "\x00\x01\x7f", "\u2028\u0085", "\U0001f642", "{}\"'"):
        enc = untrusted.sdl_comment(name)
        assert enc.isascii() and "\n" not in enc and "\r" not in enc
        assert not (set(enc) & set("{}\"'#/*;<>"))
    assert untrusted.sdl_comment("Cube.001 (left)") == "Cube.001 (left)"  # plain names stay readable
    long = "\u0436" * 1000
    enc = untrusted.sdl_comment(long)
    assert len(enc) < 200 and "1000 chars" in enc
    assert untrusted.sdl_comment(long) != untrusted.sdl_comment(long[:-1] + "x")  # cut names stay distinct
    d = untrusted.display_name("a\nb\x1b[31m" + "x" * 500)
    assert "\n" not in d and "\x1b" not in d and len(d) < 140


def test_csv_cells_are_never_formulas():
    import csv
    import io

    names = ['=HYPERLINK("http://x","y")', "+1", "-2+3", "@SUM(A1)", "\t=1", "\r=1", "plain, \"quoted\"\nline"]
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow([untrusted.csv_cell(n) for n in names] + [untrusted.csv_cell(-0.5)])
    row = next(csv.reader(io.StringIO(buf.getvalue())))
    assert row[:6] == ["'" + n for n in names[:6]]  # shown as text by spreadsheets
    assert row[6] == names[6]  # the csv module's quoting keeps commas, quotes and newlines
    assert row[7] == "-0.5"  # numbers stay numbers
