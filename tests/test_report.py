"""The HTML report: self-contained, escaped, and it renders in headless Chromium without console errors."""

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from phong_pipeline.client import cache, report
from phong_pipeline.compare import metrics

from tests.run import browser, report_fixture


def test_report_renders_in_chromium(tmp_path):
    methods = ["exact", "paper-quadratic", "schlick"]
    scenes, store, records, res, paths = report_fixture.build(tmp_path, methods)
    assert all(r["status"] == "ok" for r in records)
    # the synthetic "Blender exact" equals the reference: the baseline holds, approximations differ
    assert res["baseline_ok"]
    rank = [r["method"] for r in res["ranking"]]
    assert rank[0] == "exact"
    sch = next(r for r in records if r["method"] == "schlick" and r["pass"] == "specular")
    # prediction from x (n known) matches the measured error: both are the models' error here
    assert sch["predicted_mean_abs"] is not None and math.isfinite(sch["predicted_mean_abs"])
    assert abs(sch["predicted_mean_abs"] - sch["mean_abs"]) < 0.05 * sch["mean_abs"] + 1e-6

    html = report.write_report(tmp_path, res, records, scenes, paths)
    text = html.read_text()
    # self-contained: no external URL, and the hostile scene name only in escaped form
    assert not re.search(r"(src|href)\s*=\s*[\"']?(https?:|//)", text)
    assert "http://" not in text and "https://" not in text
    assert report_fixture.EVIL not in text
    assert "&lt;script&gt;document.title" in text
    # each scene's warnings are shown (escaped like every name from a file)
    assert text.count("<div class=\"warnbox\">warning: light ") == 2
    assert "warning: light &#39;&lt;script&gt;" in text or "warning: light &#34;&lt;script&gt;" in text, \
        re.findall(r"warning: light[^<]{0,60}", text)
    for m in re.finditer(r'src="([^"]+)"', text):
        assert (html.parent / m.group(1)).is_file(), m.group(1)
    svgs = sorted((tmp_path / "report" / "plots").glob("*.svg"))
    assert [p.name for p in svgs] == ["error_n.svg", "measured_error_x.svg", "model_error_x.svg"]
    for p in svgs:  # well-formed, with a curve (a path of many points) in each
        root = ET.parse(p).getroot()
        assert max(len(e.get("d", "")) for e in root.iter("{http://www.w3.org/2000/svg}path")) > 200, p.name

    shot = tmp_path / "shot.png"
    page = browser.open_page(html, shot)
    assert page["dom_rc"] == 0, page["stderr"][-2000:]
    assert 'data-ready="1"' in page["dom"], "the report's script did not finish"
    title = re.search(r"<title>(.*?)</title>", page["dom"], re.S).group(1)
    assert title.endswith("[ready]") and "pwned" not in title  # the hostile name ran no script
    errors = [c for c in page["console"] if "error" in c.lower() or "Uncaught" in c]
    assert not errors, errors
    img = metrics.read_image(shot)
    assert img.shape[0] > 500 and img.shape[1] > 500
    # not blank: many distinct colours, real variance
    assert img[:, :, :3].std() > 0.05
    assert len(np.unique((img[::7, ::7, :3] * 255).astype(int).reshape(-1, 3), axis=0)) > 50
    # the viewer's images are loaded (relative files inside report/)
    assert re.search(r'<img class="base"[^>]*src="img/', page["dom"])
    cache.atomic_write_text(tmp_path / "done", "1")


def test_pixel_scripts_are_the_exrs_and_remade_only_when_they_change(tmp_path, capsys):
    """report_pixels: each script decodes to the EXR's float32 RGB; an unchanged EXR is not rewritten,
    a changed one is (the positive control), a stale script is removed, an unreadable EXR is a warning."""
    import base64
    import json
    import zlib

    from phong_pipeline.client import report_pixels

    rng = np.random.default_rng(5)
    a = rng.uniform(0, 4, (6, 9, 3)).astype(np.float32)
    src = {"s/povray/beauty": metrics.write_exr(tmp_path / "a.exr", a),
           "s/exact/beauty": metrics.write_exr(tmp_path / "b.exr", a * 0.5)}
    rep = tmp_path / "report"
    got = report_pixels.write_pixel_scripts(rep, src)
    text = (rep / got["s/povray/beauty"]).read_text()
    d = json.loads(text[len("PA_PX("):-len(");\n")])
    assert (d["key"], d["w"], d["h"], d["c"], d["s"]) == ("s/povray/beauty", 9, 6, 3, 4)

    def values(d):  # as the page reads them: inflate, bytes back from their planes, float32
        planes = np.frombuffer(zlib.decompress(base64.b64decode(d["z"])), np.uint8).reshape(d["s"], -1)
        return np.ascontiguousarray(planes.T).view("<f4").reshape(d["h"], d["w"], d["c"])

    assert np.array_equal(values(d), a)
    # the control: read as plain floats, the planes are not the values
    assert not np.array_equal(np.frombuffer(zlib.decompress(base64.b64decode(d["z"])), "<f4").reshape(6, 9, 3), a)
    before = {k: (rep / v).stat().st_mtime_ns for k, v in got.items()}
    assert report_pixels.write_pixel_scripts(rep, src) == got
    assert {k: (rep / v).stat().st_mtime_ns for k, v in got.items()} == before  # nothing rewritten
    metrics.write_exr(tmp_path / "a.exr", a + 1)  # changed: remade
    report_pixels.write_pixel_scripts(rep, src)
    d = json.loads((rep / got["s/povray/beauty"]).read_text()[6:-3])
    assert np.array_equal(values(d), a + 1)
    (tmp_path / "b.exr").write_bytes(b"not an EXR")
    got2 = report_pixels.write_pixel_scripts(rep, src)
    assert list(got2) == ["s/povray/beauty"] and "b.exr" in capsys.readouterr().err
    assert sorted(f.name for f in (rep / "px").iterdir()) == sorted([Path(got2["s/povray/beauty"]).name, "index.json"])


