"""A run's verdicts and tables as pure functions over records: baseline, ranking, CSV (gates: :mod:`.gates`).

A record is one (scene, method, pass) with the keys of :data:`RECORD_FIELDS` (``None`` where not
measured). The baseline is the pipeline's self-check: Blender `exact` against POV-Ray on every
scene, mean absolute difference ≤ 1e-4 and fail_fraction ≤ 0.002 on both passes.
"""

from __future__ import annotations

import csv
import io
import sys

import numpy as np
from phong_approx.core.compare_metrics import NAMES, RANKED
from phong_approx.core.untrusted import csv_cell

from .. import about
from . import batch, gates

BASELINE_MEAN_ABS = 1e-4
BASELINE_FAIL_FRACTION = 0.002
EXTRA = ("dir", "by_x", "predicted_by_x", "by_n")  # carried for the report, not written to results.json

RECORD_FIELDS = (
    "scene", "method", "pass", "status", *NAMES,  # the metrics (core.compare_metrics.METRICS), in its order
    "predicted_mean_abs", "predicted_max_abs", "blender_vs_exact_mean_abs", "predicted_basis",
    "coverage_mismatch", "shading_mean_abs", "shading_max_abs", "shading_fail_fraction", "quant_floor", "nl_left_out",
    "max_x", "max_y", "n_fail", "n_warn", "light_batches", "blender_s", "povray_s", "compare_s", "flip_s", "cached", "message",
)
BASELINE_COVERAGE = 0.005
# where the difference is (core.breakdown): lists of rows, in results.json and results_by_object.csv;
# by_material_vs_exact (specular pass): the method against Cycles' exact, by material (`advise`)
BREAKDOWN = ("by_object", "by_material", "coverage_by_object", "coverage_by_material", "by_material_vs_exact")
BY_OBJECT_FIELDS = ("scene", "method", "pass", "part", "rank", "object", "material", "object_id", "pixels",
                    "mean_abs", "max_abs", "share", "povray_only", "blender_only", "facts")


def record(scene: str, method: str, pass_name: str, status="ok", message="", **kw) -> dict:
    r = dict.fromkeys(RECORD_FIELDS)
    r.update(scene=scene, method=method, **{"pass": pass_name}, status=status, message=message)
    r.update({k: v for k, v in kw.items() if k in RECORD_FIELDS or k in EXTRA or k in BREAKDOWN})
    return r


def _or(v, default):
    return default if v is None else v


def baseline(records: list[dict]) -> dict:
    """Blender exact vs POV-Ray on both passes of every scene, in two parts.

    Shading: mean abs ≤ 1e-4 and fail_fraction ≤ 0.002 on the pixels where both renderers see the
    same object; coverage: those where they do not (a huge plane's horizon, a grazing silhouette)
    ≤ 0.5 % of the frame. Without an id pass (anti-aliased runs) shading is the whole frame.
    Skipped files (status "skipped": they render nothing) are listed in ``skipped``, not checked.
    """
    rows, skipped = [], []
    for r in records:
        if r["method"] != "exact":
            continue
        if r["status"] == "skipped":  # renders nothing: nothing to check, not a failure
            skipped.append(r["scene"])
            continue
        ok = r["status"] == "ok" and r["mean_abs"] is not None
        if ok:
            shading = _or(r.get("shading_mean_abs"), r["mean_abs"])
            ff = _or(r.get("shading_fail_fraction"), r["fail_fraction"])
            ok = (shading <= BASELINE_MEAN_ABS and ff <= BASELINE_FAIL_FRACTION
                  and _or(r.get("coverage_mismatch"), 0.0) <= BASELINE_COVERAGE)
        rows.append({"scene": r["scene"], "pass": r["pass"], "ok": ok, "mean_abs": r["mean_abs"],
                     "shading_mean_abs": r.get("shading_mean_abs"), "quant_floor": r.get("quant_floor"),
                     "coverage_mismatch": r.get("coverage_mismatch"),
                     "fail_fraction": r["fail_fraction"], "shading_fail_fraction": r.get("shading_fail_fraction"), "max_abs": r["max_abs"], "status": r["status"],
                     "message": r["message"]})
    return {"ok": bool(rows or skipped) and all(x["ok"] for x in rows), "rows": rows,
            "skipped": list(dict.fromkeys(skipped)),
            "limits": {"mean_abs": BASELINE_MEAN_ABS, "fail_fraction": BASELINE_FAIL_FRACTION,
                       "coverage_mismatch": BASELINE_COVERAGE}}


