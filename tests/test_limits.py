"""The one table of limits (phong_pipeline.limits): `run --help`, the checks of the values, the
messages, RunConfig, the workers' values and the docs page all come from it. Each check has its
control: a table changed in one cell, a value at the bound, a limit the run's options set apart."""

from __future__ import annotations

import argparse
import dataclasses
import re
from pathlib import Path

import pytest
from phong_approx.core import scene_desc
from phong_pipeline import limits
from phong_pipeline.cli import UsageError
from phong_pipeline.client import config, executor, side_files
from phong_pipeline.stages import TaskFailed, extract, worker_limits

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "pipeline" / "limits.md"


def run_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    config.add_arguments(p)
    return p


def page_table(text: str) -> str:
    """The page's table: its lines from the header row to the first line that is not a row."""
    lines = text.split("\n")
    start = lines.index(next(ln for ln in lines if ln.startswith("| option |")))
    end = next(i for i in range(start, len(lines)) if not lines[i].startswith("|"))
    return "\n".join(lines[start:end]) + "\n"


def test_the_docs_page_holds_the_tables_rows():
    table = limits.markdown_table()
    assert page_table(PAGE.read_text()) == table, f"docs/pipeline/limits.md: put `python -m phong_pipeline.limits`:\n{table}"
    rows = table.strip().split("\n")[2:]
    assert [r.split("|")[1].strip(" `") for r in rows] == [lim.option for lim in limits.LIMITS.values()]
    assert "| `--max-triangles` | `max_triangles` | 20,000,000 | triangles | task |" in table  # read by hand
    assert "| `--memory-limit` | `memory_bytes` | 8 GB | GiB (2³⁰ bytes) | worker |" in table
    assert "pipeline/limits.md" in (REPO / "mkdocs.yml").read_text()  # in the site's navigation
    # control: one default changed in the table is a page that no longer matches
    keep = limits.LIMITS["read_timeout"]
    try:
        limits.LIMITS["read_timeout"] = dataclasses.replace(keep, default=301.0)
        assert page_table(PAGE.read_text()) != limits.markdown_table()
    finally:
        limits.LIMITS["read_timeout"] = keep


def test_help_and_defaults_come_from_the_table():
    p = run_parser()
    actions = {a.option_strings[0]: a for a in p._actions if a.option_strings}
    for lim in limits.LIMITS.values():
        a = actions[lim.option]
        assert a.dest == lim.dest and a.help == limits.help_text(lim), lim.option
        assert (a.default is False and a.nargs == 0) if lim.kind == "switch" else a.default == lim.default
        if lim.kind != "switch":
            assert f"(default {lim.shown()})" in a.help
    assert actions["--max-triangles"].help.endswith("(default 20,000,000)")
    assert actions["--timeout"].help.endswith("(default 600 s)")
    # the options users' scripts use keep their names and defaults
    assert {o: actions[o].default for o in ("--timeout", "--memory-limit", "--max-pixels", "--max-blend-size",
                                            "--max-triangles", "--read-timeout")} == {
        "--timeout": 600.0, "--memory-limit": 8.0, "--max-pixels": 1 << 26, "--max-blend-size": 4,
        "--max-triangles": 20_000_000, "--read-timeout": 300.0}
    # no limit-like option of run outside the table (a limit added the old way would be one)
    looks = {o for o in actions if re.fullmatch(r"--(max-.*|.*-limit|.*timeout|allow-.*)", o)}
    assert looks == {lim.option for lim in limits.LIMITS.values()}, looks
    text = p.format_help()
    assert text.index("\nlimits:\n") < text.index("\n  --max-triangles N ") < text.index("\n  --max-blend-size GB ")


