"""The command-line reference pages of the docs site, generated from the commands' argparse parsers.

Each command's page is made from the same ``add_arguments`` that `phong-approx CMD` parses with, so
the options, their arguments and their help cannot drift from the code. The mkdocs hook
(``scripts/mkdocs_hooks.py``) adds the pages to every build; they are not committed.
``python scripts/gen_cli_docs.py DIR`` writes them into DIR to read them without mkdocs.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from phong_pipeline import cli

WIDTH = 80  # the usage block's width, fixed so that the page does not depend on the terminal
RUN_PAGE = "pipeline/run-options.md"
COMMANDS_PAGE = "commands.md"


def parser(name: str) -> argparse.ArgumentParser:
    """The parser `phong-approx NAME` uses (as ``cli.main`` builds it)."""
    p = argparse.ArgumentParser(prog=f"phong-approx {name}", description=cli.HELPS[name],
                                formatter_class=lambda prog: argparse.HelpFormatter(prog, width=WIDTH))
    importlib.import_module(cli.COMMANDS[name]).add_arguments(p)
    return p


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _help(p: argparse.ArgumentParser, a: argparse.Action) -> str:
    """The option's help as `--help` prints it (``%(default)s`` and the like expanded)."""
    if not a.help:
        return ""
    params = {k: v for k, v in {**vars(a), "prog": p.prog}.items() if v is not argparse.SUPPRESS}
    if params.get("choices") is not None:
        params["choices"] = ", ".join(map(str, params["choices"]))
    return a.help % params


def section(name: str, level: int = 2) -> str:
    """One command: its one-line help, its usage, then a table of its options."""
    p = parser(name)
    rows = []
    for a in p._actions:  # argparse keeps no public list of a parser's actions
        if isinstance(a, argparse._HelpAction) or a.help is argparse.SUPPRESS:
            continue
        names = ", ".join(f"`{o}`" for o in a.option_strings) or f"`{a.dest}`"
        if a.nargs == 0:
            arg = ""
        elif a.choices is not None and not a.metavar:
            arg = " \\| ".join(f"`{c}`" for c in a.choices)
        else:
            arg = f"`{a.metavar or a.dest.upper()}`" + (" …" if a.nargs in ("+", "*") else "")
        rows.append(f"| {names} | {arg} | {_cell(_help(p, a))} |")
    head = "usage: "
    usage = "\n".join(ln.removeprefix(head if i == 0 else " " * len(head))
                      for i, ln in enumerate(p.format_usage().rstrip().split("\n")))
    out = [f"{'#' * level} `phong-approx {name}`", "", cli.HELPS[name] + ".", "", "```text", usage, "```", ""]
    if rows:
        out += ["| option | argument | what |", "|---|---|---|", *rows, ""]
    return "\n".join(out)


def pages() -> dict[str, str]:
    """``{page path under docs/: Markdown}``: `run`'s options, and every command's."""
    note = ("*Generated from the commands' own argparse definitions at every docs build "
            "(`scripts/gen_cli_docs.py`): it is what `--help` prints.*\n")
    run = "\n".join(["# `phong-approx run`: every option", "", note,
                     "What the options do, in context: [Comparing](run.md), [Limits](limits.md), [CI gates](ci-gates.md), "
                     "[Scaling out](scaling-out.md), [Your own files](your-files.md), "
                     "[Big scenes](big-scenes.md), [Security](../security.md).", "",
                     section("run", level=2)])
    every = "\n".join(["# Every command", "", note, *(section(n) for n in cli.COMMANDS)])
    return {RUN_PAGE: run, COMMANDS_PAGE: every}


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1:
        print("usage: gen_cli_docs.py DIR", file=sys.stderr)
        return 2
    for rel, text in pages().items():
        path = Path(args[0]) / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
