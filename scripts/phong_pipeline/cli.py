"""`phong-approx`: one entry point, one module per sub-command.

Each sub-command module defines ``add_arguments(parser)`` and ``main(args) -> int`` (its one-line
help is in ``HELPS`` here); it is imported only when chosen, so `eval` never loads bpy.
Exit status: 0 success, 1 a check failed (threshold, baseline), 2 usage or input error.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# name -> module; the order is the order of `--help`
COMMANDS = {
    "eval": "phong_pipeline.commands.eval",
    "models": "phong_pipeline.commands.models",
    "fit": "phong_pipeline.study.fit",
    "scenes": "phong_pipeline.workers.scenes",
    "run": "phong_pipeline.commands.run",
    "bench": "phong_pipeline.bench.pipeline",
    "export": "phong_pipeline.commands.export",
    "cost": "phong_pipeline.bench.cost",
}

# one-line help, kept here so that `--help` imports nothing heavy
HELPS = {
    "eval": "evaluate one method at given cosines, print JSON",
    "models": "the paper's claims recomputed, and every method's error and cost",
    "fit": "fit piecewise quadratics in x (the refits) minimax under constraints",
    "scenes": "list the built-in scenes",
    "run": "render scenes in Blender and POV-Ray, compare, write results and report",
    "bench": "benchmark the pipeline: render time, overhead, unchanged re-run",
    "export": "the methods as GLSL, HLSL, C or MaterialX, generated from their definitions",
    "cost": "benchmark every method against exact: GLSL on the GL device, C, SPIR-V, Cycles",
}


class UsageError(Exception):
    """Bad input from the user: printed as `phong-approx CMD: error: ...`, exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="phong-approx", description="Phong Approx: cheap Phong highlights, measured.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        sub.add_parser(name, help=HELPS[name], add_help=False)
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    top = build_parser()
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        top.parse_args(argv)  # prints help or the usage error (exit 2)
        return 2
    name = argv[0]
    module = importlib.import_module(COMMANDS[name])
    p = argparse.ArgumentParser(prog=f"phong-approx {name}", description=HELPS[name])
    module.add_arguments(p)
    args = p.parse_args(argv[1:])
    try:
        return int(module.main(args) or 0)
    except UsageError as e:
        print(f"phong-approx {name}: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like: not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