def test_pixel_scripts_made_during_the_run_are_the_same_and_never_stale(tmp_path):
    """report_pixels.Prefetch (a process of its own): the scripts it made are the ones the report
    would write; one whose image changed after it was made is made again (the control: a stale
    script would hold the old values)."""
    import time

    from phong_pipeline.client import report_pixels

    rng = np.random.default_rng(7)
    imgs = {f"s/m{i}/beauty": rng.uniform(0, 2, (5, 7, 3)).astype(np.float32) for i in range(3)}
    src = {k: metrics.write_exr(tmp_path / f"{i}.exr", a) for i, (k, a) in enumerate(imgs.items())}
    made = report_pixels.Prefetch()
    try:
        for k, f in src.items():
            made.add(k, f)
        deadline = time.monotonic() + 60
        while made.made() < len(src) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert made.made() == made.waiting() == len(src)
        changed = "s/m2/beauty"
        metrics.write_exr(src[changed], imgs[changed] + 1)  # after its script was made
        got = report_pixels.write_pixel_scripts(tmp_path / "a", src, made)
    finally:
        made.close()
    assert made.waiting() == 0  # every one was offered
    plain = report_pixels.write_pixel_scripts(tmp_path / "b", src)
    assert got == plain
    for k in src:
        assert (tmp_path / "a" / got[k]).read_text() == (tmp_path / "b" / plain[k]).read_text(), k
    assert report_pixels.script_text(changed, imgs[changed] + 1) == (tmp_path / "a" / got[changed]).read_text()


def test_id_script_is_the_three_id_planes_and_the_names_they_show(tmp_path):
    """report_pixels.IdPlanes: the scene's id script decodes to POV-Ray's object ids, Cycles' object
    ids and material ids (the fixture's planes, written here), with the names of those ids only; a
    missing Cycles pass is −1 in its channel (the control: the planes are read, not made up); an
    unchanged folder is not rewritten, a changed name is."""
    import base64
    import json
    import zlib

    from phong_pipeline.client import report_pixels

    from tests.run import report_fixture

    h, w, n = 32, 48, 20.0
    folder = tmp_path / "ids"
    report_fixture.write_ids(folder, h, w, n)
    pov, bl, mat = report_fixture.id_planes(h, w, n)
    src = {"s/ids": report_pixels.IdPlanes(folder)}
    rep = tmp_path / "report"

    def decoded():
        got = report_pixels.write_pixel_scripts(rep, src)
        d = json.loads((rep / got["s/ids"]).read_text()[len("PA_PX("):-len(");\n")])
        planes = np.frombuffer(zlib.decompress(base64.b64decode(d["z"])), np.uint8).reshape(d["s"], -1)
        return got, d, np.ascontiguousarray(planes.T).view("<f4").reshape(d["h"], d["w"], d["c"])

    got, d, a = decoded()
    assert (d["w"], d["h"], d["c"]) == (w, h, 3)
    assert np.array_equal(a[:, :, 0], pov) and np.array_equal(a[:, :, 1], bl) and np.array_equal(a[:, :, 2], mat)
    assert not np.array_equal(a[:, :, 0], a[:, :, 1])  # the two renderers' planes differ in the fixture
    from phong_approx.core.contract import material_id

    assert d["names"] == {"objects": {"1": "Floor", "2": "Ball"},
                          "materials": {str(material_id("Red")): "Red", str(material_id("Wood")): "Wood"}}
    mtime = (rep / got["s/ids"]).stat().st_mtime_ns
    assert report_pixels.write_pixel_scripts(rep, src) == got and (rep / got["s/ids"]).stat().st_mtime_ns == mtime
    names = json.loads((folder / "names.json").read_text())
    names["objects"]["2"] = "Sphere"
    (folder / "names.json").write_text(json.dumps(names))
    assert decoded()[1]["names"]["objects"]["2"] == "Sphere"  # remade
    (folder / "objid.exr").unlink()
    _got, d, a = decoded()
    assert np.all(a[:, :, 1] == report_pixels.NO_ID) and np.array_equal(a[:, :, 0], pov)