def ranking(records: list[dict], methods: list[str]) -> list[dict]:
    """Methods ranked by their specular-pass mean abs error averaged over the scenes."""
    out = []
    for m in methods:
        rs = [r for r in records if r["method"] == m and r["status"] == "ok"]
        spec = [r for r in rs if r["pass"] == "specular"]
        beauty = [r for r in rs if r["pass"] == "beauty"]
        failed = len([r for r in records if r["method"] == m and r["status"] not in ("ok", "skipped")])

        def avg(rows, k):
            v = [r[k] for r in rows if r.get(k) is not None]
            return float(np.mean(v)) if v else None

        by_pass = {"specular": spec, "beauty": beauty}
        row = {"method": m, "scenes": len({r["scene"] for r in rs}), "failed": failed}
        for x in RANKED:  # each ranked metric over the scenes, on its pass: their mean or the worst
            rows, how = by_pass[x.rank[0]], x.rank[1]
            row[x.name] = avg(rows, x.name) if how == "mean" else worst_of(rows, x)
        row.update(predicted_mean_abs=avg(spec, "predicted_mean_abs"), blender_s=avg(beauty, "blender_s"))
        out.append(row)
    out.sort(key=lambda r: (r["mean_abs"] is None, r["mean_abs"] if r["mean_abs"] is not None else 0))
    for i, r in enumerate(out):
        r["rank"] = i + 1
    return out


def worst_of(rows, metric):
    """The worst value of ``metric`` over ``rows`` (its direction decides), or None."""
    v = [r[metric.name] for r in rows if r.get(metric.name) is not None]
    if not v:
        return None
    return max(v) if metric.better == "lower" else min(v)


def csv_text(records: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=RECORD_FIELDS, extrasaction="ignore")
    w.writeheader()
    for r in records:
        # names from users' files could start a spreadsheet formula (untrusted.csv_cell)
        w.writerow({k: ("" if r.get(k) is None else csv_cell(r[k])) for k in RECORD_FIELDS})
    return buf.getvalue()


