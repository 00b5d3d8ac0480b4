"""The report in headless Chromium, driven like a reader: what it shows is results.json, and its
controls work (panel choice, flicker, slider, sort, gain, method and pass).

The report comes from tests/run/report_fixture.py (real images and metrics, no renderer); the page is
driven through the DevTools protocol (tests/run/cdp.py) with real mouse clicks where a reader clicks.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from phong_approx.core import compare_metrics, palette
from phong_approx.core.contract import material_id
from phong_pipeline.client import cache, report
from phong_pipeline.compare import metrics

from tests.run import report_fixture
from tests.run.cdp import Page

METHODS = ["exact", "paper-quadratic", "schlick"]
# the all-metrics table's numbers: every metric of the registry, then the report's others
NUMERIC = [*compare_metrics.NAMES, *report.TABLE_EXTRA]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(index.html, results.json as read back) of the fixture's run. The orchestration calls are kept
    here, in one place (the same as tests/test_report.py makes)."""
    out = tmp_path_factory.mktemp("report-browser")
    scenes, store, records, res, paths = report_fixture.build(out, METHODS)
    cache.atomic_write_json(out / "results.json", res)
    html = report.write_report(out, res, records, scenes, paths)
    return html, json.loads((out / "results.json").read_text())


@pytest.fixture(scope="module")
def page(built):
    html, _res = built
    with Page(html.resolve().as_uri()) as p:
        p.wait('document.body && document.body.dataset.ready === "1"')
        yield p


