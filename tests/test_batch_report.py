"""A batch of user files, as a person runs one: bad members cost only themselves, and the report
(and the console) put the failing files first; the report in headless Chromium at 1280 px (the
counts, the order, the sort, the filters and their URL fragment, the width).

One real run (bpy, POV-Ray, the embedded Dask cluster) at a tiny size over: a valid .blend
(tests/pipeline/make_tiny_blend.py), a copy of it whose POV-Ray reference is 1 % too bright
(tests/run/inject.py ``DIM_POV``: a baseline that fails numerically), a text file and an empty file.
"""

from __future__ import annotations

import json
import re
import shutil
from html.parser import HTMLParser

import numpy as np
import pytest
from phong_pipeline.client import batch as batch_mod
from phong_pipeline.compare import metrics

from tests.pipeline import suite
from tests.run.cdp import Page
from tests.run.cli import REPO, results, run, run_env

RES = "40x30"
# a long name, as asset libraries have them (the report must wrap it, not widen its table)
GOOD = "studio_asset_library_props_kitchen_teapot_ceramic_glazed_variant_A_v0042_final.blend"
DIM, TEXT, EMPTY = "dim.blend", "notes.txt", "empty.blend"
ORDER = [TEXT, EMPTY, DIM, GOOD]  # the files as a person lists them: the bad ones between the good ones


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    p = tmp_path_factory.mktemp("tiny") / "tiny.blend"
    suite.run_script(REPO / "tests" / "pipeline" / "make_tiny_blend.py", p)
    return p


@pytest.fixture(scope="module")
def batch(tmp_path_factory, tiny):
    """(the finished process, --out, the folder of the inputs) of the mixed batch."""
    d = tmp_path_factory.mktemp("batch")
    shutil.copy(tiny, d / GOOD)
    shutil.copy(tiny, d / DIM)
    (d / TEXT).write_text("a note that is not a scene\n")
    (d / EMPTY).write_bytes(b"")
    out = d / "out"
    p = run(["--blend", *(str(d / n) for n in ORDER), "--methods", "exact",
             "--resolution", RES, "--quiet", "--out", str(out), "--cache", str(d / "cache")],
            env=run_env(d, dim_pov="dim"))
    return p, out, d


def _mean_abs(out, scene, pass_name):
    """|Blender exact − POV-Ray| averaged over the frame, from the published EXRs (not the record)."""
    slug = next(s["slug"] for s in results(out)["scenes"] if s["name"] == scene)
    pov = metrics.read_image(out / "renders" / slug / "povray" / f"{pass_name}.exr")[..., :3]
    ex = metrics.read_image(out / "renders" / slug / "exact" / f"{pass_name}.exr")[..., :3]
    return float(np.abs(ex.astype(np.float64) - pov).mean())


def test_bad_members_are_their_own_error_rows(batch):
    p, out, d = batch
    assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
    assert "Traceback" not in p.stderr
    r = results(out)
    scenes = {s["name"]: s for s in r["scenes"]}
    assert set(scenes) == {GOOD, DIM, TEXT, EMPTY}
    for name, why in ((TEXT, "not a .blend file"), (EMPTY, "empty file")):
        msg = scenes[name]["error"]
        assert msg and str(d / name) in msg and why in msg, msg
        recs = [x for x in r["records"] if x["scene"] == name]
        assert [(x["pass"], x["status"]) for x in recs] == [("beauty", "error"), ("specular", "error")]
        assert all(x["message"] == msg and x["mean_abs"] is None for x in recs)
        assert msg in r["errors"]
        assert all(not b["ok"] and b["message"] == msg for b in r["baseline"]["rows"] if b["scene"] == name)
    # the valid file rendered, compared and passed: its record is the renders' own difference
    for ps in ("beauty", "specular"):
        rec = next(x for x in r["records"] if (x["scene"], x["pass"]) == (GOOD, ps))
        assert rec["status"] == "ok" and not rec["message"]
        assert rec["mean_abs"] == pytest.approx(_mean_abs(out, GOOD, ps), rel=1e-4, abs=1e-9)
        assert rec["mean_abs"] < 1e-4
    assert {b["pass"]: b["ok"] for b in r["baseline"]["rows"] if b["scene"] == GOOD} == {"beauty": True,
                                                                                      "specular": True}
    # the dimmed copy ran too, and fails the baseline on its numbers (not an error)
    dim = {b["pass"]: b for b in r["baseline"]["rows"] if b["scene"] == DIM}
    assert dim["beauty"]["status"] == "ok" and not dim["beauty"]["ok"], dim  # the 1 % of its diffuse light
    assert dim["beauty"]["mean_abs"] == pytest.approx(_mean_abs(out, DIM, "beauty"), rel=1e-4)
    assert dim["beauty"]["mean_abs"] > 1e-4
    assert (out / "report" / "index.html").is_file()