def by_object_csv_text(records: list[dict]) -> str:
    """results_by_object.csv: one row per record and object (the shading split, part "shading", and
    the coverage split, part "coverage"), in each list's order (biggest share first); facts joined by "; "."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=BY_OBJECT_FIELDS, extrasaction="ignore")
    w.writeheader()
    for r in records:
        for part, key in (("shading", "by_object"), ("coverage", "coverage_by_object")):
            for rank, row in enumerate(r.get(key) or [], 1):
                cells = {"scene": r["scene"], "method": r["method"], "pass": r["pass"], "part": part, "rank": rank,
                         **row, "facts": "; ".join(row.get("facts") or [])}
                w.writerow({k: ("" if cells.get(k) is None else csv_cell(cells[k])) for k in BY_OBJECT_FIELDS})
    return buf.getvalue()


def build(records: list[dict], methods: list[str], scenes: list[dict], method_info: list[dict], settings: dict,
          provenance: dict, thresholds: dict, gate_file: dict | None = None) -> dict:
    """The content of results.json (records without their cache folders).

    ``thresholds``: the ``--fail-*`` gates (:func:`gates.cli_thresholds`), ``gate_file`` the ``--thresholds`` file's.
    """
    base = baseline(records)
    verdicts = gates.check(records, thresholds, gate_file)
    over = gates.exceeded(verdicts)
    errors = sorted({r["message"] for r in records if r["status"] not in ("ok", "skipped") and r["message"]}
                    | {s["error"] for s in scenes if s.get("error")})
    return {
        "schema_version": about.SCHEMA_VERSION,
        "baseline_ok": base["ok"], "baseline": base, "ok": base["ok"] and not over and not errors,
        "summary": batch.summary(scenes, base),
        "thresholds_exceeded": over, "gates": verdicts, "errors": errors, "ranking": ranking(records, methods),
        "records": [{k: v for k, v in r.items() if k not in EXTRA} for r in records],
        "skipped": [s["skipped"] for s in scenes if s.get("skipped")],
        "scenes": scenes, "methods": method_info, "settings": settings, "provenance": provenance,
    }


def _fmt(v) -> str:
    if v is None:
        return "–"
    if v == 0:
        return "0"
    return f"{v:.2e}" if abs(v) < 1e-2 else f"{v:.4f}"


def print_summary(results: dict, quiet: bool, file=None):
    """The baseline and the ranking on the console. Every string that can come from a file (scene
    names, messages) is a plain :class:`rich.text.Text`, never markup: a name such as ``[/b]`` prints
    as itself (rich would raise ``MarkupError`` or restyle the line)."""
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    f = file or sys.stdout
    # a log or pipe gets 160 columns (rich would assume 80 and cut the numbers, names and verdicts)
    con = Console(file=f, width=None if f.isatty() and not quiet else 160, no_color=quiet)
    b = results["baseline"]
    sm = results.get("summary") or batch.summary(results["scenes"], b)
    con.print(f"[bold]Files: {sm['pass']} passed, {sm['fail']} failed, {sm['error']} ended in an error, "
              f"{sm['skipped']} skipped[/] (of {len(sm['files'])}; the failing first below)", highlight=False)
    verdict = "PASSED" if b["ok"] else "FAILED"
    con.print(f"[bold]Baseline (Blender exact vs POV-Ray: shading mean abs ≤ {BASELINE_MEAN_ABS:g} and "
              f"fail_fraction ≤ {BASELINE_FAIL_FRACTION:g} where both see the same object, coverage ≤ "
              f"{BASELINE_COVERAGE:.1%}): "
              f"[{'green' if b['ok'] else 'red'}]{verdict}[/]")
    t = Table(show_edge=False, pad_edge=False)
    for c in ("scene", "pass", "mean abs", "shading", "16-bit floor", "coverage", "fail frac", "max abs", ""):
        t.add_column(c, justify="left" if c in ("scene", "pass", "") else "right")
    for row in batch.ordered_rows(b):  # errors, failures by how far over, skipped, passes
        v = row["verdict"]
        why = (f"FAIL {row['over']:.3g}× the limit" if v == "fail" else "ok" if v == "ok"
               else f"{v.upper()} {row['message'] or ''}")
        t.add_row(Text(str(row["scene"])), Text(str(row["pass"])), _fmt(row["mean_abs"]), _fmt(row.get("shading_mean_abs")),
                  _fmt(row.get("quant_floor")), _fmt(row.get("coverage_mismatch")), _fmt(row["fail_fraction"]),
                  _fmt(row["max_abs"]), Text(why[:70]), style=None if v in ("ok", "skipped") else "red")
    con.print(t)
    from . import breakdown_text

    for rec in breakdown_text.failing_records(results):  # where each failing scene's difference is
        lines = breakdown_text.record_lines(rec)
        if lines:
            con.print(Text(f"{rec['scene']} ({rec['pass']}):", style="bold"), highlight=False)
            for line in lines:
                con.print(Text("  " + line), highlight=False)
    t = Table(title="Methods ranked by specular mean abs error across scenes", show_edge=False, pad_edge=False)
    for c in ("#", "method", *[x.label for x in RANKED], "predicted", "failed"):
        t.add_column(c, justify="left" if c == "method" else "right")
    for r in results["ranking"]:
        t.add_row(str(r["rank"]), Text(str(r["method"])), *[_fmt(r[x.name]) for x in RANKED], _fmt(r["predicted_mean_abs"]),
                  str(r["failed"]) if r["failed"] else "")
    con.print(t)
    for s in results.get("scenes", []):  # what batching the lights cost (workers.blender.render_batches)
        if (s.get("light_batches") or 1) > 1:
            con.print(Text(f"{s['name']}: ") + Text(
                f"its sub-lights were rendered in {s['light_batches']} batches, summed (Cycles' shader stack "
                f"holds fewer at once): {s['light_batches']} Cycles renders instead of one"), highlight=False)
    for e in results.get("skipped", []):
        con.print(Text("skipped: ", style="yellow") + Text(str(e).replace("skipped: ", "", 1)), highlight=False)
    for e in results.get("errors", []):
        con.print(Text("error: ", style="red") + Text(str(e)), highlight=False)
