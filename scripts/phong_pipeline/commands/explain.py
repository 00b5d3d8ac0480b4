"""`phong-approx explain RESULTS_DIR [--scene S]`: where each difference of a finished run is.

Reads the run's results.json (nothing is rendered) and prints, per scene and per (method, pass),
the shading difference split by object and by material and the coverage mismatch by object (the
records' ``by_object``, ``by_material`` and ``coverage_by_object``: :mod:`phong_approx.core.breakdown`),
biggest share first, each top object with what is known of it (its causes, or "no known cause").
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..cli import UsageError
from ..client import breakdown_text


def add_arguments(p) -> None:
    p.add_argument("results_dir", metavar="RESULTS_DIR", help="a run's --out folder (holding results.json)")
    p.add_argument("--scene", action="append", metavar="S", help="only this scene (repeatable)")
    p.add_argument("--method", action="append", metavar="M", help="only this method (repeatable; default: all)")
    p.add_argument("--top", type=int, default=5, metavar="N", help="objects and materials shown per split (default 5)")


def load(results_dir) -> dict:
    """results.json of a run's folder; :class:`UsageError` naming what is missing or unreadable."""
    d = Path(results_dir)
    if not d.is_dir():
        raise UsageError(f"{str(d)!r} is not a folder (give a run's --out folder)")
    f = d / "results.json"
    try:
        data = json.loads(f.read_text())
    except FileNotFoundError:
        raise UsageError(f"{str(f)!r} does not exist: {str(d)!r} holds no finished run") from None
    except (OSError, ValueError) as e:
        raise UsageError(f"{str(f)!r} cannot be read: {e}") from None
    if not isinstance(data, dict) or not isinstance(data.get("records"), list):
        raise UsageError(f"{str(f)!r} is not a run's results (no records)")
    return data


def _fmt(v) -> str:
    return "–" if v is None else f"{v:.2e}" if abs(v) < 1e-2 and v != 0 else f"{v:.4g}"


def _table(rows: list, label: str, coverage: bool, top: int) -> list[str]:
    out = []
    head = f"      {'share':>7} {'pixels':>9} {'mean abs':>9} {'max abs':>9}  {label}"
    out.append(head + ("   (POV-Ray only / Cycles only)" if coverage else ""))
    for r in rows[:top] + [r for r in rows[top:] if r.get(label) == "(other)"]:
        name = repr(str(r.get(label)))
        if label == "object":
            name += breakdown_text.material_words(r)
        if r.get("count"):
            name = f"(other: {r['count']} more)"
        extra = f"   ({r.get('povray_only', 0):,} / {r.get('blender_only', 0):,})" if coverage else ""
        out.append(f"      {100 * r['share']:6.1f}% {r['pixels']:>9,} {_fmt(r['mean_abs']):>9} {_fmt(r['max_abs']):>9}  "
                   f"{name}{extra}")
        if label == "object" and r.get("object_id"):
            out.extend(f"{'':41}- {c}" for c in breakdown_text.causes(r))
    return out


def explain_lines(results: dict, scenes=None, methods=None, top: int = 5) -> list[str]:
    failing = {(r["scene"], r["pass"]) for r in results.get("baseline", {}).get("rows", []) if not r["ok"]}
    out = []
    for name in dict.fromkeys(r["scene"] for r in results["records"]):
        if scenes and name not in scenes:
            continue
        out.append(f"scene {name!r}")
        for r in results["records"]:
            if r["scene"] != name or (methods and r["method"] not in methods):
                continue
            flag = "  BASELINE FAILED" if r["method"] == "exact" and (name, r["pass"]) in failing else ""
            out.append(f"  {r['method']} / {r['pass']}: shading mean abs {_fmt(r.get('shading_mean_abs'))}, "
                       f"coverage mismatch {_fmt(r.get('coverage_mismatch'))}{flag}")
            if r.get("status") != "ok":
                out.append(f"    not compared: {r.get('message') or r.get('status')}")
                continue
            if r.get("by_object") is None:
                out.append("    no split by object recorded (an --antialias run has no object-id pass; runs of "
                           "versions before the split have none either)")
                continue
            lead = r["by_object"][0] if r["by_object"] else None
            if lead is not None and lead["share"] > 0:
                out.append(f"    {breakdown_text.shading_sentence(lead)}")
            out.append("    shading, by object:")
            out += _table(r["by_object"], "object", False, top)
            out.append("    shading, by material:")
            out += _table(r.get("by_material") or [], "material", False, top)
            cov = r.get("coverage_by_object") or []
            if cov:
                out.append(f"    {breakdown_text.coverage_sentence(cov[0])}")
                out.append("    coverage mismatch, by object:")
                out += _table(cov, "object", True, top)
            else:
                out.append("    coverage: both renderers see the same object on every pixel")
    return out


def main(args) -> int:
    results = load(args.results_dir)
    known = list(dict.fromkeys(r["scene"] for r in results["records"]))
    for s in args.scene or []:
        if s not in known:
            raise UsageError(f"unknown scene {s!r} for --scene: the run has {', '.join(map(repr, known)) or 'none'}")
    methods = list(dict.fromkeys(r["method"] for r in results["records"]))
    for m in args.method or []:
        if m not in methods:
            raise UsageError(f"unknown method {m!r} for --method: the run has {', '.join(map(repr, methods))}")
    if args.top < 1:
        raise UsageError(f"--top must be at least 1, got {args.top}")
    sys.stdout.write("\n".join(explain_lines(results, args.scene, args.method, args.top)) + "\n")
    return 0
