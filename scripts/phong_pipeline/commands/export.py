"""`phong-approx export`: the methods as GLSL, HLSL, C, CUDA or MaterialX, to stdout or ``DIR/phong_approx.<ext>``."""

from __future__ import annotations

import sys
from pathlib import Path

from phong_approx.core import models

from ..cli import CommaList, UsageError
from ..shader_export import LANGS, export, file_name


def add_arguments(p):
    p.add_argument("--lang", required=True, choices=LANGS, help="the language of the file")
    p.add_argument("--methods", action=CommaList, default=["all"], metavar="ID",
                   help=f"methods, spaces or commas (default: all): {', '.join(models.METHODS)}")
    p.add_argument("--out", metavar="DIR", help="write DIR/phong_approx.<glsl|hlsl|h|cuh|mtlx> (default: stdout)")


def main(args) -> int:
    bad = [m for m in args.methods if m != "all" and m not in models.METHODS]
    if bad:
        raise UsageError(f"unknown method {bad[0]!r} for --methods; known: {', '.join(models.METHODS)}")
    text = export(args.lang, args.methods)
    if args.out is None:
        sys.stdout.write(text)
        return 0
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {args.out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        path = out / file_name(args.lang)
        path.write_text(text)
    except OSError as e:
        raise UsageError(f"--out {args.out}: cannot write ({e.strerror})") from None
    print(f"wrote {path}")
    return 0
