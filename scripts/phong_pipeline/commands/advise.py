"""`phong-approx advise --blend FILE --max-error E --target T`: which method for each material of a scene.

The file is rendered with every method by `phong-approx run` itself (one render per scene, the same
cache and options), and its results are read per material (:mod:`..client.advise`): each method's
own error on the material's pixels (|method − exact|, both Cycles, ``--metric max_abs`` or
``p99_abs``), its predicted worst error over every angle at the material's n, and its cost on the
target from the cost table ``choose`` reads (``advice.table_costs``: c, llvmpipe and the table's
sm_XX figures; no compiler runs). The chosen method is the cheapest within ``--max-error``
(``advice.cheapest``, as ``choose``); ``--any-view`` chooses by the predicted worst error instead.
A material where exact differs from POV-Ray (the baseline, on its pixels) or that covers fewer than
``--min-pixels`` pixels gets no advice and the reason.

``--out DIR`` keeps the run's outputs there (results.json, the report) with ``DIR/advice.json`` and
``DIR/advice/index.html``; without it the run goes to a temporary folder (``--cache DIR`` keeps
its renders for the next call). Exit status: 0 advice given; 1 the file could not be rendered or
compared; 2 bad input (the option or file named).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import tempfile
from pathlib import Path

from phong_approx.core import advice
from phong_approx.core.untrusted import display_name

from .. import limits
from ..cli import CommaList, UsageError
from ..client import advise as advise_mod
from ..client import cache

DEFAULT_MIN_PIXELS = 64
METRICS = ("max_abs", "p99_abs")


def add_arguments(p):
    p.add_argument("--blend", required=True, metavar="FILE", help="the .blend file to advise on")
    p.add_argument("--max-error", required=True, type=float, metavar="E",
                   help="the largest error allowed on a material (linear units of the specular pass)")
    p.add_argument("--target", required=True, metavar="T", help="c, llvmpipe or sm_XX (the cost table's targets)")
    p.add_argument("--metric", choices=METRICS, default="max_abs",
                   help="the measured error per material: its largest pixel (default) or its 99th percentile")
    p.add_argument("--any-view", action="store_true",
                   help="choose by the predicted worst error over every angle at each material's n (what "
                        "another camera could show), not by what this view measures")
    p.add_argument("--min-pixels", type=int, default=DEFAULT_MIN_PIXELS, metavar="N",
                   help=f"a material on fewer pixels gets no advice (default {DEFAULT_MIN_PIXELS})")
    p.add_argument("--json", action="store_true", help="print the advice as JSON on stdout")
    p.add_argument("--out", metavar="DIR", help="keep the run's outputs and the advice report here")
    p.add_argument("--mode", choices=("fast_math", "ieee"), default="fast_math",
                   help="maths mode of an sm_XX target's figures (default fast_math)")
    p.add_argument("--cost", metavar="FILE", help=f"a `phong-approx cost` result (default {advice.COST_TABLE})")
    p.add_argument("--methods", action=CommaList, metavar="ID", default=["all"],
                   help="the methods to consider (default all; exact is always rendered)")
    p.add_argument("--resolution", default="320", metavar="WxH", help="render size, as for run (default 320)")
    p.add_argument("--cache", metavar="DIR", help="the run's cache folder (default: under --out, or none)")
    p.add_argument("--jobs", type=int, metavar="N", help="worker processes, as for run")
    p.add_argument("--blender", metavar="PATH", help="a Blender 4.2+ binary instead of the bpy module, as for run")
    p.add_argument("--memory-budget", metavar="SIZE", help="the batch's memory budget, as for run")
    p.add_argument("--no-bounds", action="store_true", help="the old scheduling, as for run")
    limits.add_arguments(p)  # every limit of run, passed on to it


def costs(target: str, mode: str, cost_file: str | None) -> tuple[dict[str, float], str, str]:
    """({method: cost}, unit, source) on ``target`` from the cost table; UsageError naming the option."""
    path = Path(cost_file) if cost_file else advice.COST_TABLE
    try:
        table = advice.load_table(path)
    except advice.AdviceError as e:
        raise UsageError(f"--cost {e}") from None
    valid = advice.table_targets(table)
    if target not in valid:
        raise UsageError(f"--target {target!r}: the cost table {path.name} has figures for {', '.join(valid)}")
    try:
        cost, unit = advice.table_costs(table, target, mode)
    except advice.AdviceError as e:
        raise UsageError(f"--target {target}: {e}") from None
    return cost, unit, path.name


def check(args) -> None:
    if not (math.isfinite(args.max_error) and args.max_error >= 0):
        raise UsageError(f"--max-error must be a finite number ≥ 0, got {args.max_error}")
    if args.min_pixels < 1:
        raise UsageError(f"--min-pixels must be at least 1, got {args.min_pixels}")
    f = Path(args.blend)
    if not f.is_file():
        raise UsageError(f"--blend {str(f)!r}: " + ("not a file" if f.exists() else "no such file"))


def run_args(args, out: Path) -> list[str]:
    """The `phong-approx run` command line of the advice's render (one file, every method asked)."""
    argv = ["--blend", str(args.blend), "--methods", *args.methods, "--resolution", args.resolution,
            "--out", str(out), "--quiet"]
    if args.cache:
        argv += ["--cache", args.cache]
    if args.jobs:
        argv += ["--jobs", str(args.jobs)]
    if args.blender:
        argv += ["--blender", args.blender]
    if args.memory_budget:
        argv += ["--memory-budget", args.memory_budget]
    if args.no_bounds:
        argv.append("--no-bounds")
    for lim in limits.LIMITS.values():  # the limits given, as run takes them
        v = getattr(args, lim.dest)
        if lim.kind == "switch":
            argv += [lim.option] if v else []
        elif v != lim.default:
            argv += [lim.option, repr(v)]
    if not args.out:
        argv.append("--no-report")
    return argv


