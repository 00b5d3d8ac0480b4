"""`phong-approx choose`: the cheapest method on a target whose max abs error is within a budget.

The error is each method's max abs error over all n ∈ [1, 1000] and cos γ (the models core,
``analysis``). The cost is the target's own figure from the project's cost table:

* ``sm_XX``: the modelled cycles per warp of the method's SASS (``cost --gpu-isa``, compiled now for
  that target, or read from ``--cost FILE``'s ``gpu_isa`` figures when one is given; ``--mode
  fast_math`` or ``ieee``);
* ``llvmpipe``: GLSL ns per evaluation on Mesa's llvmpipe, and ``c``: C ns per evaluation at -O2, both
  from a ``phong-approx cost`` result (``--cost FILE``, default the measured table shipped with the package,
  ``phong_approx/core/data/cost.json``, which the extension reads too).

The choice is ``advice.cheapest``: ties in cost go to the more accurate method. ``--max-error 0`` gives
exact (the only method with error 0).
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

from phong_approx.core import advice, models

from ..cli import UsageError

# package data (pyproject.toml), so the default works from an installed wheel as from the source tree
DEFAULT_COST = advice.COST_TABLE


def add_arguments(p):
    p.add_argument("--max-error", required=True, type=float, metavar="E",
                   help="the largest max abs error allowed (0 gives exact)")
    p.add_argument("--target", required=True, metavar="T",
                   help="sm_XX (an NVIDIA GPU target nvcc compiles for, e.g. sm_90), llvmpipe or c")
    p.add_argument("--mode", choices=("fast_math", "ieee"), default="fast_math",
                   help="maths mode for an sm_XX target (default fast_math, as shader compilers treat pow)")
    p.add_argument("--cost", metavar="FILE", help="a `phong-approx cost` result to read the costs from (default: for "
                   f"llvmpipe and c {DEFAULT_COST}; for sm_XX the SASS compiled now)")
    p.add_argument("--json", action="store_true", help="print JSON")


def costs(target: str, mode: str, cost_file: str | None) -> tuple[dict[str, float], str, str]:
    """({method id: cost}, unit, source) on ``target``."""
    if re.fullmatch(r"sm_\d+", target) and not cost_file:
        from ..bench import cost_gpu_isa
        from ..shader_export import cuda_tools, tools

        try:
            have = cuda_tools.nvcc_archs()
            if target not in have:
                raise UsageError(f"--target {target}: this nvcc does not compile for it; it has {', '.join(have)}")
            isa = cost_gpu_isa.measure(list(models.METHODS.values()), [target], [mode])
        except tools.ToolError as e:
            raise UsageError(f"--target {target}: {e}") from None
        return ({m: a[target][mode]["cycles"] for m, a in isa["methods"].items()},
                advice.GPU_UNIT, f"cost --gpu-isa, {isa['nvcc']}, {mode}")
    if target not in advice.FILE_TARGETS and not re.fullmatch(r"sm_\d+", target):
        raise UsageError(f"--target {target!r}: use sm_XX (e.g. sm_90), llvmpipe or c")
    path = Path(cost_file) if cost_file else DEFAULT_COST
    try:
        table = advice.load_table(path)
        out, unit = advice.table_costs(table, target, mode)
    except advice.AdviceError as e:
        raise UsageError(f"--cost {str(e) if str(e).startswith(str(path)) else f'{path}: {e}'}") from None
    source = {"llvmpipe": f"{path.name} ({table.get('device')})", "c": path.name}.get(target, f"{path.name}, {mode}")
    return out, unit, source


def choose(max_error: float, target: str, mode: str = "fast_math", cost_file: str | None = None) -> dict:
    from ..shader_export import common

    cost, unit, source = costs(target, mode, cost_file)
    errors = common.max_errors(list(models.METHODS.values()))
    best = advice.cheapest(errors, cost, max_error)  # exact (error 0) is always within the budget
    return {"method": best, "max_abs_error": errors[best], "cost": cost[best],
            "ratio_to_exact": cost[best] / cost["exact"], "target": target, "unit": unit, "source": source,
            **({"mode": mode} if target.startswith("sm_") else {}),
            "not_in_table": [m for m in models.METHODS if m not in cost]}


def main(args) -> int:
    if not (math.isfinite(args.max_error) and args.max_error >= 0):
        raise UsageError(f"--max-error must be a number ≥ 0, got {args.max_error}")
    res = choose(args.max_error, args.target, args.mode, args.cost)
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    print(f"{res['method']}: max abs error {res['max_abs_error']:.4g}, {res['cost']:.4g} {res['unit']} "
          f"({res['ratio_to_exact']:.2f}× exact) on {res['target']} [{res['source']}]")
    if res["not_in_table"]:
        print(f"not in the cost table (not considered): {', '.join(res['not_in_table'])}", file=sys.stderr)
    return 0