def test_no_usable_input_is_a_usage_error(tmp_path):
    """The positive control: the same bad files without a usable one are exit 2 before any work, each
    named (the whole batch's fate before bad members became rows)."""
    (tmp_path / TEXT).write_text("a note\n")
    (tmp_path / EMPTY).write_bytes(b"")
    out = tmp_path / "out"
    p = run(["--blend", str(tmp_path / TEXT), str(tmp_path / EMPTY), str(tmp_path / "missing.blend"),
             "--methods", "exact", "--resolution", RES, "--quiet", "--out", str(out)], env=run_env(tmp_path))
    assert p.returncode == 2, p.stderr[-2000:]
    assert "no usable input" in p.stderr and "Traceback" not in p.stderr
    for name in (TEXT, EMPTY, "missing.blend"):
        assert str(tmp_path / name) in p.stderr
    assert not (out / "results.json").exists()


# --- the summary and the order: failing first ------------------------------------------------------

def expected(res) -> tuple[dict, list]:
    """(each file's status, the baseline rows as (scene, pass, status) failing first), computed here from
    results.json's records and limits: error (not compared), fail (over a limit: how far, the furthest
    first), skipped, ok."""
    lim = res["baseline"]["limits"]
    rows, skipped = [], set()
    for r in res["records"]:
        if r["method"] != "exact":
            continue
        if r["status"] == "skipped":  # renders nothing: a file status, no baseline row
            skipped.add(r["scene"])
        elif r["status"] != "ok" or r["mean_abs"] is None:
            rows.append((r["scene"], r["pass"], "error", 0.0))
        else:
            sh = r["mean_abs"] if r["shading_mean_abs"] is None else r["shading_mean_abs"]
            ff = r["fail_fraction"] if r.get("shading_fail_fraction") is None else r["shading_fail_fraction"]
            worst = max(sh / lim["mean_abs"], ff / lim["fail_fraction"],
                        (r["coverage_mismatch"] or 0) / lim["coverage_mismatch"])
            rows.append((r["scene"], r["pass"], "fail" if worst > 1 else "ok", worst))
    files = {}
    for s in res["scenes"]:
        mine = {st for sc, _p, st, _w in rows if sc == s["name"]}
        files[s["name"]] = ("error" if s.get("error") or "error" in mine else "fail" if "fail" in mine
                            else "skipped" if not mine and s["name"] in skipped else "ok")
    group = {"error": 0, "fail": 1, "skipped": 2, "ok": 3}
    order = sorted(rows, key=lambda x: (group[x[2]], -x[3] if x[2] == "fail" else 0))
    return files, [(sc, ps, st) for sc, ps, st, _w in order]


