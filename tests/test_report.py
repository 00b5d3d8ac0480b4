"""The HTML report: self-contained, escaped, and it renders in headless Chromium without console errors."""

import math
import re
import types

import numpy as np
from phong_pipeline import cache, metrics, report, run

from tests.run import browser, report_fixture


def _ctx(tmp_path, store):
    args = types.SimpleNamespace(timeout=60, fail_mean=None, fail_max=None, fail_flip=None, blender=None)
    ctx = run.Ctx(args, tmp_path, store, 48, 32, False, 2, run.Progress(True),
                  {"povray": "test", "blender": "test", "openimageio": "x"}, {"compare": "c1"})
    return ctx


def test_report_renders_in_chromium(tmp_path):
    methods = ["exact", "paper-quadratic", "schlick"]
    scenes, store = report_fixture.build(tmp_path, methods)
    ctx = _ctx(tmp_path, store)
    bl = {k: v for s in scenes for k, v in s.bl.items()}
    records = run.stage_compare(ctx, scenes, methods, bl)
    assert all(r["status"] == "ok" for r in records)
    # the synthetic "Blender exact" equals the reference: the baseline holds, approximations differ
    res = run.build_results(ctx, scenes, methods, bl, records)
    assert res["baseline_ok"]
    rank = [r["method"] for r in res["ranking"]]
    assert rank[0] == "exact"
    sch = next(r for r in records if r["method"] == "schlick" and r["pass"] == "specular")
    # prediction from x (n known) matches the measured error: both are the models' error here
    assert sch["predicted_mean_abs"] is not None and math.isfinite(sch["predicted_mean_abs"])
    assert abs(sch["predicted_mean_abs"] - sch["mean_abs"]) < 0.05 * sch["mean_abs"] + 1e-6

    html = report.write_report(tmp_path, res, records, scenes, {})
    text = html.read_text()
    # self-contained: no external URL, and the hostile scene name only in escaped form
    assert not re.search(r"(src|href)\s*=\s*[\"']?(https?:|//)", text)
    assert "http://" not in text and "https://" not in text
    assert report_fixture.EVIL not in text
    assert "&lt;script&gt;document.title" in text
    for m in re.finditer(r'src="([^"]+)"', text):
        assert (html.parent / m.group(1)).is_file(), m.group(1)
    assert list((tmp_path / "report" / "plots").glob("*.png"))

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