def render(args, out: Path) -> dict:
    """Run the file through `phong-approx run` (its summary on stderr) and read its results.json."""
    from . import run as run_cmd

    p = argparse.ArgumentParser(prog="phong-approx advise")
    run_cmd.add_arguments(p)
    ns = p.parse_args(run_args(args, out))
    with contextlib.redirect_stdout(sys.stderr):
        run_cmd.main(ns)  # its exit status says a failed baseline too: advise judges that per material
    try:
        return json.loads((out / "results.json").read_text())
    except (OSError, ValueError):
        return {}


def main(args) -> int:
    check(args)
    cost, unit, source = costs(args.target, args.mode, args.cost)
    with contextlib.ExitStack() as stack:
        out = Path(args.out) if args.out else Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="pa-advise-")))
        results = render(args, out)
        scenes = results.get("scenes") or []
        if not scenes or scenes[0].get("error") or scenes[0].get("skipped") or not results.get("records"):
            why = (scenes[0].get("error") or scenes[0].get("skipped")) if scenes else None
            print(f"phong-approx advise: error: {display_name(str(args.blend))}: no advice: "
                  f"{why or 'the run gave no results'}",
                  file=sys.stderr)
            return 1
        rows = advise_mod.advise(results, cost, args.max_error, args.metric, args.any_view, args.min_pixels)
        doc = {"target": args.target, "max_error": args.max_error, "metric": args.metric, "any_view": args.any_view,
               "unit": unit, "cost_source": source, "scene": scenes[0]["name"], "min_pixels": args.min_pixels,
               "materials": rows, "not_in_table": [m["method"] for m in (rows[0]["methods"] if rows else [])
                                                   if m["cost"] is None],
               "saving": {**advice.saving(rows, cost), "exact_cost": cost["exact"], "unit": f"pixels × {unit}"}}
        if args.out:
            doc["report"] = str(advise_mod.write_report(out, doc, scenes[0]["slug"]))
            cache.atomic_write_json(out / "advice.json", doc)
    if args.json:
        print(json.dumps(doc, indent=1, ensure_ascii=False))
    else:
        print("\n".join(advise_mod.console_lines(doc)))
    return 0
