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
from phong_pipeline.client import cache, report
from phong_pipeline.compare import metrics

from tests.run import report_fixture
from tests.run.cdp import Page

METHODS = ["exact", "paper-quadratic", "schlick"]
NUMERIC = ["mean_abs", "rmse", "max_abs", "p99_abs", "psnr", "fail_fraction", "flip_mean", "flip_median",
           "predicted_mean_abs", "blender_s", "povray_s"]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """(index.html, results.json as read back) of the fixture's run. The orchestration calls are kept
    here, in one place (the same as tests/test_report.py makes)."""
    out = tmp_path_factory.mktemp("report-browser")
    scenes, store, records, res = report_fixture.build(out, METHODS)
    cache.atomic_write_json(out / "results.json", res)
    html = report.write_report(out, res, records, scenes, {})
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
    assert page.js("document.querySelectorAll('script').length") == 2  # it added no script element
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
    page.click("#scene-0 .flick")
    assert page.js('document.querySelector("#scene-0 .flick").classList.contains("on")')
    seen = set()
    end = time.monotonic() + 3.0
    while time.monotonic() < end and len(seen) < 2:
        seen.add(page.js(f"{top}.style.visibility"))
        assert page.js(f"{top}.style.clipPath") == "none"  # flicker shows B whole
        time.sleep(0.1)
    assert seen == {"visible", "hidden"}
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
