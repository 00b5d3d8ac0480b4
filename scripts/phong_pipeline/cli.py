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

from phong_approx.core import child_proc

from . import about

# name -> module; the order is the order of `--help`
COMMANDS = {
    "eval": "phong_pipeline.commands.eval",
    "models": "phong_pipeline.commands.models",
    "fit": "phong_pipeline.commands.fit",
    "scenes": "phong_pipeline.commands.scenes",
    "run": "phong_pipeline.commands.run",
    "bench": "phong_pipeline.bench.pipeline",
    "export": "phong_pipeline.commands.export",
    "cost": "phong_pipeline.bench.cost",
    "choose": "phong_pipeline.commands.choose",
    "explain": "phong_pipeline.commands.explain",
    "advise": "phong_pipeline.commands.advise",
}

# one-line help, kept here so that `--help` imports nothing heavy
HELPS = {
    "eval": "evaluate one method at given cosines, print JSON",
    "models": "every method's error and cost, then the paper's claims recomputed",
    "fit": "fit piecewise quadratics in x (the refits) minimax under constraints",
    "scenes": "list the built-in scenes",
    "run": "render scenes in Blender and POV-Ray, compare, write results and report",
    "bench": "benchmark the pipeline: render time, overhead, unchanged re-run",
    "export": "the methods as GLSL, HLSL, C, CUDA or MaterialX, generated from their definitions",
    "cost": "benchmark every method against exact: GLSL on the GL device, C, SPIR-V, Cycles, NVIDIA SASS",
    "choose": "the cheapest method on a target (sm_XX, llvmpipe, c) within a max abs error",
    "explain": "where a finished run's differences are: by object and material, with known causes",
    "advise": "the cheapest method for each material of a .blend within a max error, and what it saves",
}


class UsageError(Exception):
    """Bad input from the user: printed as `phong-approx CMD: error: ...`, exit status 2."""


class CommaList(argparse.Action):
    """A list option (``nargs="+"``) whose items may also be comma-separated: ``--methods exact,refit-3
    schlick`` is ``["exact", "refit-3", "schlick"]``. Given twice, the last one wins (as ``store``)."""

    def __init__(self, option_strings, dest, nargs="+", **kw):
        super().__init__(option_strings, dest, nargs=nargs, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        items = split_list(values)
        if not items:
            parser.error(f"argument {option_string}: expected at least one name")
        setattr(namespace, self.dest, items)


def split_list(values) -> list[str]:
    """``["a,b", "c", ","]`` → ``["a", "b", "c"]``: commas and separate words alike, empty items dropped."""
    return [v.strip() for value in values for v in value.split(",") if v.strip()]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="phong-approx", description="Phong Approx: cheap Phong highlights, measured.")
    p.add_argument("--version", action="version", version=f"phong-approx {about.version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        sub.add_parser(name, help=HELPS[name], add_help=False)
    return p


def main(argv=None) -> int:
    # before any child starts (Dask's workers, multiprocessing's resource tracker and pools): none
    # of them puts the folder the user runs us in on sys.path (child_proc.guard_imports)
    child_proc.guard_imports()
    argv = list(sys.argv[1:] if argv is None else argv)
    top = build_parser()
    if not argv or argv[0] in ("-h", "--help", "--version") or argv[0] not in COMMANDS:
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
    # `python -m phong_pipeline.cli`: this file runs as `__main__`, a second copy of the module whose
    # UsageError is not the one the commands raise (they import `phong_pipeline.cli`); run that one's main
    from phong_pipeline import cli

    sys.exit(cli.main())