def _close(text: str, value) -> bool:
    """The page's rounded number (3–4 significant digits) is the record's value."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return text == "–"
    return math.isclose(float(text), value, rel_tol=2e-3, abs_tol=1e-300)


def _table(page, selector):
    return page.js(f"""Array.from(document.querySelectorAll({json.dumps(selector)} + " tbody tr")).map(
        function (tr) {{ return Array.from(tr.cells).map(function (c) {{
            return [c.textContent.trim(), c.dataset.v === undefined ? null : c.dataset.v]; }}); }})""")


def test_scene_names_are_shown_as_text(page, built):
    _html, res = built
    shown = page.js("""Array.from(document.querySelectorAll(".scene h3")).map(
        function (h) { return h.firstChild.textContent.trim(); })""")
    assert shown == [s["name"] for s in res["scenes"]]
    assert report_fixture.EVIL in shown  # the hostile name, literally, as text
    assert page.js("document.querySelectorAll('script:not(.px)').length") == 2  # it added no script element
    assert "pwned" not in page.js("document.title") and page.js("document.title").endswith("[ready]")


def test_all_metrics_table_is_results_json(page, built):
    _html, res = built
    rows = _table(page, "#all-metrics")
    recs = res["records"]
    assert len(rows) == len(recs) == 2 * len(METHODS) * 2
    for row, r in zip(rows, recs, strict=True):
        assert [c[0] for c in row[:4]] == [r["scene"], r["method"], r["pass"], r["status"]]
        for (text, raw), k in zip(row[4:4 + len(NUMERIC)], NUMERIC, strict=True):
            assert _close(text, r.get(k)), (r["scene"], r["method"], r["pass"], k, text, r.get(k))
            if r.get(k) is not None:
                assert float(raw) == r[k]  # the sort key is the exact value
    assert any(r["mean_abs"] and r["mean_abs"] > 1e-3 for r in recs)  # real, non-zero numbers


def test_ranking_table_is_results_json(page, built):
    _html, res = built
    rows = page.js("""Array.from(document.querySelectorAll("#ranking tbody tr")).map(function (tr) {
        return [tr.cells[0].textContent.trim(), tr.cells[1].querySelector("b").textContent,
                tr.cells[2].textContent.trim(), tr.cells[6].textContent.trim()]; })""")
    assert [r[1] for r in rows] == [r["method"] for r in res["ranking"]]
    for shown, r in zip(rows, res["ranking"], strict=True):
        assert shown[0] == str(r["rank"]) and _close(shown[2], r["mean_abs"]) and _close(shown[3], r["flip_mean"])


def _viewer_numbers(page, k=0):
    return page.js(f"""(function () {{
        var out = {{}};
        document.querySelectorAll("#scene-{k} .numbers tr").forEach(function (tr, i) {{
            if (i === 0) return;
            out[tr.cells[0].textContent] = [tr.cells[1].textContent, tr.cells[2].textContent]; }});
        return out; }})()""")


def _set(page, k, cls, value, event):
    page.js(f"""(function () {{ var e = document.querySelector("#scene-{k} .{cls}");
        e.value = {json.dumps(value)}; e.dispatchEvent(new Event("{event}")); }})()""")


def test_viewer_numbers_follow_method_and_pass(page, built):
    _html, res = built
    scene = res["scenes"][0]["name"]
    rec = {(r["method"], r["pass"]): r for r in res["records"] if r["scene"] == scene}
    for method, pass_name in (("schlick", "specular"), ("paper-quadratic", "beauty")):
        _set(page, 0, "m-sel", method, "change")
        _set(page, 0, "p-sel", pass_name, "change")
        nums = _viewer_numbers(page)
        for label, key in (("mean abs", "mean_abs"), ("max abs", "max_abs"), ("HDR-FLIP mean", "flip_mean"),
                           ("fail fraction", "fail_fraction")):
            ex, ap = nums[label]
            assert _close(ex, rec[("exact", pass_name)][key]), (label, ex)
            assert _close(ap, rec[(method, pass_name)][key]), (method, pass_name, label, ap)
        assert page.js('document.querySelectorAll("#scene-0 .panel .cap")[2].textContent') == f"({method})"


def test_gain_switches_the_heatmap(page, built):
    html, _res = built
    _set(page, 0, "m-sel", "schlick", "change")
    _set(page, 0, "p-sel", "specular", "change")
    heat = 'document.querySelector("#scene-0 .imgbox[data-slot=\\"3\\"] img")'
    srcs = {}
    for g in ("1", "10", "100"):
        _set(page, 0, "g-sel", g, "change")
        page.wait(f"{heat}.complete && {heat}.naturalWidth > 0")
        srcs[g] = page.js(f"{heat}.getAttribute('src')")
    assert len(set(srcs.values())) == 3
    means = {g: float(metrics.read_image(html.parent / s)[..., :3].mean()) for g, s in srcs.items()}
    assert means["1"] < means["10"] < means["100"]  # more gain, brighter errors
    _set(page, 0, "g-sel", "flip", "change")
    assert page.js(f"{heat}.hidden") is True  # FLIP is computed on the beauty pass only …
    assert "beauty" in page.js('document.querySelector("#scene-0 .imgbox[data-slot=\\"3\\"] .missing").textContent')
    _set(page, 0, "p-sel", "beauty", "change")
    page.wait(f"!{heat}.hidden && {heat}.complete && {heat}.naturalWidth > 0")  # … where it is shown
    _set(page, 0, "g-sel", "10", "change")


def test_panels_slider_and_flicker(page, built):
    _html, _res = built
    _set(page, 0, "m-sel", "schlick", "change")
    _set(page, 0, "p-sel", "beauty", "change")
    page.click('#scene-0 .imgbox[data-slot="2"]')  # A: Blender exact, B: the approximation
    assert page.js('document.querySelector("#scene-0 .la").textContent') == "A: Blender exact"
    assert page.js('document.querySelector("#scene-0 .lb").textContent') == "B: Blender approximation"
    src = page.js("""[document.querySelector('#scene-0 .imgbox[data-slot="1"] img').getAttribute('src'),
                      document.querySelector('#scene-0 .imgbox[data-slot="2"] img').getAttribute('src'),
                      document.querySelector('#scene-0 .stage img.base').getAttribute('src'),
                      document.querySelector('#scene-0 .stage .top img').getAttribute('src')]""")
    assert src[2] == src[0] and src[3] == src[1] and src[0] != src[1]
    top = 'document.querySelector("#scene-0 .stage .top")'
    _set(page, 0, "slide", "20", "input")
    assert "20%" in page.js(f"{top}.style.clipPath")
    # the flicker's own events, recorded in the page: each change of the top image's style
    page.js(f"""(window.__flicks = [], new MutationObserver(() => window.__flicks.push(
        [{top}.style.visibility, {top}.style.clipPath])).observe({top}, {{attributes: true,
        attributeFilter: ["style"]}}), true)""")
    page.click("#scene-0 .flick")
    assert page.js('document.querySelector("#scene-0 .flick").classList.contains("on")')
    for _ in range(2400):  # until it has toggled both ways (a bound on polls, not on its speed)
        flicks = page.js("window.__flicks")
        if {"visible", "hidden"} <= {v for v, _c in flicks}:
            break
        time.sleep(0.05)
    else:
        raise AssertionError(f"the flicker never showed and hid B: {flicks}")
    assert all(c == "none" for _v, c in flicks), flicks  # flicker shows B whole, never the slider's cut
    page.click("#scene-0 .flick")
    assert not page.js('document.querySelector("#scene-0 .flick").classList.contains("on")')
    assert page.js(f"{top}.style.visibility") == "visible" and "20%" in page.js(f"{top}.style.clipPath")


def test_sorting_the_metrics_table(page, built):
    _html, res = built
    col = 4 + NUMERIC.index("mean_abs")
    header = f"#all-metrics thead th:nth-child({col + 1})"
    key = [(r["scene"], r["method"], r["pass"]) for r in res["records"]]
    vals = [r["mean_abs"] if r["mean_abs"] is not None else math.inf for r in res["records"]]
    asc = [key[i] for i in sorted(range(len(key)), key=lambda i: vals[i])]
    desc = [key[i] for i in sorted(range(len(key)), key=lambda i: vals[i], reverse=True)]
    assert asc != key  # sorting changes the order: the test can see it
    for want, cls in ((asc, "asc"), (desc, "desc")):
        page.click(header)
        rows = _table(page, "#all-metrics")
        assert [tuple(c[0] for c in row[:3]) for row in rows] == want, cls
        assert page.js(f'document.querySelector("{header}").classList.contains("{cls}")')
    floats = [float(row[col][1]) for row in _table(page, "#all-metrics")]
    assert floats == sorted(floats, reverse=True)


def test_no_console_errors(page):
    errors = [c for c in page.console if c.startswith(("error", "exception"))]
    assert not errors, errors
    assert np.isfinite(page.js("document.body.scrollHeight"))


def test_positive_control_an_unescaped_name_runs_its_script(built, tmp_path):
    """The same page with the hostile scene name written unescaped (what autoescape prevents): the
    name's script runs, so the escaping test above can tell."""
    from markupsafe import escape

    html, _res = built
    text = html.read_text()
    assert f"<h3>{escape(report_fixture.EVIL)} " in text
    raw = html.parent / "unescaped.html"
    raw.write_text(text.replace(f"<h3>{escape(report_fixture.EVIL)} ", f"<h3>{report_fixture.EVIL} ", 1))
    with Page(raw.resolve().as_uri()) as p:
        p.wait('document.body && document.body.dataset.ready === "1"')
        assert "pwned" in p.js("document.title")
        assert p.js("document.querySelectorAll('script').length") == 3