def test_summary_and_order_of_made_up_rows():
    """Every kind of row, a skipped file among them (a status results.json may carry), failures of
    different sizes out of order."""
    limits = {"mean_abs": 1e-4, "fail_fraction": 0.002, "coverage_mismatch": 0.005}
    recs = []

    def rec(scene, ps, status="ok", mean=None, ff=0.0, cov=0.0, sff=None):
        recs.append({"scene": scene, "method": "exact", "pass": ps, "status": status, "mean_abs": mean,
                     "shading_mean_abs": mean, "fail_fraction": ff if mean is not None else None,
                     "shading_fail_fraction": sff,
                     "coverage_mismatch": cov if mean is not None else None, "max_abs": mean, "message": ""})

    rec("a-ok", "beauty", mean=1e-6)
    rec("a-ok", "specular", mean=2e-5)
    rec("b-slightly", "beauty", mean=2e-4)  # 2× over
    rec("b-slightly", "specular", mean=1e-6)
    rec("c-error", "beauty", "error")
    rec("c-error", "specular", "error")
    rec("d-far", "beauty", mean=1e-6, cov=0.5)  # coverage 100× over
    rec("d-far", "specular", mean=1e-6, ff=0.01)  # 5× over
    rec("e-empty", "beauty", "skipped")
    rec("e-empty", "specular", "skipped")
    # fails on the shading pixels' fail fraction (3×) though the whole frame's is within its limit
    rec("f-shading", "beauty", mean=1e-6, ff=0.001, sff=0.006)
    rec("f-shading", "specular", mean=1e-6)
    scenes = [{"name": n, "error": None} for n in ("a-ok", "b-slightly", "c-error", "d-far", "e-empty", "f-shading")]
    from phong_pipeline.client import results as res_mod

    base = res_mod.baseline(recs)
    assert base["limits"] == limits
    res = {"records": recs, "scenes": scenes, "baseline": base}
    files, order = expected(res)
    assert files == {"a-ok": "ok", "b-slightly": "fail", "c-error": "error", "d-far": "fail", "e-empty": "skipped",
                     "f-shading": "fail"}
    assert order[:4] == [("c-error", "beauty", "error"), ("c-error", "specular", "error"),
                         ("d-far", "beauty", "fail"), ("d-far", "specular", "fail")]
    sm = batch_mod.summary(scenes, base)
    assert sm == {"pass": 1, "fail": 3, "error": 1, "skipped": 1, "files": files}
    got = batch_mod.ordered_rows(base)
    assert [(r["scene"], r["pass"], r["verdict"]) for r in got] == order
    assert [r["over"] for r in got[2:6]] == pytest.approx([100.0, 5.0, 3.0, 2.0])


class _Rows(HTMLParser):
    """The report's #summary attributes and the baseline table's rows (scene, pass, data-status)."""

    def __init__(self):
        super().__init__()
        self.summary, self.rows, self._tr, self._cells, self._in_table = None, [], None, [], False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if a.get("id") == "summary":
            self.summary = a
        if tag == "table":
            self._in_table = a.get("id") == "baseline-table"
        if self._in_table and tag == "tr" and "data-status" in a:
            self._tr, self._cells = a, []
        if self._tr is not None and tag == "td":
            self._cells.append("")

    def handle_data(self, data):
        if self._tr is not None and self._cells:
            self._cells[-1] += data

    def handle_endtag(self, tag):
        if tag == "tr" and self._tr is not None:
            self.rows.append((self._cells[0].strip(), self._cells[1].strip(), self._tr["data-status"]))
            self._tr = None


def test_summary_and_failing_first_in_results_console_and_report(batch):
    p, out, _d = batch
    res = results(out)
    files, order = expected(res)
    assert files == {TEXT: "error", EMPTY: "error", DIM: "fail", GOOD: "ok"}
    want = {"pass": 1, "fail": 1, "error": 2, "skipped": 0}
    assert {k: res["summary"][k] for k in want} == want and res["summary"]["files"] == files
    # the order is not the run's: errors, then the failure, then the passes
    assert [(b["scene"], b["pass"]) for b in res["baseline"]["rows"]] != [(s, ps) for s, ps, _ in order]
    assert [st for _s, _p, st in order] == ["error"] * 4 + ["fail", "ok", "ok", "ok"]
    # the console: the counts first, then the table in that order
    assert "Files: 1 passed, 1 failed, 2 ended in an error, 0 skipped (of 4" in p.stdout
    assert p.stdout.index("Files:") < p.stdout.index("Baseline")
    shown = [(m.group(1), m.group(2)) for m in re.finditer(r"^(\S+)\s+│ (beauty|specular) ", p.stdout, re.M)]
    # a long name is cut to the console's width (rich ends it with …): each shown name starts the expected one
    assert len(shown) == len(order) and all(ps == eps and len(sc.rstrip("…")) >= 8 and esc.startswith(sc.rstrip("…"))
                                            for (sc, ps), (esc, eps, _) in zip(shown, order, strict=True)), shown
    assert re.search(r"dim\.blend\s+│ beauty .*FAIL [0-9.]+× the limit", p.stdout)
    # the report's summary and table, as served (the browser test drives them)
    page = _Rows()
    page.feed((out / "report" / "index.html").read_text())
    assert {k: int(page.summary[f"data-{k}"]) for k in want} == want
    assert page.rows == order


