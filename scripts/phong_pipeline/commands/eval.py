"""`phong-approx eval`: one method at given cosines, as JSON (float64)."""

from __future__ import annotations

import json
import math

from phong_approx.core import models

from ..cli import UsageError


def add_arguments(p):
    p.add_argument("--method", required=True, help=f"method id: {', '.join(models.METHODS)}")
    p.add_argument("--n", required=True, type=float, help="Phong exponent n (> 0)")
    p.add_argument("--cos", required=True, type=float, nargs="+", metavar="C", help="cos γ values in [-1, 1]")


def main(args) -> int:
    if args.method not in models.METHODS:
        raise UsageError(f"unknown method {args.method!r} for --method; known: {', '.join(models.METHODS)}")
    if not (args.n > 0 and math.isfinite(args.n)):
        raise UsageError(f"--n must be a finite number > 0, got {args.n:g}")
    bad = [c for c in args.cos if not (-1.0 <= c <= 1.0)]
    if bad:
        raise UsageError(f"--cos values must lie in [-1, 1]; out of range: {', '.join(f'{c:g}' for c in bad)}")
    values = models.evaluate(args.method, args.cos, args.n)
    print(json.dumps({"method": args.method, "n": args.n, "cos": args.cos, "values": [float(v) for v in values]}))
    return 0
