"""Which method for each material of a finished run: pure functions over its results.json.

A run's specular records carry, per material, each method's own error (``by_material_vs_exact``:
|method − exact|, both Cycles, same samples) and exact's difference from POV-Ray (``by_material``
of exact's records: the baseline on those pixels). :func:`advise` turns them into the advice of
`phong-approx advise`: per material its n, pixels, each method's measured error, its predicted
worst error over every angle at that n (``advice.worst_error_at``: what another camera could show)
and cost, and the chosen method (``advice.cheapest``); :func:`console_lines` is the table and
:func:`write_report` the page with the chosen method's heatmap on each material's pixels.
"""

from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np
from phong_approx.core import advice, breakdown
from phong_approx.core.contract import material_id
from phong_approx.core.untrusted import display_name

from . import results as res_mod

SPECULAR = "specular"
NOT_MATERIALS = {breakdown.BACKGROUND, breakdown.OTHER, breakdown.NO_MATERIAL_PASS, breakdown.SEVERAL}


def _record(results: dict, scene: str, method: str, pass_name: str) -> dict | None:
    return next((r for r in results["records"] if r["scene"] == scene and r["method"] == method
                 and r["pass"] == pass_name and r["status"] == "ok"), None)


def _rows(rec: dict | None, key: str) -> dict:
    return {r["material"]: r for r in (rec or {}).get(key) or []}


def _baseline(results: dict, scene: str, name: str) -> tuple[dict, str | None]:
    """Exact against POV-Ray on the material's shading pixels, both passes: ({pass: mean abs},
    why it fails or None). The limit is the run's baseline mean abs (``results.BASELINE_MEAN_ABS``)."""
    figures, why = {}, None
    for p in ("specular", "beauty"):
        row = _rows(_record(results, scene, "exact", p), "by_material").get(name)
        if row is None:
            why = why or f"no exact-vs-POV-Ray figure on its pixels ({p} pass not compared)"
            continue
        figures[p] = row["mean_abs"]
        if row["mean_abs"] > res_mod.BASELINE_MEAN_ABS and why is None:
            why = (f"the baseline fails on its pixels: exact differs from POV-Ray by mean abs "
                   f"{row['mean_abs']:.3g} on the {p} pass (limit {res_mod.BASELINE_MEAN_ABS:g})")
    return figures, why


def _predicted(method: str, n) -> float | None:
    if not isinstance(n, int | float) or not (math.isfinite(n) and n > 0):
        return None
    return advice.worst_error_at(method, n)


def advise(results: dict, cost: dict[str, float], max_error: float, metric: str = "max_abs",
           any_view: bool = False, min_pixels: int = 64) -> list[dict]:
    """One row per material of the run's (first) scene (module doc); ``cost``: {method: cost}."""
    scene = results["scenes"][0]["name"]
    methods = [m["id"] for m in results.get("methods") or []] or \
        list(dict.fromkeys(r["method"] for r in results["records"]))
    own = {m: _rows(_record(results, scene, m, SPECULAR), "by_material_vs_exact") for m in methods}
    names = [n for n in own.get("exact", {}) if n not in NOT_MATERIALS]
    out = []
    for name in names:
        row = own["exact"][name]
        n, pixels = row.get("n"), int(row["pixels"])
        figures, why = _baseline(results, scene, name)
        ms = []
        for m in methods:
            mine = own[m].get(name)
            err = 0.0 if m == "exact" else (None if mine is None else mine.get(metric))
            ms.append({"method": m, "error": err, "cost": cost.get(m), "predicted_worst": _predicted(m, n)})
        rec = {"material": name, "n": n, "pixels": pixels, "chosen": None, "methods": ms,
               "baseline_mean_abs": figures}
        if pixels < min_pixels:
            rec["reason"] = f"too small to judge: {pixels} pixels (fewer than --min-pixels {min_pixels})"
        elif why:
            rec["reason"] = why
        elif any_view and n is None:
            rec["reason"] = "its n is not known, so no error over every angle can be predicted"
        else:
            key = "predicted_worst" if any_view else "error"
            errors = {x["method"]: x[key] for x in ms}
            rec["chosen"] = advice.cheapest(errors, {m: c for m, c in cost.items() if m in errors}, max_error)
            if rec["chosen"] is None:
                rec["reason"] = "no method with a known cost is within the budget"
        out.append(rec)
    return out


def _fmt(v) -> str:
    return "–" if v is None else f"{v:.2e}" if v != 0 and abs(v) < 1e-2 else f"{v:.4g}"