# --- the viewer: zoom, pan, pixel readout, keyboard, EXR links, legend (real input events) -------

W, H = 48, 32  # report_fixture's frame
SCENE = "#scene-0"


@pytest.fixture(scope="module")
def viewer(built):
    """A page of its own: these tests zoom, pan and press keys."""
    html, _res = built
    with Page(html.resolve().as_uri(), size=(1280, 1400)) as p:
        p.wait('document.body && document.body.dataset.ready === "1"')
        _set(p, 0, "m-sel", "schlick", "change")
        _set(p, 0, "p-sel", "beauty", "change")
        p.wait(f'document.querySelector("{SCENE} .imgbox[data-slot=\\"2\\"] img").naturalWidth > 0')
        yield p


def _at(page, selector, fx, fy):
    """The viewport point at fractions (fx, fy) of an element's box."""
    r = page.rect(selector)
    return r["left"] + fx * r["width"], r["top"] + fy * r["height"]


def _pixel_point(page, slot, ix, iy):
    """The viewport point of image pixel (ix, iy)'s centre in a panel, at zoom 1."""
    return _at(page, f'{SCENE} .imgbox[data-slot="{slot}"]', (ix + 0.5) / W, (iy + 0.5) / H)


def _readout(page):
    """{label: text} of the pixel readout, once every value is loaded."""
    page.wait(f'document.querySelector("{SCENE}").dataset.readout === "1"')
    return page.js(f"""(function () {{ var o = {{}};
        document.querySelectorAll("{SCENE} .readout tr").forEach(function (tr) {{
            o[tr.cells[0].textContent] = tr.cells[1].textContent; }}); return o; }})()""")


