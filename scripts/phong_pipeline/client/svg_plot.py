"""The report's line and scatter charts, written as SVG text here.

matplotlib costs seconds of every run's report (importing it, laying out three log-scale
charts), serial after the last task; these charts are a few kilobytes of text
drawn in milliseconds, and stay sharp at any zoom in the report viewer. Every label is escaped
(``xml.sax.saxutils``): no text reaches the page as markup. matplotlib still draws
``phong-approx models --plots`` and the cost chart, which are not on every run's path.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import escape, quoteattr

# matplotlib's tab10, so the report's colours stay what they were, then two more: 11 methods today
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
           "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#000000", "#393b79")
SUPER = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def nice_ticks(lo: float, hi: float, target: int = 6) -> list[float]:
    """Ticks at 1, 2 or 5 × 10^k steps covering [lo, hi], about ``target`` of them."""
    if not hi > lo:
        return [lo]
    raw = (hi - lo) / max(target - 1, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9)
    ticks = []
    k = first
    while k * step <= hi + 1e-9 * step:
        ticks.append(round(k * step, 12) + 0.0)  # + 0.0: no "-0"
        k += 1
    return ticks


def log_ticks(lo: float, hi: float) -> list[float]:
    """Decades 10^k in [lo, hi] (every other one, or fewer, when there are more than 8)."""
    a, b = math.ceil(math.log10(lo) - 1e-9), math.floor(math.log10(hi) + 1e-9)
    every = max(1, math.ceil((b - a + 1) / 8))
    return [10.0 ** k for k in range(a, b + 1, every)] or [lo]


def tick_text(v: float, log: bool) -> str:
    if log:
        return "10" + str(round(math.log10(v))).translate(SUPER)
    return f"{v:g}"


class Chart:
    """One chart: add :meth:`line` and :meth:`scatter` series, then :meth:`svg`.

    ``xlog``/``ylog`` draw log10 axes (values ≤ 0 and non-finite ones are left out, as
    matplotlib does); the legend sits right of the plot area, one entry per labelled series."""

    def __init__(self, title: str, xlabel: str, ylabel: str, *, xlog=False, ylog=False,
                 width: int = 700, height: int = 380):
        self.title, self.xlabel, self.ylabel = title, xlabel, ylabel
        self.xlog, self.ylog, self.width, self.height = xlog, ylog, width, height
        self.series: list[dict] = []
        # plot area: left, top, right, bottom (room for tick labels, the title and the legend)
        self.box = (64, 30, width - 150, height - 46)

    def line(self, x, y, colour: str, label: str | None = None, dash: bool = False, marker: bool = False):
        self.series.append({"kind": "line", "pts": self._finite(x, y), "colour": colour, "label": label,
                            "dash": dash, "marker": marker})

    def scatter(self, x, y, colour: str, label: str | None = None):
        self.series.append({"kind": "scatter", "pts": self._finite(x, y), "colour": colour, "label": label})

    def _finite(self, x, y) -> list[tuple[float, float]]:
        pts = []
        for a, b in zip(x, y, strict=True):
            a, b = float(a), float(b)
            if math.isfinite(a) and math.isfinite(b) and (a > 0 or not self.xlog) and (b > 0 or not self.ylog):
                pts.append((a, b))
        return pts

    def limits(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The data range of each axis, padded like matplotlib's margins (5 %, in log space on log axes)."""
        pts = [p for s in self.series for p in s["pts"]]
        out = []
        for i, log in ((0, self.xlog), (1, self.ylog)):
            vals = [p[i] for p in pts] or [1.0]
            lo, hi = min(vals), max(vals)
            f = (math.log10 if log else float)
            a, b = f(lo), f(hi)
            if b - a < 1e-12:
                a, b = a - 0.5, b + 0.5
            pad = 0.05 * (b - a)
            a, b = a - pad, b + pad
            out.append((10.0 ** a, 10.0 ** b) if log else (a, b))
        return out[0], out[1]

    def mapper(self):
        """Data → pixel functions for x and y (y grows downwards in SVG)."""
        (x0, x1), (y0, y1) = self.limits()
        left, top, right, bottom = self.box

        def axis(v0, v1, p0, p1, log):
            t = math.log10 if log else float
            a, b = t(v0), t(v1)
            return lambda v: p0 + (t(v) - a) / (b - a) * (p1 - p0)

        return axis(x0, x1, left, right, self.xlog), axis(y0, y1, bottom, top, self.ylog)

    def svg(self) -> str:
        (x0, x1), (y0, y1) = self.limits()
        fx, fy = self.mapper()
        left, top, right, bottom = self.box
        w, h = self.width, self.height
        out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" '
               'font-family="sans-serif" font-size="11">',
               f'<rect width="{w}" height="{h}" fill="white"/>',
               f'<text x="{(left + right) / 2:.1f}" y="18" text-anchor="middle" font-size="12">'
               f'{escape(self.title)}</text>']
        for v in (log_ticks(x0, x1) if self.xlog else nice_ticks(x0, x1)):
            if x0 <= v <= x1:
                px = fx(v)
                out.append(f'<line x1="{px:.1f}" y1="{top}" x2="{px:.1f}" y2="{bottom}" stroke="#ddd"/>'
                           f'<text x="{px:.1f}" y="{bottom + 15}" text-anchor="middle">{tick_text(v, self.xlog)}</text>')
        for v in (log_ticks(y0, y1) if self.ylog else nice_ticks(y0, y1)):
            if y0 <= v <= y1:
                py = fy(v)
                out.append(f'<line x1="{left}" y1="{py:.1f}" x2="{right}" y2="{py:.1f}" stroke="#ddd"/>'
                           f'<text x="{left - 5}" y="{py + 4:.1f}" text-anchor="end">{tick_text(v, self.ylog)}</text>')
        out.append(f'<path d="M{left} {top}V{bottom}H{right}" fill="none" stroke="#333"/>')
        out.append(f'<text x="{(left + right) / 2:.1f}" y="{h - 8}" text-anchor="middle">{escape(self.xlabel)}</text>')
        out.append(f'<text transform="translate(14 {(top + bottom) / 2:.1f}) rotate(-90)" text-anchor="middle">'
                   f'{escape(self.ylabel)}</text>')
        out.append(f'<clipPath id="area"><rect x="{left}" y="{top}" width="{right - left}" '
                   f'height="{bottom - top}"/></clipPath><g clip-path="url(#area)">')
        for s in self.series:
            out.extend(self._draw(s, fx, fy))
        out.append("</g>")
        out.extend(self._legend())
        out.append("</svg>")
        return "\n".join(out) + "\n"

    @staticmethod
    def _draw(s: dict, fx, fy) -> list[str]:
        pts = [(fx(a), fy(b)) for a, b in s["pts"]]
        if not pts:
            return []
        colour = quoteattr(s["colour"])
        if s["kind"] == "scatter":
            return [f'<path d="M{x - 3:.1f} {y - 3:.1f}l6 6m0 -6l-6 6" stroke={colour} stroke-width="1.3"/>'
                    for x, y in pts]
        d = "M" + "L".join(f"{x:.1f} {y:.1f}" for x, y in pts)
        dash = ' stroke-dasharray="5 3"' if s["dash"] else ""
        out = [f'<path d="{d}" fill="none" stroke={colour} stroke-width="1.4"{dash}/>']
        if s["marker"]:
            out.extend(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="1.8" fill={colour}/>' for x, y in pts)
        return out

    def _legend(self) -> list[str]:
        entries = [s for s in self.series if s["label"]]
        x = self.box[2] + 12
        out = []
        for i, s in enumerate(entries):
            y = self.box[1] + 8 + 15 * i
            colour = quoteattr(s["colour"])
            if s["kind"] == "scatter":
                mark = f'<path d="M{x + 7} {y - 3}l6 6m0 -6l-6 6" stroke={colour} stroke-width="1.3"/>'
            else:
                mark = f'<line x1="{x}" y1="{y}" x2="{x + 20}" y2="{y}" stroke={colour} stroke-width="2"/>'
            out.append(f'{mark}<text x="{x + 26}" y="{y + 4}">{escape(s["label"])}</text>')
        return out
