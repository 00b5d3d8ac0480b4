"""The report's pixel readout names the object under the cursor in both renderers, on a real run.

One synthetic file (tests/pipeline/make_readout_blend.py: a ball "Ball" with material "Red" over a
floor "Floor" with material "Wood", sky above) rendered by Blender and POV-Ray; the report opened in
headless Chromium and hovered with real mouse events at pixels whose object the scene's geometry
gives: the ball at the centre, the floor at the bottom, nothing at the top corners. Each renderer's
line is checked against the names there, and against the other object's pixel (the control: a
readout stuck on one object, or naming a material for an object, fails).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.pipeline import suite
from tests.run.cdp import Page
from tests.run.cli import results, run

W, H = 48, 32
SCENE = "#scene-0"


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("readout")
    blend = tmp / "ball-floor.blend"
    suite.run_script(suite.HERE / "make_readout_blend.py", blend)
    out = tmp / "out"
    p = run(["--blend", str(blend), "--methods", "exact", "--resolution", f"{W}x{H}", "--cache", str(tmp / "cache"),
             "--out", str(out), "--quiet"])
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return out


def _readout(page):
    page.wait(f'document.querySelector("{SCENE}").dataset.readout === "1"')
    return page.js(f"""(function () {{ var o = {{}};
        document.querySelectorAll("{SCENE} .readout tr").forEach(function (tr) {{
            o[tr.cells[0].textContent] = tr.cells[1].textContent; }}); return o; }})()""")


def _hover(page, slot, ix, iy):
    r = page.rect(f'{SCENE} .imgbox[data-slot="{slot}"]')
    page.mouse("mouseMoved", r["left"] + (ix + 0.5) / W * r["width"], r["top"] + (iy + 0.5) / H * r["height"])
    got = _readout(page)
    assert got["pixel"] == f"({ix}, {iy})", got
    return got["Object"]


def test_readout_names_ball_floor_and_background_in_both_renderers(done):
    assert results(done)["baseline_ok"] is True
    ids = done / "renders" / "ball-floor.blend" / "ids"
    assert sorted(f.name for f in ids.iterdir()) == ["id.json", "id.png", "matid.exr", "names.json", "objid.exr"]
    ball = "Blender: object 'Ball' (material 'Red') · POV-Ray: object 'Ball'"
    floor = "Blender: object 'Floor' (material 'Wood') · POV-Ray: object 'Floor'"
    sky = "Blender: background · POV-Ray: background"
    with Page((done / "report" / "index.html").resolve().as_uri()) as page:
        page.wait('document.body && document.body.dataset.ready === "1"')
        for slot in (0, 1):  # the POV-Ray panel and the Blender one: the same pixel, the same line
            assert _hover(page, slot, W // 2, H // 2) == ball
            assert _hover(page, slot, W // 2, H - 2) == floor  # the control: the other object's pixel
            assert _hover(page, slot, 1, 1) == sky and _hover(page, slot, W - 2, 1) == sky
            assert _hover(page, slot, W // 2, H // 2) == ball  # and back
        assert not [c for c in page.console if c.startswith(("error", "exception"))], page.console


def test_id_script_is_small_beside_the_images(done):
    """The id planes' script against one EXR's: the size the readout's names add to the report."""
    import json

    px = done / "report" / "px"
    index = json.loads((px / "index.json").read_text())
    sizes = {k: (px / v["file"]).stat().st_size for k, v in index.items()}
    ids = sizes.pop("ball-floor.blend/ids")
    print(f"id script {ids} bytes; EXR scripts {sorted(sizes.values())}")
    assert ids < 0.5 * np.median(list(sizes.values())), (ids, sizes)
    assert Path(done / "report" / "index.html").stat().st_size > 0