def _hover(page, x, y):
    page.mouse("mouseMoved", x, y)
    r = _readout(page)
    return tuple(int(v) for v in r["pixel"].strip("()").split(",")), r


def _values(text):
    return [float(v) for v in text.split()]


def test_readout_is_the_exrs_at_known_pixels(viewer, built):
    html, res = built
    n = res["scenes"][0]["exponents"][0]
    want = {"POV-Ray exact": report_fixture.disc_image(H, W, n, None, "beauty"),
            "Blender exact": report_fixture.disc_image(H, W, n, "exact", "beauty"),
            "Blender approximation (schlick)": report_fixture.disc_image(H, W, n, "schlick", "beauty")}
    exr = metrics.read_image(html.parent.parent / "renders" / "spheres" / "schlick" / "beauty.exr")
    for ix, iy in ((30, 18), (24, 16), (5, 3), (20, 25)):
        got, r = _hover(viewer, *_pixel_point(viewer, 2, ix, iy))
        assert got == (ix, iy)
        for label, img in want.items():
            shown = _values(r[label])
            assert all(_close(t, v) for t, v in zip(r[label].split(), img[iy, ix], strict=True)), (label, ix, iy, shown)
        assert np.allclose(_values(r["Blender approximation (schlick)"]), exr[iy, ix, :3], rtol=2e-3, atol=1e-6)
        err = float(np.max(np.abs(want["Blender approximation (schlick)"][iy, ix] - want["POV-Ray exact"][iy, ix])))
        words = r["Error heatmap"].split()
        assert _close(words[2], err) and words[4] == "10" and _close(words[6].rstrip(")"), 10 * err), r["Error heatmap"]
    # at (30, 18) the three differ (t^20 = 0.074, Schlick 0.26): a readout of the wrong image would fail
    _got, r = _hover(viewer, *_pixel_point(viewer, 0, 30, 18))
    assert _values(r["POV-Ray exact"]) != _values(r["Blender approximation (schlick)"])


def test_readout_gives_the_flip_maps_value(viewer, built):
    """FLIP mode (beauty pass): the heatmap row is the FLIP map's value at the pixel, which is the
    record's FLIP map (its mean is the record's flip_mean within the PNG's 1/510)."""
    from PIL import Image

    html, res = built
    _set(viewer, 0, "p-sel", "beauty", "change")
    _set(viewer, 0, "g-sel", "flip", "change")
    src = viewer.js(f'document.querySelector("{SCENE} .imgbox[data-slot=\\"3\\"] img").getAttribute("src")')
    with Image.open(html.parent / src) as im:
        assert im.mode == "P"
        flip = np.asarray(im, dtype=np.float64) / 255
    rec = next(r for r in res["records"] if (r["scene"], r["method"], r["pass"]) == ("spheres", "schlick", "beauty"))
    assert abs(flip.mean() - rec["flip_mean"]) <= 1 / 510 and flip.max() > 0.1
    iy, ix = np.unravel_index(np.argmax(flip), flip.shape)
    for x, y in ((ix, iy), (3, 3)):
        got, r = _hover(viewer, *_pixel_point(viewer, 3, x, y))
        words = r["Error heatmap"].split()
        assert got == (x, y) and words[0] == "FLIP" and _close(words[1], flip[y, x]), r["Error heatmap"]
    _set(viewer, 0, "g-sel", "10", "change")
    assert not _readout(viewer)["Error heatmap"].startswith("FLIP")


def _named(pov: int, bl: int, mat: int) -> str:
    """The readout's object line for ids (POV-Ray's, Cycles' object and material), written here from
    the fixture's names (report_fixture.BALL, FLOOR)."""
    objs = {i: o for i, o, _m in (report_fixture.BALL, report_fixture.FLOOR)}
    mats = {material_id(m): m for _i, _o, m in (report_fixture.BALL, report_fixture.FLOOR)}

    def one(i, m):
        return "background" if i == 0 else f"object '{objs[i]}'" + (f" (material '{mats[m]}')" if m else "")

    return f"Blender: {one(bl, mat)} · POV-Ray: {one(pov, 0)}"


