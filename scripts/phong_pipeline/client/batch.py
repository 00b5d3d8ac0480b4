"""A batch's verdict per file, for a person who looks for the failing files first.

Pure functions over results.json's baseline (:func:`.results.baseline`) and scenes: the status of
each baseline row and of each file, the counts the report's summary and the console show, and the
order of the baseline table (errors, then failures by how far over their limits, then skipped
files, then passes).

A row (one pass of one file) is ``error`` when it was not compared (a file that is no .blend, a
renderer that failed), ``fail`` when it was compared and is over a baseline limit (shading or
coverage), ``skipped`` when the file had nothing to render, else ``ok``. A file takes its worst
row's status, and ``error`` when the scene itself has an error.
"""

from __future__ import annotations

STATUSES = ("error", "fail", "skipped", "ok")  # the baseline table's order of groups
SUMMARY_KEYS = {"ok": "pass", "fail": "fail", "error": "error", "skipped": "skipped"}  # status → summary key


def row_status(row: dict) -> str:
    """``error``, ``fail``, ``skipped`` or ``ok`` of one baseline row (module doc)."""
    if row.get("status") == "skipped":
        return "skipped"
    if row.get("ok"):
        return "ok"
    if row.get("status") == "ok" and row.get("mean_abs") is not None:
        return "fail"
    return "error"


def over(row: dict, limits: dict) -> float | None:
    """How far a compared row is from its limits: the largest of its shading mean abs, fail fraction and
    coverage mismatch, each as a multiple of its limit (the shading figures where there are any, as the
    baseline judges) (> 1: over; None when not compared)."""
    if row.get("mean_abs") is None or row.get("status") not in (None, "ok"):
        return None
    shading = row.get("shading_mean_abs")
    shading = row["mean_abs"] if shading is None else shading
    ff = row.get("shading_fail_fraction")  # what the baseline judges (results.baseline), when there is an id pass
    ff = row.get("fail_fraction") if ff is None else ff
    parts = [shading / limits["mean_abs"], (ff or 0.0) / limits["fail_fraction"],
             (row.get("coverage_mismatch") or 0.0) / limits["coverage_mismatch"]]
    return float(max(parts))


def file_status(scenes: list[dict], rows: list[dict], skipped=()) -> dict:
    """{file (scene) name: its status}, in the scenes' order; ``skipped``: the names of the files that
    render nothing (the baseline's ``skipped``: they have no baseline rows)."""
    skipped = set(skipped)
    rank = {s: i for i, s in enumerate(STATUSES)}
    by: dict = {}
    for r in rows:
        by.setdefault(r["scene"], []).append(row_status(r))
    out = {}
    for s in scenes:
        got = by.get(s["name"], [])
        if s.get("error") and not (s.get("skipped") or s.get("status") == "skipped"):
            out[s["name"]] = "error"
        elif s.get("skipped") or s.get("status") == "skipped" or (s["name"] in skipped and not got) \
                or (got and all(g == "skipped" for g in got)):
            out[s["name"]] = "skipped"
        elif not got:
            out[s["name"]] = "error"  # a scene without a baseline row was never compared
        else:
            worst = min((g for g in got if g != "skipped"), key=rank.__getitem__, default="ok")
            out[s["name"]] = worst
    return out


def summary(scenes: list[dict], baseline: dict) -> dict:
    """results.json's ``summary``: files passed, failed, ended in an error, skipped, and each file's status."""
    files = file_status(scenes, baseline["rows"], baseline.get("skipped", ()))
    counts = dict.fromkeys(SUMMARY_KEYS.values(), 0)
    for st in files.values():
        counts[SUMMARY_KEYS[st]] += 1
    return {**counts, "files": files}


def ordered_rows(baseline: dict) -> list[dict]:
    """The baseline rows as the report and the console list them, each with its ``status`` group
    (``row_status``, as ``verdict``) and ``over`` (:func:`over`): errors, failures (the furthest over first),
    skipped, passes; otherwise in the run's order."""
    rows = [{**r, "verdict": row_status(r), "over": over(r, baseline["limits"])} for r in baseline["rows"]]
    rank = {s: i for i, s in enumerate(STATUSES)}
    return sorted(rows, key=lambda r: (rank[r["verdict"]], -(r["over"] or 0.0) if r["verdict"] == "fail" else 0.0))