# --- in headless Chromium, 1280 px wide ------------------------------------------------------------

@pytest.fixture(scope="module")
def page(batch):
    _p, out, _d = batch
    with Page((out / "report" / "index.html").resolve().as_uri(), size=(1280, 1600)) as pg:
        pg.wait('document.body && document.body.dataset.ready === "1"')
        assert pg.js("window.innerWidth") == 1280
        yield pg


def _rows(page, visible_only=False):
    """(scene, pass, data-status) of the baseline table's rows, in the page's order."""
    return [tuple(r) for r in page.js(f"""Array.from(document.querySelectorAll("#baseline-table tbody tr"))
        .filter(function (tr) {{ return {'!tr.hidden && tr.offsetParent !== null' if visible_only else 'true'}; }})
        .map(function (tr) {{ return [tr.cells[0].textContent.trim(), tr.cells[1].textContent.trim(),
                                     tr.dataset.status]; }})""")]


def _shown_scenes(page):
    return page.js("""Array.from(document.querySelectorAll(".scene")).filter(function (e) {
        return !e.hidden && e.offsetParent !== null; }).map(function (e) { return e.querySelector("h3").firstChild.textContent.trim(); })""")


def test_browser_counts_and_links(page, batch):
    _p, out, _d = batch
    files, order = expected(results(out))
    want = {k: sum(1 for v in files.values() if v == st)
            for k, st in (("pass", "ok"), ("fail", "fail"), ("error", "error"), ("skipped", "skipped"))}
    got = page.js("""(function () { var d = document.getElementById("summary").dataset;
        return {pass: d.pass, fail: d.fail, error: d.error, skipped: d.skipped}; })()""")
    assert {k: int(v) for k, v in got.items()} == want == {"pass": 1, "fail": 1, "error": 2, "skipped": 0}
    assert page.js('document.querySelector("#count-error b").textContent') == "2"
    # a count is a link to its group: the first row of the failures comes into view
    page.js("window.scrollTo(0, document.body.scrollHeight)")
    page.click("#count-fail")
    top = page.js("""(function () { var r = document.querySelector('#baseline-table tr[data-status="fail"]')
        .getBoundingClientRect(); return [r.top, r.bottom, window.innerHeight]; })()""")
    assert 0 <= top[0] and top[1] <= top[2], top
    assert page.js("location.hash") == ""  # the link does not replace the filters' fragment


def _rows_once(page, want, seconds: float = 10.0):
    """The table's rows once they equal ``want`` (a click's sort is applied by the page's script, after
    the click returns), or as they are after ``seconds``."""
    import time

    deadline = time.monotonic() + seconds
    while (rows := want[0](_rows(page))) != want[1] and time.monotonic() < deadline:
        time.sleep(0.1)
    return rows


def test_browser_order_and_sort(page, batch):
    _p, out, _d = batch
    _files, order = expected(results(out))
    assert _rows(page) == order
    # sortable like the metrics table: by mean abs (ascending: the not-compared last), then back by verdict
    res = results(out)
    vals = {(b["scene"], b["pass"]): b["mean_abs"] for b in res["baseline"]["rows"]}
    want = sorted(vals, key=lambda k: (vals[k] is None, vals[k] or 0.0))
    page.click("#baseline-table thead th:nth-child(3)")
    by_mean = _rows_once(page, (lambda rows: [(s, ps) for s, ps, _ in rows], want))
    assert by_mean == want != [(s, ps) for s, ps, _ in order]
    page.click("#baseline-table thead th:nth-child(9)")  # the verdict column: failing first again
    assert _rows_once(page, (lambda rows: rows, order)) == order