def test_readout_names_the_object_in_both_renderers(viewer, built):
    """The object line at a pixel of each kind: the ball, the floor (both renderers), the floor that
    only POV-Ray shows (Cycles: background) and the background; each is the fixture's id planes at
    that pixel, so a readout of the wrong plane (POV-Ray's for both, say) or pixel would fail."""
    html, res = built
    n = res["scenes"][0]["exponents"][0]
    pov, bl, mat = report_fixture.id_planes(H, W, n)
    want = {(24, 16): "Blender: object 'Ball' (material 'Red') · POV-Ray: object 'Ball'",
            (40, 30): "Blender: object 'Floor' (material 'Wood') · POV-Ray: object 'Floor'",
            (2, 30): "Blender: background · POV-Ray: object 'Floor'",
            (3, 2): "Blender: background · POV-Ray: background"}
    for (ix, iy), text in want.items():
        assert _named(pov[iy, ix], bl[iy, ix], mat[iy, ix]) == text  # the fixture is what this test says
        for slot in (0, 2):
            got, r = _hover(viewer, *_pixel_point(viewer, slot, ix, iy))
            assert got == (ix, iy) and r["Object"] == text, (ix, iy, r.get("Object"))
    # each scene's id script names only the ids it shows (not the unseen object 9)
    ids = [f.read_text() for f in (html.parent / "px").glob("*.js") if '"names"' in f.read_text()]
    assert len(ids) == 2 and all('"Ball"' in t and '"Floor"' in t and "Unseen" not in t for t in ids)


def _scales(page):
    return page.js(f"""Array.from(document.querySelectorAll("{SCENE} .imgbox img, {SCENE} .stage img")).map(
        function (im) {{ var m = /scale\\(([0-9.e+-]+)\\)/.exec(im.style.transform); return m ? Number(m[1]) : null; }})""")


def test_wheel_zoom_and_drag_pan_are_synchronised(viewer):
    box = f'{SCENE} .imgbox[data-slot="0"]'
    x, y = _at(viewer, box, 0.3, 0.4)
    a, _ = _hover(viewer, x, y)
    assert a == (int(0.3 * W), int(0.4 * H))
    viewer.mouse("mouseWheel", x, y, deltaX=0, deltaY=-600)  # zoom in about the cursor: × e^1.2
    z = math.exp(1.2)
    assert viewer.js(f'document.querySelector("{SCENE} .zoom").textContent') == f"×{z:.3g}"
    assert all(s == pytest.approx(z) for s in _scales(viewer)) and len(_scales(viewer)) == 6  # 4 panels + A, B
    assert _hover(viewer, x, y)[0] == a  # the pixel under the cursor stayed there
    s0 = viewer.rect(box)["width"] / W
    b, _ = _hover(viewer, x + 30, y)
    assert abs(b[0] - (a[0] + 30 / (s0 * z))) <= 1 and b[1] == a[1]  # 30 px are 30 / (s0·z) pixels now
    for other in (f'{SCENE} .imgbox[data-slot="2"]', f'{SCENE} .imgbox[data-slot="3"]', f"{SCENE} .stage"):
        assert _hover(viewer, *_at(viewer, other, 0.3, 0.4))[0] == a, other  # every panel shows the same view
    x, y = _at(viewer, box, 0.3, 0.4)
    labels = viewer.js(f'[document.querySelector("{SCENE} .la").textContent, document.querySelector("{SCENE} .lb").textContent]')
    viewer.drag(x, y, x - 40, y - 20)  # pan: the image follows the pointer
    c, _ = _hover(viewer, x, y)
    assert abs(c[0] - (a[0] + 40 / (s0 * z))) <= 1 and abs(c[1] - (a[1] + 20 / (s0 * z))) <= 1, (a, c)
    assert _hover(viewer, *_at(viewer, f'{SCENE} .imgbox[data-slot="3"]', 0.3, 0.4))[0] == c
    assert labels == viewer.js(f'[document.querySelector("{SCENE} .la").textContent, '
                               f'document.querySelector("{SCENE} .lb").textContent]')  # a drag is no panel choice
    viewer.key("0", "Digit0", 48)  # back to the whole frame
    assert viewer.js(f'document.querySelector("{SCENE} .zoom").textContent') == "×1"
    assert _hover(viewer, *_at(viewer, box, 0.3, 0.4))[0] == a
    for _ in range(3):  # zooming out stops at the whole frame
        viewer.mouse("mouseWheel", x, y, deltaX=0, deltaY=500)
    assert all(s == 1 for s in _scales(viewer))


