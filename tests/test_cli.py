"""First contact with the CLI: --version, comma lists everywhere, `models` readable when piped."""

from __future__ import annotations

import argparse
import io
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest
from phong_approx.core import models
from phong_pipeline import about
from phong_pipeline.bench import cost
from phong_pipeline.bench import pipeline as bench
from phong_pipeline.cli import UsageError
from phong_pipeline.client import config
from phong_pipeline.commands import export as export_cmd
from phong_pipeline.commands import models as cmd_models
from phong_pipeline.study import analysis

ROOT = Path(__file__).resolve().parents[1]
EXE = ROOT / ".venv" / "bin" / "phong-approx"
VERSION = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]


def cli(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([str(EXE), *args], capture_output=True, text=True, cwd=ROOT, **kw)


# --- versions ----------------------------------------------------------------------------------

def test_version():
    p = cli("--version")
    assert p.returncode == 0 and p.stdout == f"phong-approx {VERSION}\n"
    # one version for the tool and the extension
    assert tomllib.loads((ROOT / "blender_manifest.toml").read_text())["version"] == VERSION
    p = cli()  # the positive control: no command is still a usage error
    assert p.returncode == 2 and "COMMAND" in p.stderr


def git(cwd, *args) -> str:
    return subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True, check=True).stdout.strip()


def test_commit_of_a_checkout():
    src = about.source()
    assert src["version"] == VERSION
    assert src["commit"] == git(ROOT, "rev-parse", "HEAD")
    assert src["dirty"] == bool(git(ROOT, "status", "--porcelain", "--untracked-files=no"))


