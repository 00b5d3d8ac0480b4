"""`phong-approx cost`: what each method costs on this machine, side by side with `exact` (a benchmark).

Four figures per method, all from the one definition in ``addon/core/models.py`` (every kernel is
built from the exports, see ``cost_kernels`` and ``shader_export.gl``):

* ``glsl_ns``: ns per evaluation of the exported GLSL function on the GL device at hand (headless
  EGL: Mesa's llvmpipe without a GPU), median of the repeats, each over ≥ ``--evaluations`` points;
* ``c_ns``: ns per evaluation of the exported C function at ``-O2`` in an auto-vectorisable loop;
* ``spirv_ops`` / ``spirv_transcendental``: SPIR-V instructions after ``spirv-opt -O``;
* ``cycles_s``: the render time the method's node group adds in Cycles: CPU seconds of the
  render (the least over the repeats: the run least disturbed by other work on the machine) less
  those of the same scene with a one-node group, on a plane of ``--cycles-size``² pixels with
  ``--cycles-lights`` evaluations per pixel, 1 sample; ``cycles_extra_s`` is that minus exact's.

* ``gpu_isa``: NVIDIA SASS per target and maths mode (instructions, MUFU, … and a throughput-model
  ``cycles``), from nvcc without a GPU (``cost_gpu_isa``); ``--gpu-isa`` gives these alone, fast;
* ``gpu_timing``: ns per evaluation on a CUDA device when there is one (``cost_gpu_timing``), else
  ``null`` and ``gpu_timing_reason``.

``ratio_to_exact`` divides each by exact's figure from the same run. The exports keep Cycles' safe
semantics (guards on log2, div, sqrt, acos and pow), and so do these figures; ``unguarded`` gives
the same GLSL/C/SPIR-V figures with the bare built-ins, for reading how much the guards cost.
The error axis of the chart is each method's max abs error from the models core (``analysis``).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from phong_approx.core import models

from ..cli import CommaList, UsageError
from ..shader_export import common, glsl, tools
from . import cost_gpu_isa, cost_gpu_timing, cost_kernels

FIGURES = ("glsl_ns", "c_ns", "spirv_ops", "cycles_s")


def add_arguments(p):
    p.add_argument("--methods", action=CommaList, default=["all"], metavar="ID",
                   help=f"methods, spaces or commas (default: all; exact is always measured): {', '.join(models.METHODS)}")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--gpu-isa", action="store_true",
                   help="only the cost in NVIDIA's instruction set (SASS) for every GPU target and maths mode: "
                   "counts and modelled cycles, no timing runs, no GPU needed")
    p.add_argument("--out", metavar="DIR", help="write DIR/cost.json and the cost-versus-error chart DIR/cost_error.png "
                   "(with --gpu-isa: DIR/gpu_isa.json)")
    p.add_argument("--evaluations", type=int, default=1 << 22, metavar="N",
                   help="GLSL and C evaluations per repeat (default 4194304)")
    p.add_argument("--repeats", type=int, default=7, metavar="R", help="GLSL and C repeats, median taken (default 7)")
    p.add_argument("--cycles-size", type=int, default=1024, metavar="PX", help="Cycles render size (default 1024)")
    p.add_argument("--cycles-lights", type=int, default=8, metavar="L",
                   help="group evaluations per pixel in Cycles (default 8)")
    p.add_argument("--cycles-repeats", type=int, default=3, metavar="R",
                   help="Cycles repeats, least CPU time taken (default 3)")


def chosen_methods(ids) -> list[models.Method]:
    if "all" in ids:
        ids = list(models.METHODS)
    bad = [m for m in ids if m not in models.METHODS]
    if bad:
        raise UsageError(f"unknown method {bad[0]!r} for --methods; known: {', '.join(models.METHODS)}")
    ids = ["exact"] + [m for m in dict.fromkeys(ids) if m != "exact"]
    return [models.get(m) for m in ids]


def _check_args(args) -> None:
    for name in ("evaluations", "repeats", "cycles_size", "cycles_lights", "cycles_repeats"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be ≥ 1, got {getattr(args, name)}")
    if args.out is not None and Path(args.out).exists() and not Path(args.out).is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")


def glsl_times(methods, evaluations: int, repeats: int, safe: bool = True) -> tuple[str, dict, list]:
    """(GL renderer, {id: [ns, ...]}, harness ns) with the repeats round-robin over the methods."""
    from ..shader_export import gl

    ctx = gl.context()
    try:
        src = glsl.export(methods, dict.fromkeys((m.id for m in methods), None), safe)
        src += "float phong_approx_harness(float cos_gamma, float n) { return cos_gamma + n; }\n"
        kernels = {m.id: gl.TimedKernel(ctx, src, common.function_name(m.id), evaluations) for m in methods}
        kernels["harness"] = gl.TimedKernel(ctx, src, "phong_approx_harness", evaluations)
        times = {k: [] for k in kernels}
        for _ in range(repeats):
            for k, kern in kernels.items():
                times[k].append(kern.run())
        for kern in kernels.values():
            kern.check()
            kern.release()
        return gl.renderer(ctx), {m.id: times[m.id] for m in methods}, times["harness"]
    finally:
        ctx.release()


def cycles_times(methods, size: int, lights: int, repeats: int) -> dict:
    """Run ``cost_cycles`` in a child Python (bpy is imported there only); its JSON."""
    from phong_approx.core import child_proc

    cmd = [sys.executable, child_proc.SAFE_PATH_FLAG, "-m", "phong_pipeline.bench.cost_cycles", "--methods",
           *[m.id for m in methods], "--size", str(size), "--lights", str(lights), "--repeats", str(repeats)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=3600,
                       env=child_proc.python_env({**os.environ, "PYTHONNOUSERSITE": "1"}))
    line = next((s for s in p.stdout.splitlines() if s.startswith("COST_CYCLES_JSON ")), None)
    if p.returncode != 0 or line is None:
        raise tools.ToolError(f"the Cycles measurement (bpy child) exited {p.returncode}:\n"
                              f"{(p.stdout + p.stderr).strip()[-3000:]}")
    return json.loads(line.split(" ", 1)[1])


def _ratio(v, ref):
    """v / ref; None when exact's own figure is not positive (a net Cycles time lost in noise)."""
    return None if v is None or ref is None or ref <= 0 else v / ref