def test_keys_step_methods_and_flicker(viewer):
    sel = f'document.querySelector("{SCENE} .m-sel")'
    opts = viewer.js(f"Array.from({sel}.options).map(function (o) {{ return o.value; }})")
    assert opts == ["paper-quadratic", "schlick"]
    viewer.mouse("mouseMoved", *_at(viewer, f'{SCENE} .imgbox[data-slot="1"]', 0.5, 0.5))  # this scene is active
    img = f'document.querySelector("{SCENE} .imgbox[data-slot=\\"2\\"] img").getAttribute("src")'
    viewer.key("ArrowLeft", "ArrowLeft", 37)
    assert viewer.js(f"{sel}.value") == "paper-quadratic" and "/paper-quadratic/" in viewer.js(img)
    assert "Blender approximation (paper-quadratic)" in _readout(viewer)
    viewer.key("ArrowLeft", "ArrowLeft", 37)  # the first stays the first
    assert viewer.js(f"{sel}.value") == "paper-quadratic"
    viewer.key("ArrowRight", "ArrowRight", 39)
    assert viewer.js(f"{sel}.value") == "schlick" and "/schlick/" in viewer.js(img)
    flick = f'document.querySelector("{SCENE} .flick").classList.contains("on")'
    viewer.key("f", "KeyF", 70)
    assert viewer.js(flick)
    viewer.key("f", "KeyF", 70)
    assert not viewer.js(flick)
    assert viewer.js('document.querySelector("#scene-1 .m-sel").value') == "paper-quadratic"  # only the active scene


def test_panels_link_their_exrs(viewer, built):
    html, res = built
    n = res["scenes"][0]["exponents"][0]
    for pass_name in ("specular", "beauty"):
        _set(viewer, 0, "p-sel", pass_name, "change")
        hrefs = viewer.js(f"""Array.from(document.querySelectorAll("{SCENE} .panel a.exr")).map(
            function (a) {{ return a.hidden ? null : a.getAttribute("href"); }})""")
        assert hrefs == [f"../renders/spheres/{w}/{pass_name}.exr" for w in ("povray", "exact", "schlick")]
        for href, method in zip(hrefs, (None, "exact", "schlick"), strict=True):
            img = metrics.read_image(html.parent / href)[..., :3]
            assert np.allclose(img, report_fixture.disc_image(H, W, n, method, pass_name), atol=1e-6), href


def test_legend_states_the_gain(viewer, built):
    html, _res = built
    ticks = f"""Array.from(document.querySelectorAll("{SCENE} .legend .ticks span")).map(
        function (t) {{ return t.textContent; }})"""
    bar = f'document.querySelector("{SCENE} .legend img.bar").getAttribute("src")'
    for g in (1, 10, 100, 1000):
        _set(viewer, 0, "g-sel", str(g), "change")
        t = viewer.js(ticks)
        assert t[0] == "0" and t[4].startswith("≥ ") and t[4].endswith(" |error|")
        assert [_close(v.removeprefix("≥ ").removesuffix(" |error|"), k / 4 / g) for k, v in enumerate(t)] == [True] * 5
        px = metrics.read_image(html.parent / viewer.js(bar))[0, :, :3]
        assert np.array_equal(np.round(px * 255).astype(np.uint8), palette.lut8())  # the heatmaps' own palette
    _set(viewer, 0, "g-sel", "flip", "change")
    assert viewer.js(ticks) == ["0", "0.25", "0.5", "0.75", "1 FLIP"]
    px = metrics.read_image(html.parent / viewer.js(bar))[0, :, :3]
    assert np.array_equal(np.round(px * 255).astype(np.uint8), metrics.colour_lut(metrics.FLIP_PALETTE))
    _set(viewer, 0, "g-sel", "10", "change")


def test_viewer_raised_no_errors(viewer):
    assert not [c for c in viewer.console if c.startswith(("error", "exception"))], viewer.console