def test_commit_only_where_the_file_is_tracked(tmp_path):
    """An untracked copy inside some repository (a venv in a work tree) is not that repository's commit."""
    repo = tmp_path / "repo"
    pkg = repo / "lib" / "phong_pipeline"
    pkg.mkdir(parents=True)
    shutil.copy2(Path(about.__file__), pkg / "about.py")
    git(tmp_path, "init", "-q", str(repo))
    (repo / "other.txt").write_text("x")
    git(repo, "add", "other.txt")
    git(repo, "-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "one")
    probe = f"import sys; sys.path.insert(0, {str(pkg.parent)!r}); from phong_pipeline import about; print(about.source())"
    run = [str(ROOT / ".venv" / "bin" / "python"), "-c", probe]
    assert "'commit': None" in subprocess.run(run, capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    git(repo, "add", "lib/phong_pipeline/about.py")  # the positive control: tracked, it is that commit
    git(repo, "-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "two")
    out = subprocess.run(run, capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    assert f"'commit': '{git(repo, 'rev-parse', 'HEAD')}'" in out and "'dirty': False" in out


# --- python -m --------------------------------------------------------------------------------

PY = ROOT / ".venv" / "bin" / "python"
BAD_CHOOSE = ["choose", "--max-error", "-1", "--target", "c"]


@pytest.mark.parametrize("module", ["phong_pipeline", "phong_pipeline.cli"])
def test_python_m_reports_a_usage_error_as_a_message(tmp_path, module):
    p = subprocess.run([str(PY), "-m", module, *BAD_CHOOSE], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2 and p.stdout == "", p.stderr
    assert p.stderr == "phong-approx choose: error: --max-error must be a number ≥ 0, got -1.0\n"
    p = subprocess.run([str(PY), "-m", module, "--version"], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0 and p.stdout == f"phong-approx {VERSION}\n"


def test_a_second_copy_of_the_cli_lets_the_usage_error_escape(tmp_path):
    """The positive control: what `python -m phong_pipeline.cli` did before, the module run a second time
    under another name and its main called, lets the commands' UsageError out as a traceback."""
    code = ("import runpy, sys; ns = runpy.run_module('phong_pipeline.cli', run_name='a_copy'); "
            f"sys.exit(ns['main']({BAD_CHOOSE!r}))")
    p = subprocess.run([str(PY), "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 1 and "Traceback" in p.stderr and "phong_pipeline.cli.UsageError" in p.stderr


# --- comma lists -------------------------------------------------------------------------------

def parse(module, argv):
    p = argparse.ArgumentParser()
    module.add_arguments(p)
    return p.parse_args(argv)


@pytest.mark.parametrize("argv", [["exact,refit-3", "schlick"], ["exact", "refit-3,schlick"],
                                  ["exact,", ",refit-3,,schlick"], ["exact", "refit-3", "schlick"]])
def test_run_takes_commas_and_spaces(tmp_path, argv):
    args = parse(config, ["--methods", *argv, "--scenes", "spheres,torus", "--out", str(tmp_path)])
    cfg = config.from_args(args)
    assert cfg.methods == ("exact", "refit-3", "schlick")
    assert cfg.scenes == ("spheres", "torus")


@pytest.mark.blender
@pytest.mark.povray
@pytest.mark.cluster
def test_an_unknown_name_in_a_list_is_named(tmp_path):
    args = parse(config, ["--methods", "exact,refit-9", "--out", str(tmp_path)])
    with pytest.raises(UsageError, match="unknown method 'refit-9' for --methods"):
        config.from_args(args)
    p = cli("run", "--methods", ",", "--out", str(tmp_path))
    assert p.returncode == 2 and "expected at least one name" in p.stderr


def test_cost_bench_export_take_commas():
    assert [m.id for m in cost.chosen_methods(parse(cost, ["--methods", "schlick,refit-3"]).methods)] == [
        "exact", "schlick", "refit-3"]
    b = parse(bench, ["--scenes", "spheres,torus", "--methods", "exact,lyon", "--hires-scenes", "torus,spheres",
                      "--hires-methods", "exact,schlick"])
    assert (b.scenes, b.methods, b.hires_scenes, b.hires_methods) == (
        ["spheres", "torus"], ["exact", "lyon"], ["torus", "spheres"], ["exact", "schlick"])
    assert parse(export_cmd, ["--lang", "c", "--methods", "exact,refit-3"]).methods == ["exact", "refit-3"]
    p = cli("export", "--lang", "c", "--methods", "exact,refit-3")
    assert p.returncode == 0
    assert "phong_approx_exact(" in p.stdout and "phong_approx_refit_3(" in p.stdout
    assert "phong_approx_schlick(" not in p.stdout


# --- models ------------------------------------------------------------------------------------

def test_models_piped_is_plain_table_first_never_cut():
    p = cli("models")  # stdout is a pipe here
    assert p.returncode == 0, p.stderr
    out = p.stdout
    lines = out.splitlines()
    assert lines[0] == cmd_models.METHODS_TITLE
    assert lines[1].split() == ["method", "max", "|error|", "rel.", "(epicentre)", "operations", "div", "angle"]
    # the method table, then the claims, then the notes
    first_method = next(i for i, ln in enumerate(lines) if ln.startswith("refit-3 "))
    claims_at = lines.index(cmd_models.CLAIMS_TITLE)
    claims = analysis.claims()
    first_note = lines.index(f"1. {claims[0]['id']}: {claims[0]['note']}")
    assert first_method < claims_at < first_note
    # nothing cut, wrapped or styled: every id and every note whole, no ellipsis, no escape codes
    assert "…" not in out and "\x1b" not in out and "┃" not in out
    for i, c in enumerate(claims, 1):
        assert f"{i}. {c['id']}: {c['note']}" in lines
        assert any(ln.split()[:2] == [str(i), c["id"]] for ln in lines[claims_at:first_note])
    for m in models.METHODS:
        assert any(ln.split()[:1] == [m] for ln in lines[:claims_at])


def test_rich_at_80_columns_cuts_the_claims():
    """The positive control: the old printout (rich's table on a non-terminal, 80 columns) cut cells."""
    from rich.console import Console
    from rich.table import Table

    buf = io.StringIO()
    t = Table()
    for c in cmd_models.CLAIM_COLUMNS:
        t.add_column(c, no_wrap=c in ("claim", "holds"))
    for row in cmd_models.claim_rows({"claims": analysis.claims()}):
        t.add_row(*row)
    Console(file=buf, width=80).print(t)
    assert "…" in buf.getvalue()


def test_models_json_unchanged():
    import json

    p = cli("models", "--json")
    assert p.returncode == 0
    data = json.loads(p.stdout)
    assert [m["id"] for m in data["methods"]] == list(models.METHODS) and len(data["claims"]) == 23