def gpu(methods, rows: list[dict], repeats: int, timing: bool = True) -> dict:
    """Adds ``ours`` and ``gpu_isa`` (with ``ratio_to_exact`` of the cycles) to each row (in
    ``methods``' order, exact first); the result's ``gpu_isa``, ``gpu_timing`` and ``gpu_timing_reason``."""
    isa = cost_gpu_isa.measure(methods)
    for m, r in zip(methods, rows, strict=True):
        r["ours"] = m.ours
        r["gpu_isa"] = isa["methods"][m.id]
        for arch, modes in r["gpu_isa"].items():
            for mode, row in modes.items():
                row["ratio_to_exact"] = row["cycles"] / isa["methods"]["exact"][arch][mode]["cycles"]
    info = {k: v for k, v in isa.items() if k != "methods"}
    info["model"] = "cycles per warp on one SM sub-partition: max(issue slots, each pipe's load) (cost_gpu_isa)"
    out = {"gpu_isa": info, "gpu_timing": None, "gpu_timing_reason": "--gpu-isa runs no timing (plain `cost` does)"}
    if timing:
        runs, reason = {}, None
        for mode in cost_gpu_isa.MODES:
            res, reason = cost_gpu_timing.measure(methods, mode, repeats)
            if res is None:
                break
            runs[mode] = res
        out["gpu_timing"], out["gpu_timing_reason"] = (runs, None) if reason is None else (None, reason)
    return out


def measure_gpu_isa(args) -> dict:
    methods = chosen_methods(args.methods)
    errors = common.max_errors(methods)
    rows = [{"id": m.id, "title": m.title, "max_abs_error": errors[m.id]} for m in methods]
    return {**gpu(methods, rows, args.repeats, timing=False), "methods": rows}


