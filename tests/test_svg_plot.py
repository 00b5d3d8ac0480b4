"""The report's SVG charts (client/svg_plot): ticks, the data-to-pixel mapping, log axes and escaping."""

import math
import xml.etree.ElementTree as ET

import pytest
from phong_pipeline.client import svg_plot

NS = "{http://www.w3.org/2000/svg}"


@pytest.mark.parametrize("lo,hi", [(-12.0, 0.0), (0.0, 1.0), (3e-4, 7e-3), (-0.37, 123.0)])
def test_nice_ticks_cover_the_range_in_1_2_5_steps(lo, hi):
    t = svg_plot.nice_ticks(lo, hi)
    assert 3 <= len(t) <= 11
    assert all(lo - 1e-12 <= v <= hi + 1e-12 for v in t)
    step = t[1] - t[0]
    mant = step / 10 ** math.floor(math.log10(step))
    assert min(abs(mant - m) for m in (1, 2, 5, 10)) < 1e-6
    assert all(abs((b - a) - step) < 1e-9 * step for a, b in zip(t, t[1:], strict=False))
    assert t[0] - step < lo and t[-1] + step > hi  # no room left for another tick inside


def test_log_ticks_are_decades():
    assert svg_plot.log_ticks(0.9, 1100) == [1.0, 10.0, 100.0, 1000.0]
    many = svg_plot.log_ticks(1e-12, 1.0)
    assert len(many) <= 8 and all(abs(math.log10(v) - round(math.log10(v))) < 1e-9 for v in many)
    assert svg_plot.tick_text(1e-3, True) == "10⁻³" and svg_plot.tick_text(-2.5, False) == "-2.5"


def test_points_land_where_their_values_say():
    ch = svg_plot.Chart("t", "x", "y")
    ch.line([0.0, 10.0], [0.0, 1.0], "#000")
    (x0, x1), (y0, y1) = ch.limits()
    assert (x0, x1) == pytest.approx((-0.5, 10.5)) and (y0, y1) == pytest.approx((-0.05, 1.05))  # 5 % margins
    fx, fy = ch.mapper()
    left, top, right, bottom = ch.box
    assert fx(x0) == pytest.approx(left) and fx(x1) == pytest.approx(right)
    assert fy(y0) == pytest.approx(bottom) and fy(y1) == pytest.approx(top)  # y grows upwards on the page
    path = next(e.get("d") for e in ET.fromstring(ch.svg()).iter(NS + "path") if e.get("stroke") == "#000"
                and "L" in e.get("d"))
    (ax, ay), (bx, by) = [tuple(map(float, p.split())) for p in path[1:].split("L")]
    assert (ax, ay) == pytest.approx((fx(0.0), fy(0.0)), abs=0.06)
    assert (bx, by) == pytest.approx((fx(10.0), fy(1.0)), abs=0.06)


def test_log_axes_leave_out_what_they_cannot_show():
    ch = svg_plot.Chart("t", "x", "y", xlog=True, ylog=True)
    ch.line([1, 10, 100, -1, 1000, float("nan")], [1e-3, 0.0, 1e-2, 1e-2, 1e-1, 1.0], "#123456", label="m")
    assert ch.series[0]["pts"] == [(1.0, 1e-3), (100.0, 1e-2), (1000.0, 1e-1)]
    (x0, x1), _ = ch.limits()
    assert x0 == pytest.approx(10 ** -0.15) and x1 == pytest.approx(10 ** 3.15)  # 5 % of 3 decades each side


def test_every_label_is_escaped():
    evil = '<script>alert(1)</script>"&'
    ch = svg_plot.Chart(evil, evil, evil)
    ch.line([0, 1], [0, 1], '"/><script>x</script>', label=evil)
    text = ch.svg()
    root = ET.fromstring(text)  # well-formed whatever the labels
    assert not list(root.iter(NS + "script")) and not list(root.iter("script"))
    assert sum(e.text == evil for e in root.iter(NS + "text")) == 4  # title, both axes, the legend: as text
    # positive control: the same label written raw makes a script element (or no document at all)
    raw = text.replace("&lt;script&gt;alert(1)&lt;/script&gt;", "<script>alert(1)</script>")
    assert list(ET.fromstring(raw).iter(NS + "script"))
