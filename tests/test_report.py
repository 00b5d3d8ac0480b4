"""The HTML report: self-contained, escaped, and it renders in headless Chromium without console errors."""

import math
import re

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