def measure(args) -> dict:
    methods = chosen_methods(args.methods)
    errors = common.max_errors(methods)
    renderer, g, harness = glsl_times(methods, args.evaluations, args.repeats)
    _, g_plain, _ = glsl_times(methods, args.evaluations, args.repeats, safe=False)
    c = cost_kernels.c_times(methods, args.evaluations, args.repeats)
    c_plain = cost_kernels.c_times(methods, args.evaluations, args.repeats, safe=False)
    spv = cost_kernels.spirv_counts(methods)
    spv_plain = cost_kernels.spirv_counts(methods, safe=False)
    cy = cycles_times(methods, args.cycles_size, args.cycles_lights, args.cycles_repeats)
    med = statistics.median
    base_cy = min(cy["cpu"]["baseline"])
    rows = []
    for m in methods:
        total = min(cy["cpu"][m.id])
        rows.append({
            "id": m.id, "title": m.title, "max_abs_error": errors[m.id],
            "glsl_ns": med(g[m.id]), "c_ns": med(c[m.id]),
            "spirv_ops": spv[m.id]["total"], "spirv_transcendental": spv[m.id]["transcendental"],
            "spirv_division": spv[m.id]["division"],
            "cycles_s": total - base_cy, "cycles_render_cpu_s": total,
            "unguarded": {"glsl_ns": med(g_plain[m.id]), "c_ns": med(c_plain[m.id]),
                          "spirv_ops": spv_plain[m.id]["total"]},
            "repeats": {"glsl_ns": g[m.id], "c_ns": c[m.id], "cycles_cpu_s": cy["cpu"][m.id],
                        "cycles_wall_s": cy["wall"][m.id]},
        })
    ex = rows[0]
    for r in rows:
        r["cycles_extra_s"] = r["cycles_s"] - ex["cycles_s"]
        r["ratio_to_exact"] = {k: _ratio(r[k], ex[k]) for k in FIGURES}
        r["unguarded"]["ratio_to_exact"] = {k: _ratio(r["unguarded"][k], ex["unguarded"][k])
                                            for k in ("glsl_ns", "c_ns", "spirv_ops")}
    return {
        **gpu(methods, rows, args.repeats),
        "device": renderer,
        "settings": {"evaluations": args.evaluations, "repeats": args.repeats, "cflags": list(tools.CFLAGS),
                     "cycles_size": args.cycles_size, "cycles_lights": args.cycles_lights,
                     "cycles_repeats": args.cycles_repeats, "blender": cy["blender"], "cpus": os.cpu_count()},
        "glsl_harness_ns": med(harness), "cycles_baseline_cpu_s": base_cy,
        "methods": rows,
    }


def main(args) -> int:
    _check_args(args)
    try:
        result = measure_gpu_isa(args) if args.gpu_isa else measure(args)
    except tools.ToolError as e:
        print(f"phong-approx cost: error: {e}", file=sys.stderr)
        return 1
    except Exception as e:  # the GL context: named in the message
        from ..shader_export.gl import GLError

        if isinstance(e, GLError):
            print(f"phong-approx cost: error: {e}", file=sys.stderr)
            return 1
        raise
    if args.out is not None:
        from ..client import report

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        # --gpu-isa alone is not a full cost result: its own file, so a cost.json (and its chart) stays
        (out / ("gpu_isa.json" if args.gpu_isa else "cost.json")).write_text(json.dumps(result, indent=1) + "\n")
        if not args.gpu_isa:
            report.cost_chart(result, out / "cost_error.png")
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        if not args.gpu_isa:
            _print_human(result)
        print_gpu_isa(result)
    return 0


def print_gpu_isa(res: dict) -> None:
    info = res["gpu_isa"]
    print(f"NVIDIA SASS ({info['nvcc']}): instructions / MUFU / modelled cycles per warp (x exact), "
          "fast_math | ieee")
    print(f"{'method':20} " + " ".join(f"{a:>27}" for a in info["targets"]))
    for r in res["methods"]:
        cells = []
        for a in info["targets"]:
            f, i = r["gpu_isa"][a]["fast_math"], r["gpu_isa"][a]["ieee"]
            cells.append(f"{f['instructions']:3d}/{f['mufu']}/{f['cycles']:3.0f} ({f['ratio_to_exact']:.2f}) | "
                         f"{i['instructions']:3d}")
        print(f"{r['id'] + ('*' if r['ours'] else ''):20} " + " ".join(f"{c:>27}" for c in cells))
    print("* ours. GPU timing: " + ("measured, see --json" if res["gpu_timing"] else f"none ({res['gpu_timing_reason']})"))


def _print_human(res: dict) -> None:
    s = res["settings"]
    print(f"GL device: {res['device']}; C: cc {' '.join(s['cflags'])}; Cycles {s['blender']} CPU, "
          f"{s['cycles_size']}² px, {s['cycles_lights']} evaluations per pixel, 1 sample")
    print(f"{'method':20} {'max err':>9} {'GLSL ns':>8} {'x exact':>7} {'C ns':>7} {'x exact':>7} "
          f"{'SPIR-V':>6} {'transc':>6} {'Cycles s':>9} {'x exact':>7}")
    for r in res["methods"]:
        q = r["ratio_to_exact"]

        def f(v, fmt):
            return "-" if v is None else format(v, fmt)
        print(f"{r['id']:20} {r['max_abs_error']:9.3g} {r['glsl_ns']:8.3f} {f(q['glsl_ns'], '7.2f')} "
              f"{r['c_ns']:7.2f} {f(q['c_ns'], '7.2f')} {r['spirv_ops']:6d} {r['spirv_transcendental']:6d} "
              f"{r['cycles_s']:9.3f} {f(q['cycles_s'], '7.2f')}")