def test_the_run_config_holds_every_limit_in_the_codes_units(tmp_path):
    argv = ["--max-triangles", "2e6", "--read-timeout", "30", "--timeout", "45", "--max-pixels", "5000",
            "--memory-limit", "1.5", "--allow-unconfined", "--allow-external-paths", "--max-blend-size", "0.5"]
    args = run_parser().parse_args(["--out", str(tmp_path / "out"), "--scenes", "spheres", *argv])
    cfg = config.from_args(args)
    want = {"max_triangles": 2_000_000, "read_timeout": 30.0, "timeout": 45.0, "max_pixels": 5000,
            "memory_bytes": 3 << 29, "allow_unconfined": True, "allow_external_paths": True,
            "max_blend_bytes": 1 << 29}
    assert limits.parse(args) == want
    assert cfg.budget == {k: want[k] for k in ("max_triangles", "read_timeout", "timeout", "max_pixels")}
    assert isinstance(cfg.budget["max_triangles"], int)
    for k in ("timeout", "max_pixels", "memory_bytes", "allow_unconfined", "allow_external_paths", "max_blend_bytes"):
        assert getattr(cfg, k) == want[k], k
    # every limit reaches the code: in the tasks' budget, or a field of its own
    fields = {f.name for f in dataclasses.fields(config.RunConfig)}
    assert all(lim.key in cfg.budget or lim.key in fields for lim in limits.LIMITS.values())
    # the workers get the worker-scope ones (the executor's plugin sets them), from the same table
    plugin = executor.Limits(**{lim.key: getattr(cfg, lim.key) for lim in limits.of_scope(limits.WORKER)})
    assert plugin.values == {"memory_bytes": 3 << 29, "allow_unconfined": True, "allow_external_paths": True}
    assert set(worker_limits.LIMITS) == set(plugin.values)
    # control: the defaults, without an option given
    plain = config.from_args(run_parser().parse_args(["--out", str(tmp_path / "o2"), "--scenes", "spheres"]))
    assert plain.budget == limits.defaults(limits.TASK) and plain.memory_bytes == 8 << 30
    assert (plain.max_blend_bytes, side_files.DEFAULT_LIMIT, side_files.OPTION) == (4 << 30, 4 << 30, "--max-blend-size")


@pytest.mark.parametrize("option, bad, good, says", [
    ("--max-triangles", "0", "1", "whole number > 0"), ("--max-triangles", "2.5", "3", "whole number > 0"),
    ("--read-timeout", "-1", "0.5", "number of seconds > 0"), ("--read-timeout", "nan", "1", "> 0"),
    ("--timeout", "0", "1e-3", "number of seconds > 0"), ("--timeout", "inf", "86400", "> 0"),
    ("--max-pixels", "0", "1", "whole number ≥ 1 and ≤ 268,435,456"),
    ("--max-pixels", str(16384 * 16384 + 1), str(16384 * 16384), "≤ 268,435,456"),
    ("--memory-limit", "0.2", "0.25", "number of GB ≥ 0.25"), ("--memory-limit", "nan", "64", "GB"),
    ("--max-blend-size", "0", "0.001", "number of GB > 0"),
])
def test_a_bad_value_is_a_usage_error_naming_the_option(tmp_path, option, bad, good, says):
    def cfg(v):
        return config.from_args(run_parser().parse_args(["--out", str(tmp_path / "out"), "--scenes", "spheres",
                                                         option, v]))

    with pytest.raises(UsageError) as e:
        cfg(bad)
    assert str(e.value).startswith(f"{option} must be a ") and says in str(e.value), str(e.value)
    cfg(good)  # control: the value at the bound, or within it, is a config


def test_messages_name_the_limit_the_size_and_the_option():
    assert limits.over("max_triangles", 2_000_000, {"max_triangles": 1_000_000}, "'big.blend'") == (
        "'big.blend': triangles after instancing: 2,000,000, over the limit of 1,000,000 (--max-triangles; "
        "raise it to render this scene)")
    assert limits.over("max_triangles", 1_000_000, {"max_triangles": 1_000_000}, "x") is None  # at the limit
    assert limits.over("max_triangles", 20_000_001, None, "x") is not None  # no run's value: the default
    assert limits.message("read_timeout", 20.0, 20.0, "'hang.blend'") == (
        "'hang.blend': Blender's reading of the file (open, evaluate, gather): more than 20 s, over the limit "
        "of 20 s (--read-timeout; raise it to render this scene)")
    assert limits.RAISE_WITH == {"time": "--timeout", "memory": "--memory-limit", "sandbox": "--allow-unconfined",
                                 "pixels": "--max-pixels", "budget": "--memory-budget"}
    assert worker_limits.RAISE_WITH is limits.RAISE_WITH


def test_a_tasks_frame_size_is_the_runs_max_pixels_not_the_workers():
    meta = {"render": {"resolution_x": 100, "resolution_y": 100, "resolution_percentage": 100}}
    with pytest.raises(TaskFailed, match="--max-pixels"):
        extract.task_frame_size(meta, 100, 100, "s", {"max_pixels": 9_999})
    assert extract.task_frame_size(meta, 100, 100, "s", {"max_pixels": 10_000}) == (100, 100)  # control
    assert extract.task_frame_size(meta, 100, None, "s", {"max_pixels": 10_000}) == (100, 100)
    with pytest.raises(TaskFailed, match="--max-pixels"):
        extract.task_frame_size(meta, 100, None, "s", {"max_pixels": 9_999})
    with pytest.raises(TypeError):  # no silent fallback: the client's call names its limit
        extract.frame_size(meta, 100, 100)
    with pytest.raises(scene_desc.FrameTooLarge):
        extract.frame_size(meta, 100, 100, 9_999)
    assert "max_pixels" not in worker_limits.LIMITS  # a task's frame comes with its task, not from the worker
