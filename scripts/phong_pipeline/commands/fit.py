"""`phong-approx fit`: the minimax refits of 2^x (:mod:`..study.fit`) or a polynomial to a power
(:mod:`..study.fit_power`, ``--power``), as a table or JSON."""

from __future__ import annotations

import json
import math

from ..cli import UsageError
from ..study import fit, fit_power


def add_arguments(p):
    p.add_argument("--segments", type=int, metavar="K",
                   help=f"number of polynomial pieces (1..{fit.MAX_SEGMENTS}); this or --power")
    p.add_argument("--power", type=int, metavar="M",
                   help="fit 2^x ≈ p(x)^M instead (M a power of two, 2..16), as cubic-pow4 (M = 4, --degree 3) "
                   "and cubic-pow8 (M = 8)")
    p.add_argument("--degree", type=int, metavar="D",
                   help="degree of each piece: 2 (quadratics, the shipped refits; default) or 1; "
                   "with --power, of p: 2..5 (default 3)")
    p.add_argument("--cutoff", type=float, metavar="X",
                   help="fix the cut-off x (< 0) instead of optimising it")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def main(args) -> int:
    if args.power is not None:
        return _main_power(args)
    if args.segments is None:
        raise UsageError("give --segments K (piecewise quadratics) or --power M (a polynomial to the M-th)")
    if args.degree is None:
        args.degree = 2
    if not 1 <= args.segments <= fit.MAX_SEGMENTS:
        raise UsageError(f"--segments must be between 1 and {fit.MAX_SEGMENTS}, got {args.segments}")
    if args.degree not in fit.SUPPORTED_DEGREES:
        raise UsageError(f"--degree {args.degree} is not supported: use 2 (quadratics, as the refits and "
                         "the node programs) or 1 (monotonicity is only enforced exactly up to degree 2)")
    if args.cutoff is not None and not (math.isfinite(args.cutoff) and -60.0 <= args.cutoff <= -0.1):
        raise UsageError(f"--cutoff must be a number in [-60, -0.1] (x = n·log2 cos γ ≤ 0), got {args.cutoff:g}")
    res = fit.fit(args.segments, args.degree, args.cutoff)
    paper = fit.paper_construction()
    if args.json:
        print(json.dumps({"fit": res.to_json(), "paper_chebyshev": paper}, indent=2))
        return 0
    _print_human(res, paper)
    return 0


def _main_power(args) -> int:
    if args.segments is not None or args.cutoff is not None:
        raise UsageError("--power fits one polynomial with its own cut-off: --segments and --cutoff do not apply")
    if args.power not in (2, 4, 8, 16):
        raise UsageError(f"--power must be 2, 4, 8 or 16 (squarings), got {args.power}")
    degree = 3 if args.degree is None else args.degree
    if not 2 <= degree <= 5:
        raise UsageError(f"--degree with --power must be between 2 and 5, got {degree}")
    res = fit_power.fit(args.power, degree)
    if args.json:
        print(json.dumps({"fit_power": res}, indent=2))
        return 0
    ch = res["check"]
    print(f"Minimax fit of 2^x ≈ clamp(p(x + X), 0, 1)^{res['power']}, p of degree {res['degree']} in d = x + X, "
          f"no constant term: cut-off X = {res['cutoff']:g}\ncoefficients of d, d², …: "
          f"{', '.join(repr(c) for c in res['coeffs'])}\n"
          f"max |error| over all x ≤ 0: {ch['max_abs_error']:.6g} at x = {ch['argmax_x']:.4f} "
          f"(LP grid: {res['lp_error']:.6g}); p at x = 0: {ch['value_at_0']!r}; at the cut-off: "
          f"{ch['value_at_cutoff']:g}; least slope {ch['min_slope']:.3g}; sign changes below the cut-off: "
          f"{ch['sign_change_below_cutoff'] or 'none'}")
    name = f"cubic-pow{res['power']}" if res["degree"] == 3 else f"degree-{res['degree']}-pow{res['power']}"
    print(f"models.POW_POLYS[{name!r}] (the d-form coefficients; its program may run Horner in x):\n"
          + repr({k: res[k] for k in ("power", "degree", "cutoff", "coeffs")}))
    return 0


def _print_human(res: fit.FitResult, paper: list[dict]) -> None:
    from rich.console import Console
    from rich.table import Table

    con = Console()
    t = Table(title=f"Minimax fit of 2^x: {res.segments} piece(s) of degree {res.degree}, "
              f"cut-off x = {res.cutoff:g}")
    t.add_column("piece")
    t.add_column("x from")
    t.add_column("x to")
    for j in range(res.degree + 1):
        t.add_column(f"c{j}", justify="right")
    for i, (lo, hi, c) in enumerate(res.pieces):
        t.add_row(str(i), f"{lo:g}", f"{hi:g}", *(f"{v:.10g}" for v in c))
    con.print(t)
    ch = res.check
    con.print(f"max |error| over all x ≤ 0: {ch['max_abs_error']:.6g} at x = {ch['argmax_x']:.4f} "
              f"(LP grid: {res.lp_error:.6g}); value at 0: {ch['value_at_0']!r}; at cut-off: "
              f"{ch['value_at_cutoff']:.2e}; largest jump at a knot: {ch['max_jump']:.2e}; "
              f"smallest end slope: {ch['min_end_slope']:.3g}", highlight=False)
    if res.degree == 2:
        print("models.REFIT_PIECES entry:\n" + res.python_literal(), flush=True)  # plain: copy-pasteable
    t2 = Table(title="The paper's Chebyshev construction (K = 3) beside its printed f1, f2")
    for col in ("", "interval", "c0", "c1", "c2", "max |error| on interval"):
        t2.add_column(col)
    for r in paper:
        for label, key, ekey in (("printed", "printed", "printed_max_abs_error"),
                                 ("Chebyshev", "chebyshev", "chebyshev_max_abs_error")):
            c = r[key]
            t2.add_row(f"{r['name']} {label}", f"[{r['interval'][0]:g}, {r['interval'][1]:g}]",
                       *(f"{v:.4f}" for v in c), f"{r[ekey]:.4g}")
    con.print(t2)
