"""The offline, self-contained HTML report of a run: ``<out>/report/index.html``.

Everything the page needs is inside ``report/``: inline CSS and JS, images as relative files
under ``report/img`` (hard links to the cached renders) and plots under ``report/plots``; no
external URL anywhere. Names from scenes and user files reach the page only through jinja2's
autoescape (HTML) and ``tojson`` (the embedded data), never as raw markup.

Plots (SVG, :mod:`.svg_plot`): the models' error curves |S(x) − 2^x| against x (eq. (2)) and their worst error against n,
from ``phong_pipeline.study.analysis`` when it provides ``error_curve`` or else from the models core;
and the measured error in the renders against x (from the x AOV) beside the predicted one.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
from phong_approx.core import palette
from phong_approx.core.compare_metrics import METRICS, NAMES, RANKED
from phong_approx.core.contract import PASSES

from ..compare import metrics
from ..stages.registry import get as stage
from . import batch, cache, report_pixels, svg_plot

# beside the metrics: the all-metrics table's other columns, and the scene view's (with headings)
TABLE_EXTRA = ("predicted_mean_abs", "blender_s", "povray_s")
SCENE_VIEW_EXTRA = {"predicted_mean_abs": "predicted mean abs", "blender_vs_exact_mean_abs": "Blender vs exact",
                    "blender_s": "Blender s", "povray_s": "POV-Ray s"}


def compared_text(c: dict | None) -> str:
    """One line for the report: the camera type, lights by type (and sub-lights), automatic camera/light,
    objects, materials by mapping, textures compared / flattened / missing, holdouts, objects left out
    (names escaped by the template)."""
    if not c:
        return ""
    lights = ", ".join(f"{n} {t.lower()}" for t, n in sorted(c.get("lights", {}).items())) or "none"
    parts = [*([f"{c['camera']} camera"] if c.get("camera") else []),
             f"lights {lights} ({c.get('sub_lights', 0)} as rendered, area grid {c.get('area_grid')})",
             f"{c.get('objects', 0)} objects",
             "materials " + (", ".join(f"{n} {k}" for k, n in sorted(c.get("materials", {}).items())) or "none")]
    if c.get("automatic_camera"):
        parts.append("automatic camera")
    if c.get("automatic_light"):
        parts.append("automatic key light")
    n_tex = [len(c.get(k) or []) for k in ("textures", "textures_flattened", "textures_missing")]
    if any(n_tex):
        baked = len(c.get("textures_baked") or [])
        of_them = f" ({baked} baked from a node network)" if baked else ""
        parts.append(f"image textures: {n_tex[0]} compared{of_them}, {n_tex[1]} flattened (replaced by the socket's "
                     f"value), {n_tex[2]} missing")
    if c.get("holdouts"):
        parts.append("holdouts compared as ordinary objects: " + ", ".join(c["holdouts"]))
    if c.get("left_out"):
        parts.append("left out: " + ", ".join(f"{o['name']} ({o['why']})" for o in c["left_out"]))
    return "; ".join(parts)

def _rel_link(src: Path, dst: Path, placed: set) -> str:
    placed.add(dst)
    return cache.link_or_copy(src, dst).as_posix()


def _drop_stale(img: Path, placed: set) -> None:
    """Remove what an earlier report left under ``img`` and this one did not place (the images
    themselves are kept: an unchanged re-run relinks nothing)."""
    for f in sorted(img.rglob("*"), reverse=True):
        if f.is_dir():
            if not any(f.iterdir()):
                f.rmdir()
        elif f not in placed:
            f.unlink()


def _palette_bar(img: Path, name: str, rep: Path, placed: set) -> str:
    """The colour bar of a palette (256 × 1, the heatmaps' own entries), relative to the report;
    its file is named after the code that draws it, so an unchanged re-run draws nothing."""
    key = cache.hash_obj([name, *(Path(m.__file__).read_text() for m in (metrics, palette))])[:12]
    path = img / f"palette_{name}_{key}.png"
    placed.add(path)
    if not path.is_file():
        metrics.write_colour_map(path, np.linspace(0, 1, 256, dtype=np.float32)[None, :], name)
    return Path(os.path.relpath(path, rep)).as_posix()


def _models_curves(method_ids, xs, n_values):
    """|S_m − exact| on an x grid (at n = 50) and the worst |S_m − t^n| over t for each n."""
    from phong_approx.core import models

    from ..study import analysis

    n0 = 50.0
    curves, worst = {}, {}
    t_grid = np.linspace(0.0, 1.0, 4001)
    for m in method_ids:
        y = np.abs(analysis.error_curve(m, xs, n0))  # error_curve is signed: S − 2^x
        curves[m] = y
        w = []
        for n in n_values:
            # t spaced where cos^n changes: uniform in x down to x = -30, plus the whole [0, 1]
            t = np.concatenate([np.exp2(np.linspace(-30, 0, 600) / n), t_grid])
            w.append(float(np.max(np.abs(models.evaluate(m, t, n) - np.power(t, n)))))
        worst[m] = w
    return curves, worst


def cached_plots(plot_dir: Path, results: dict, records: list[dict]) -> list[dict]:
    """:func:`make_plots`, skipped when its inputs (the records' numbers, the methods, this code) are
    unchanged: an unchanged re-run redraws nothing."""
    key = cache.hash_obj({"methods": results["methods"], "scenes": results["scenes"],
                          "code": [Path(f).read_text() for f in (__file__, svg_plot.__file__)],
                          "records": [{k: v for k, v in r.items() if k not in ("dir", "cached")} for r in records]})
    index = plot_dir / "plots.json"
    try:
        got = json.loads(index.read_text())
        if got["key"] == key and all((plot_dir / p["file"]).is_file() for p in got["plots"]):
            return got["plots"]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    plots = make_plots(plot_dir, results, records)
    cache.atomic_write_json(index, {"key": key, "plots": plots})
    return plots


def make_plots(plot_dir: Path, results: dict, records: list[dict]) -> list[dict]:
    """The three charts of every report, as SVG files in ``plot_dir`` (:mod:`.svg_plot`)."""
    plot_dir.mkdir(parents=True, exist_ok=True)
    methods = [m["id"] for m in results["methods"]]
    colours = {m: svg_plot.COLOURS[i % len(svg_plot.COLOURS)] for i, m in enumerate(methods)}
    out = []

    xs = np.linspace(-12, 0, 600)
    ns = np.geomspace(1, 1000, 28)
    curves, worst = _models_curves(methods, xs, ns)

    ch = svg_plot.Chart("Models: error against x", "x = n·log2(cos γ)   (eq. 2)", "|S(x) − 2^x|  at n = 50")
    for m in methods:
        if m != "exact":
            ch.line(xs, curves[m], colours[m], label=m)
    out.append(_save(ch, plot_dir, "model_error_x.svg") | {"title": "Models: error against x",
                "caption": "The models core's |S − 2^x| on a grid of x (n = 50 for the methods that depend on n)."})

    ch = svg_plot.Chart("Error against n: models (lines), renders (×, max abs per n)", "n (phong_size)",
                        "max |S − cosⁿ γ|", xlog=True, ylog=True)
    for m in methods:
        if m != "exact":
            ch.line(ns, np.maximum(worst[m], 1e-9), colours[m], label=m, marker=True)
    # every scene: the per-pixel n AOV bins each record's error by the n of the pixel's material
    for r in records:
        by_n = r.get("by_n") or {}
        if r["pass"] == "specular" and r["status"] == "ok" and r["method"] != "exact" and by_n.get("n"):
            ch.scatter(by_n["n"], np.maximum(by_n["max_abs"], 1e-9), colours[r["method"]])
    out.append(_save(ch, plot_dir, "error_n.svg") | {"title": "Error against n",
                "caption": "Lines: worst error over γ from the models core. Crosses: max abs error measured in "
                           "the specular pass of every scene, per n (the pixels whose material has that n)."})

    # measured (POV-Ray vs Blender, specular pass) and predicted error against x, pooled over scenes
    ch = svg_plot.Chart("Renders: measured (solid) and predicted (dashed) error against x",
                        "x from the Blender x AOV (first light)", "mean |error| per pixel", ylog=True)
    for m in methods:
        meas, pred = _pool_by_x(records, m, "by_x"), _pool_by_x(records, m, "predicted_by_x")
        if meas is not None:
            ch.line(meas[0], meas[1], colours[m], label=m)
        if pred is not None and m != "exact":
            ch.line(pred[0], pred[1], colours[m], dash=True)
    out.append(_save(ch, plot_dir, "measured_error_x.svg") | {"title": "Measured and predicted error against x",
                "caption": "Specular pass, all scenes pooled: POV-Ray vs Blender per pixel (solid) and the error "
                           "the models core predicts from each pixel's x (dashed)."})
    return out


def _save(chart: svg_plot.Chart, plot_dir: Path, name: str) -> dict:
    """Write one chart; the report's entry for it (title and caption added by the caller)."""
    cache.atomic_write_text(plot_dir / name, chart.svg())
    return {"file": name}


def _pool_by_x(records, method, key):
    rows = [r[key] for r in records if r["method"] == method and r["pass"] == "specular" and r.get(key)]
    if not rows:
        return None
    x = np.asarray(rows[0]["x"])
    s = np.zeros_like(x)
    c = np.zeros_like(x)
    for b in rows:
        cnt = np.asarray(b["count"], dtype=np.float64)
        mean = np.asarray([0.0 if v is None else v for v in b["mean_abs"]])
        s += cnt * mean
        c += cnt
    sel = c > 0
    if not np.any(sel):
        return None
    return x[sel], np.maximum(s[sel] / c[sel], 1e-9)


def _num(v, digits=3):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if v == 0:
        return "0"
    return f"{v:.{digits}e}" if abs(v) < 1e-2 or abs(v) >= 1e4 else f"{v:.{digits + 1}g}"


def _cnum(v) -> str:
    """A number in few characters, for tables that must fit the screen: 3 significant digits, the
    exponent without padding (``1.21e-6``); the exact value is the cell's title and sort key."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if v == 0:
        return "0"
    if 1e-2 <= abs(v) < 1e4:
        return f"{v:.3g}"
    mant, exp = f"{v:.2e}".split("e")
    return f"{mant}e{int(exp)}"


def write_report(out: Path, results: dict, records: list[dict], scenes, paths: dict, cost_json=None,
                 pixels: report_pixels.Prefetch | None = None) -> Path:
    """Render ``out/report/index.html`` (plus img/ and plots/ beside it); returns its path.

    ``cost_json``: a `phong-approx cost --out` result (default: ``out/cost.json`` when it exists)
    adds the cost-versus-error chart to the plots; ``pixels``: pixel scripts made during the run
    (:class:`report_pixels.Prefetch`)."""
    import jinja2

    from .report_breakdown import scene_view as breakdown_view

    out = Path(out)
    rep = out / "report"
    img = rep / "img"
    placed: set[Path] = set()
    scene_views = []
    for s in scenes:
        sv = {"name": s.name, "slug": s.slug, "description": s.description, "builtin": s.builtin,
              "error": s.error, "skipped": getattr(s, "skipped", None), "exponents": s.exponents, "warnings": list(getattr(s, "warnings", []) or []),
              "size": [int(v) for v in (getattr(s, "size", None) or ())],
              "compared": compared_text(getattr(s, "compared", None)), "povray": {}, "methods": {}}
        for p in PASSES:
            pov = (s.pov or {}).get(p) or {}
            if pov.get("ok") and stage("povray").hooks().shown(pov["dir"], p).exists():
                sv["povray"][p] = os.path.relpath(_rel_link(stage("povray").hooks().shown(pov["dir"], p),
                                                        img / s.slug / "povray" / f"{p}.png", placed), rep)
        for r in records:
            if r["scene"] != s.name:
                continue
            mv = sv["methods"].setdefault(r["method"], {})
            entry = {"status": r["status"], "message": r["message"],
                     "numbers": {k: r.get(k) for k in (*NAMES, *SCENE_VIEW_EXTRA, "max_x", "max_y")},
                     "predicted_basis": r.get("predicted_basis")}
            if r["status"] == "ok" and r.get("dir"):
                shown = stage("compare").hooks().shown(r["dir"])  # its entry's images (stages.plumbing)
                base = img / s.slug / r["method"]
                entry["image"] = os.path.relpath(_rel_link(shown["image"], base / f"{r['pass']}.png", placed), rep)
                entry["heat"] = {str(g): os.path.relpath(_rel_link(f, base / f"{r['pass']}_heat{g}.png", placed), rep)
                                 for g, f in shown["heat"].items()}
                if shown["flip"].exists():  # FLIP is computed on the beauty pass
                    entry["flip"] = os.path.relpath(_rel_link(shown["flip"], base / f"{r['pass']}_flip.png", placed), rep)
            mv[r["pass"]] = entry
        failing = {r["pass"] for r in results["baseline"]["rows"] if r["scene"] == s.name and not r["ok"]}
        sv["breakdown"] = breakdown_view(records, s.name, failing=failing)  # where the difference is
        scene_views.append(sv)

    # the EXRs each panel shows: links, and the floats of the pixel readout (report_pixels)
    exrs = {(k[1], k[2], k[3]): out / v for k, v in (paths or {}).items() if len(k) == 4 and k[0] == "exr"}
    slugs = {s.name: s.slug for s in scenes}
    flips = {f"{sv['slug']}/{m}/{p}/flip": rep / e["flip"] for sv in scene_views
             for m, by_pass in sv["methods"].items() for p, e in by_pass.items() if e.get("flip")}
    # each scene's id passes (renders/<slug>/ids): the readout names the object under the cursor
    ids = {f"{slugs[k[1]]}/ids": report_pixels.IdPlanes(out / v) for k, v in (paths or {}).items()
           if len(k) == 2 and k[0] == "ids" and k[1] in slugs}
    scripts = report_pixels.write_pixel_scripts(
        rep, {f"{slugs[sc]}/{who}/{p}": f for (sc, who, p), f in exrs.items() if sc in slugs} | flips | ids, pixels)
    for sv in scene_views:
        for m, by_pass in sv["methods"].items():
            for p, e in by_pass.items():
                if (src := scripts.get(f"{sv['slug']}/{m}/{p}/flip")) is not None:
                    e["flip_px"] = src
        sv["exr"], sv["px"], sv["ids_px"] = {}, {}, scripts.get(f"{sv['slug']}/ids")
        for (sc, who, p), f in exrs.items():
            if sc == sv["name"]:
                sv["exr"].setdefault(who, {})[p] = Path(os.path.relpath(f, rep)).as_posix()
                if (src := scripts.get(f"{sv['slug']}/{who}/{p}")) is not None:
                    sv["px"].setdefault(who, {})[p] = src
    legend = {"error": _palette_bar(img, metrics.ERROR_PALETTE, rep, placed),
              "flip": _palette_bar(img, metrics.FLIP_PALETTE, rep, placed)}
    _drop_stale(img, placed)

    plots = cached_plots(rep / "plots", results, records)
    plots = plots + cost_plot(rep / "plots", Path(cost_json) if cost_json else out / "cost.json")
    (out / "plots").mkdir(parents=True, exist_ok=True)
    for p in plots:
        shutil.copy2(rep / "plots" / p["file"], out / "plots" / p["file"])

    env = jinja2.Environment(loader=jinja2.PackageLoader("phong_pipeline.client", "templates"),
                             autoescape=jinja2.select_autoescape(["html", "j2"], default=True),
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = _num
    env.filters["cnum"] = _cnum
    tpl = env.get_template("report.html.j2")
    numbers = [*NAMES, *TABLE_EXTRA]
    table = [{k: r.get(k) for k in ("scene", "method", "pass", "status", *numbers, "message")} for r in records]
    data = {"scenes": scene_views, "gains": list(metrics.HEATMAP_GAINS),
            "methods": [m["id"] for m in results["methods"]], "legend": legend,
            # the scene view's figures: every metric, then the rest, with their headings
            "nums": [[m.name, m.label] for m in METRICS] + [[k, SCENE_VIEW_EXTRA[k]] for k in SCENE_VIEW_EXTRA]}
    # the batch: each file's status (the filters read it) and the baseline rows failing first
    summary = results.get("summary") or batch.summary(results["scenes"], results["baseline"])
    data["file_status"] = summary["files"]
    html = tpl.render(results=results, scenes=scene_views, table=table, numbers=numbers, ranked=RANKED, plots=plots,
                      data=data, gains=metrics.HEATMAP_GAINS, passes=PASSES, summary=summary,
                      baseline_rows=batch.ordered_rows(results["baseline"]), slugs=slugs)
    return cache.atomic_write_text(rep / "index.html", html)


# --- cost against error (`phong-approx cost`) ----------------------------------------------------

COST_AXES = (("glsl_ns", "GLSL ns/eval"), ("c_ns", "C ns/eval (-O2)"), ("spirv_ops", "SPIR-V instructions"),
             ("cycles_s", "Cycles render time of the group"))


def pareto_front(points: list[tuple[str, float, float]]) -> list[str]:
    """Names of the (name, cost, error) points no other point beats on both (≤ both, < one)."""
    front = []
    for name, c, e in points:
        if not any((c2 <= c and e2 <= e) and (c2 < c or e2 < e) for _, c2, e2 in points):
            front.append(name)
    return front


def cost_panels(cost: dict) -> list[tuple[str, dict]]:
    """(axis label, {method id: cost ratio to exact or None}) of each chart panel: the measured axes,
    then one per GPU target (modelled SASS cycles in fast math, `cost --gpu-isa`)."""
    rows = cost["methods"]
    panels = [(label, {r["id"]: r["ratio_to_exact"].get(key) for r in rows}) for key, label in COST_AXES]
    for arch in cost.get("gpu_isa", {}).get("targets", []):
        panels.append((f"{arch} SASS cycles (fast math)",
                       {r["id"]: r.get("gpu_isa", {}).get(arch, {}).get("fast_math", {}).get("ratio_to_exact")
                        for r in rows}))
    return panels


def cost_chart(cost: dict, path: Path) -> Path:
    """Max abs error (models core) against each cost ratio to exact (:func:`cost_panels`), Pareto front marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = cost["methods"]
    floor = 0.5 * min([r["max_abs_error"] for r in rows if r["max_abs_error"]] or [1e-3])
    panels = cost_panels(cost)
    ncols = 2 if len(panels) <= 4 else 3
    nrows = -(-len(panels) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.8 * ncols, 3.5 * nrows), dpi=110, squeeze=False)
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    for ax, (label, ratios) in zip(axes.ravel(), panels, strict=False):
        pts = [(r["id"], ratios[r["id"]], r["max_abs_error"]) for r in rows
               if ratios[r["id"]] is not None and r["max_abs_error"] is not None]
        front = set(pareto_front(pts))
        for name, c, e in pts:
            on = name in front
            ax.scatter([c], [max(e, floor)], s=46 if on else 22, color="C3" if on else "C0",
                       edgecolor="black" if on else "none", zorder=3, marker="*" if e == 0 else "o")
            ax.annotate(name + (" (error 0)" if e == 0 else ""), (c, max(e, floor)), fontsize=7,
                        xytext=(4, 3), textcoords="offset points")
        fp = sorted((c, max(e, floor)) for name, c, e in pts if name in front)
        if fp:
            ax.step([p[0] for p in fp], [p[1] for p in fp], where="post", color="C3", lw=1, alpha=0.7,
                    label="Pareto front")
            ax.legend(fontsize=7, frameon=False)
        ax.axvline(1.0, color="grey", lw=0.8, ls=":")
        ax.set_yscale("log")
        ax.set_xlabel(f"{label}, ratio to exact")
        ax.set_ylabel("max abs error")
        ax.grid(True, alpha=0.3)
    gpu = f"; GPU panels: {cost['gpu_isa']['nvcc']} SASS, modelled" if "gpu_isa" in cost else ""
    fig.suptitle(f"Cost against error, measured on {cost['device']}{gpu}", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def cost_plot(plot_dir: Path, cost_json: Path) -> list[dict]:
    """The report's entry for the cost chart, made from ``cost_json``; none when there is no such file."""
    import sys

    if not cost_json.is_file():
        return []
    try:
        text = cost_json.read_text()
        cost = json.loads(text)
        # redrawn only when the cost result or this code changed (an unchanged re-run stays fast)
        key = cache.hash_obj({"cost": text, "code": Path(__file__).read_text()})
        stamp = plot_dir / "cost_error.key"
        if not ((plot_dir / "cost_error.png").is_file() and stamp.is_file() and stamp.read_text() == key):
            cost_chart(cost, plot_dir / "cost_error.png")
            cache.atomic_write_text(stamp, key)
    except (OSError, ValueError, KeyError, TypeError) as e:
        print(f"report: warning: {cost_json} is not a `phong-approx cost` result ({e}); no cost chart",
              file=sys.stderr)
        return []
    return [{"file": "cost_error.png", "title": "Cost against error",
             "caption": f"From {cost_json.name} (phong-approx cost, measured on {cost['device']}): each method's "
                        "max abs error (models core) against its cost as a ratio to exact; the Pareto front "
                        "in red."}]