def test_browser_failing_only_and_search_in_the_fragment(page, batch):
    _p, out, _d = batch
    files, order = expected(results(out))
    failing = {n for n, st in files.items() if st in ("error", "fail")}
    assert set(_shown_scenes(page)) == set(files)
    page.click("#only-failing")
    assert page.js('document.getElementById("only-failing").checked') is True
    assert _rows(page, visible_only=True) == [r for r in order if r[0] in failing]
    assert set(_shown_scenes(page)) == failing
    shown_metrics = page.js("""Array.from(document.querySelectorAll("#all-metrics tbody tr")).filter(function (tr) {
        return !tr.hidden; }).map(function (tr) { return tr.cells[0].textContent.trim(); })""")
    assert set(shown_metrics) == failing
    assert page.js("location.hash") == "#only-failing=1"
    page.click("#only-failing")  # off again: the search alone, typed
    page.click("#file-search")
    for ch in "TEAPOT":
        page.key(ch, f"Key{ch}", ord(ch))
    assert _rows(page, visible_only=True) == [r for r in order if r[0] == GOOD]
    assert _shown_scenes(page) == [GOOD]
    assert page.js("location.hash") == "#q=TEAPOT"
    page.click("#only-failing")  # both: a passing file is no failing one
    assert _rows(page, visible_only=True) == []
    frag = page.js("location.hash")
    assert frag == "#only-failing=1&q=TEAPOT"
    url = (out / "report" / "index.html").resolve().as_uri()
    with Page(url + "#only-failing=1&q=dim", size=(1280, 1600)) as other:  # a link to the same view
        other.wait('document.body && document.body.dataset.ready === "1"')
        assert other.js('document.getElementById("only-failing").checked') is True
        assert other.js('document.getElementById("file-search").value') == "dim"
        assert _rows(other, visible_only=True) == [r for r in order if r[0] == DIM]  # both its passes
        assert _shown_scenes(other) == [DIM]
        assert other.js('document.getElementById("shown").textContent') == "showing 1 of 4 files"
    # cleared: everything again, and no fragment
    page.click("#only-failing")
    page.js('(function () { var s = document.getElementById("file-search"); s.value = "";'
            ' s.dispatchEvent(new Event("input")); })()')
    assert _rows(page, visible_only=True) == order and page.js("location.hash") == ""


def _fits(page, table):
    return page.js(f"""(function () {{ var t = document.getElementById({json.dumps(table)});
        t.scrollIntoView();  // laid out (the page skips tables far from the screen)
        return [t.scrollWidth, t.closest(".scroll").clientWidth, t.closest("section").clientWidth]; }})()""")


def test_browser_baseline_table_fits_1280(page, batch):
    tw, sw, card = _fits(page, "baseline-table")
    assert tw <= sw <= card, (tw, sw, card)
    # the long name wraps in its cell (full name in the cell's title), its numbers are short
    cell = page.js(f"""(function () {{ var td = document.querySelector('#baseline-table tr[data-scene={json.dumps(GOOD)}] td');
        var r = td.getBoundingClientRect(); return [td.title, td.textContent.trim(), r.height, r.width]; }})()""")
    assert cell[0] == cell[1] == GOOD and cell[2] > 2 * 18 and cell[3] < 400, cell
    nums = page.js("""Array.from(document.querySelectorAll('#baseline-table td[data-v]')).filter(function (td) {
        return td.dataset.v !== "" && !td.classList.contains("outcome"); }).map(function (td) {
        return [td.textContent.trim(), td.dataset.v]; })""")
    assert nums and all(len(t) <= 7 and float(t) == pytest.approx(float(v), rel=6e-3) for t, v in nums), nums
    # the positive control: the table's old cells (no wrapping) do not fit the same card
    page.js("""(function () { var s = document.createElement("style"); s.id = "old-cells";
        s.textContent = "#baseline-table td { white-space: nowrap !important; max-width: none !important; }";
        document.head.appendChild(s); })()""")
    tw_old, sw_old, _ = _fits(page, "baseline-table")
    page.js('document.getElementById("old-cells").remove()')
    assert tw_old > sw_old, (tw_old, sw_old)
    assert _fits(page, "baseline-table")[0] <= sw