def console_lines(doc: dict) -> list[str]:
    """The advice as a table: one line per material, its chosen method's figures, then the saving."""
    how = "predicted over every angle" if doc["any_view"] else f"measured here ({doc['metric']})"
    out = [f"advice for {display_name(doc['scene'])} on {doc['target']} ({doc['unit']}): the cheapest method with error "
           f"≤ {doc['max_error']:g}, {how}",
           f"  {'material':<24} {'n':>7} {'pixels':>8}  {'chosen':<20} {'error':>9} {'predicted':>9} "
           f"{'cost':>8} {'exact':>8}"]
    exact_cost = doc["saving"]["exact_cost"]
    for r in doc["materials"]:
        pick = next((m for m in r["methods"] if m["method"] == r["chosen"]), None)
        name = display_name(r["material"], 22)  # a name from the user's file: quoted, escaped, cut
        line = f"  {name:<24} {_fmt(r['n']):>7} {r['pixels']:>8,}  "
        if pick is None:
            out.append(line + f"{'(none)':<20} {r.get('reason', '')}")
            continue
        out.append(line + f"{pick['method']:<20} {_fmt(pick['error']):>9} {_fmt(pick['predicted_worst']):>9} "
                   f"{_fmt(pick['cost']):>8} {_fmt(exact_cost):>8}")
    s = doc["saving"]
    if doc.get("not_in_table"):
        out.append(f"  not in the cost table (not considered): {', '.join(doc['not_in_table'])}")
    out.append(f"  scene cost weighted by pixels: {_fmt(s['before'])} all exact → {_fmt(s['after'])} as chosen "
               f"({100 * (1 - s['ratio']):.1f} % saved)")
    return out


def _heatmap(out: Path, slug: str, method: str, name: str, max_error: float, dest: Path) -> bool:
    """|method − exact| on the material's pixels (the rest black), 1 = the budget; False without images."""
    from ..compare import metrics

    base = out / "renders" / slug
    files = (base / method / "specular.exr", base / "exact" / "specular.exr", base / "exact" / "matid.exr")
    if not all(f.is_file() for f in files):
        return False
    test, exact, mats = (metrics.read_image(f) for f in files)
    err = np.abs(test[:, :, :3].astype(np.float64) - exact[:, :, :3]).max(axis=2)
    mask = np.rint(mats[:, :, 0]).astype(np.int64) == material_id(None if name == breakdown.DEFAULT_NAME else name)
    gain = 1.0 / max_error if max_error > 0 else 1000.0
    metrics.write_colour_map(dest, np.clip(np.where(mask, err * gain, 0.0), 0.0, 1.0))
    return True


def write_report(out: Path, doc: dict, slug: str) -> Path:
    """``out/advice/index.html``: a section per material (its methods' figures, the choice or why
    none, the chosen method's heatmap on its pixels); the run's own report is ``out/report``."""
    d = out / "advice"
    d.mkdir(parents=True, exist_ok=True)
    e = html.escape
    parts = [f"<!doctype html><meta charset='utf-8'><title>Advice: {e(doc['scene'])}</title>",
             "<style>body{font-family:sans-serif;max-width:60em;margin:auto}td,th{padding:2px 8px;text-align:right}"
             "td:first-child,th:first-child{text-align:left}tr.chosen{font-weight:bold;background:#efe}</style>",
             f"<h1>Which method for each material of {e(doc['scene'])}</h1>",
             f"<p>Target {e(doc['target'])} ({e(doc['unit'])}); budget {doc['max_error']:g} on "
             f"{'the predicted worst error over every angle' if doc['any_view'] else e(doc['metric']) + ' measured in this view'}."
             f" Scene cost weighted by pixels: {_fmt(doc['saving']['before'])} all exact, "
             f"{_fmt(doc['saving']['after'])} as chosen. The run's report: <a href='../report/index.html'>report</a>.</p>"]
    for i, r in enumerate(doc["materials"]):
        parts.append(f"<h2>{e(r['material'])}</h2><p>n = {_fmt(r['n'])}, {r['pixels']:,} pixels. "
                     + (f"Chosen: <b>{e(r['chosen'])}</b>." if r["chosen"] else f"No advice: {e(r.get('reason', ''))}.")
                     + "</p>")
        parts.append("<table><tr><th>method</th><th>error here</th><th>predicted worst</th><th>cost</th></tr>")
        for m in r["methods"]:
            cls = " class='chosen'" if m["method"] == r["chosen"] else ""
            parts.append(f"<tr{cls}><td>{e(m['method'])}</td><td>{_fmt(m['error'])}</td>"
                         f"<td>{_fmt(m['predicted_worst'])}</td><td>{_fmt(m['cost'])}</td></tr>")
        parts.append("</table>")
        if r["chosen"] and _heatmap(out, slug, r["chosen"], r["material"], doc["max_error"], d / f"material-{i}.png"):
            r["heatmap"] = f"advice/material-{i}.png"
            parts.append(f"<p><img src='material-{i}.png' alt='heatmap'><br>|{e(r['chosen'])} − exact| on this "
                         "material's pixels; full colour = the budget.</p>")
    (d / "index.html").write_text("\n".join(parts) + "\n", encoding="utf-8")
    return d / "index.html"