def test_browser_wide_tables_keep_their_first_column(page):
    """The metrics table is wider than its card: scrolled sideways, its file column stays in place."""
    tw, sw, _card = _fits(page, "all-metrics")
    assert tw > sw, (tw, sw)
    left = page.js("""(function () { var t = document.getElementById("all-metrics"), box = t.closest(".scroll");
        box.scrollIntoView(); var before = t.tBodies[0].rows[0].cells[0].getBoundingClientRect().left,
        other = t.tBodies[0].rows[0].cells[1].getBoundingClientRect().left;
        box.scrollLeft = 400;
        var r = [before, t.tBodies[0].rows[0].cells[0].getBoundingClientRect().left,
                 other - t.tBodies[0].rows[0].cells[1].getBoundingClientRect().left, box.scrollLeft];
        box.scrollLeft = 0; return r; })()""")
    assert left[3] == 400 and left[1] == pytest.approx(left[0], abs=1) and left[2] == pytest.approx(400, abs=1), left


def test_browser_no_console_errors(page):
    errors = [c for c in page.console if c.startswith(("error", "exception"))]
    assert not errors, errors


def test_browser_500_files_open_at_once(tmp_path):
    """A report of 500 files (tests/run/big_report.py: synthetic, real images) is ready in seconds: only
    the scene sections near the screen start their viewers and load images; one far down starts when
    scrolled to. (Every viewer started at once, as before, took 72 s to be ready and 3,203 images.)"""
    from tests.run import big_report

    html, res = big_report.build(tmp_path, 500)
    assert len(res["scenes"]) == 500 and (res["summary"]["error"], res["summary"]["pass"]) == (50, 450)
    with Page(html.resolve().as_uri(), size=(1280, 1000), timeout=180) as pg:
        pg.wait('document.body && document.body.dataset.ready === "1"', timeout=180)
        ready_ms = pg.js('performance.getEntriesByType("navigation")[0].domInteractive')  # the script ran
        started = pg.js("""document.querySelectorAll('.scene[data-started="1"]').length""")
        imgs = pg.js("document.querySelectorAll('img[src]').length")
        print(f"500 files: ready after {ready_ms / 1000:.2f} s, {started} scene viewers started, {imgs} images")
        assert 1 <= started <= 5 and imgs <= 40, (started, imgs)
        assert pg.js("document.querySelectorAll('.scene').length") == 500
        assert pg.js('document.getElementById("summary").dataset.error') == "50"
        last = "document.querySelector('#scene-499 .imgbox img')"
        assert pg.js(f"{last}.getAttribute('src')") is None
        pg.js('document.getElementById("scene-499").scrollIntoView()')
        pg.wait(f"{last}.getAttribute('src') && {last}.complete && {last}.naturalWidth > 0", timeout=60)
        assert pg.js("document.querySelector('#scene-499').dataset.started") == "1"
        assert ready_ms < 20000, ready_ms  # seconds on a loaded 2-core machine, not minutes
        errors = [c for c in pg.console if c.startswith(("error", "exception"))]
        assert not errors, errors


def test_skipped_files_in_results_and_report(tmp_path):
    """A file with nothing to render (records of status ``skipped``, as results.json may carry them) is
    counted as skipped, not as an error, and has no baseline row; the run is still ok."""
    from phong_pipeline.client import report
    from phong_pipeline.client import results as res_mod

    from tests.run import report_fixture

    scenes, _store, records, res, paths = report_fixture.build(tmp_path, ("exact", "schlick"))
    empty = report_fixture.EVIL
    records = [res_mod.record(r["scene"], r["method"], r["pass"], "skipped", "nothing to render", cached=False)
               if r["scene"] == empty else r for r in records]
    res = res_mod.build(records, ["exact", "schlick"], res["scenes"], res["methods"], res["settings"],
                        res["provenance"], {})
    files, order = expected(res)
    assert files == {"spheres": "ok", empty: "skipped"}
    assert res["summary"] == {"pass": 1, "fail": 0, "error": 0, "skipped": 1, "files": files}
    html = report.write_report(tmp_path, res, records, scenes, paths)
    page = _Rows()
    page.feed(html.read_text())
    assert {k: page.summary[f"data-{k}"] for k in ("pass", "fail", "error", "skipped")} == {
        "pass": "1", "fail": "0", "error": "0", "skipped": "1"}
    # a skipped file has no baseline rows (nothing was compared): it is in the summary's count alone
    assert page.rows == order == [("spheres", "beauty", "ok"), ("spheres", "specular", "ok")]
    assert res["baseline"]["skipped"] == [empty] and res["ok"]
