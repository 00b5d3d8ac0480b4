"""Every check of `phong-approx run`'s options (config.from_args): each is a UsageError naming the
option (exit 2 from the CLI), and the positive control, the same options with a good value, is a
RunConfig. Also the frame-size limits (core.scene_desc.check_frame) on synthetic frames."""

from __future__ import annotations

import argparse
import os

import pytest
from phong_approx.core import scene_desc
from phong_pipeline.cli import UsageError
from phong_pipeline.client import config


def parse(tmp_path, *argv):
    p = argparse.ArgumentParser()
    config.add_arguments(p)
    return p.parse_args(["--out", str(tmp_path / "out"), "--scenes", "spheres", *argv])


def check(tmp_path, *argv, **override):
    args = parse(tmp_path, *argv)
    for k, v in override.items():
        setattr(args, k, v)
    return config.from_args(args)


def test_good_options_give_a_config(tmp_path):
    cfg = check(tmp_path, "--jobs", "1", "--timeout", "5", "--fail-mean", "0", "--fail-max", "0.5",
                "--fail-flip", "1", "--memory-limit", "2", "--max-pixels", "1000", "--resolution", "40x25")
    assert (cfg.jobs, cfg.timeout) == (1, 5.0)
    assert (cfg.gates["mean_abs"], cfg.gates["max_abs"], cfg.gates["flip_mean"]) == (0.0, 0.5, 1.0)
    assert (cfg.memory_bytes, cfg.max_pixels, cfg.width, cfg.height) == (2 << 30, 1000, 40, 25)
    assert not cfg.allow_unconfined and not cfg.dashboard and cfg.scheduler is None


@pytest.mark.parametrize("argv, option", [
    (["--jobs", "0"], "--jobs"), (["--jobs", "-3"], "--jobs"),
    (["--timeout", "0"], "--timeout"), (["--timeout", "-1"], "--timeout"), (["--timeout", "nan"], "--timeout"),
    (["--timeout", "inf"], "--timeout"),
    (["--fail-mean", "-0.1"], "--fail-mean"), (["--fail-mean", "nan"], "--fail-mean"),
    (["--fail-max", "-1"], "--fail-max"), (["--fail-max", "nan"], "--fail-max"),
    (["--fail-flip", "inf"], "--fail-flip"), (["--fail-flip=-1e-9"], "--fail-flip"),
    (["--memory-limit", "0.1"], "--memory-limit"), (["--memory-limit", "nan"], "--memory-limit"),
    (["--max-pixels", "0"], "--max-pixels"), (["--max-pixels", str(16384 * 16384 + 1)], "--max-pixels"),
    (["--resolution", "16384x16384"], "--max-pixels"), (["--resolution", "16385"], "--resolution"),
    (["--resolution", "0x10"], "--resolution"),
    (["--flip", "sdr"], "--flip"), (["--methods", "nope"], "--methods"), (["--scenes", "nope"], "--scenes"),
    (["--tls-cert", "/etc/hostname"], "--tls-cert"),
    (["--scheduler", "tls://127.0.0.1:1", "--tls-cert", "/etc/hostname"], "--tls-key"),
])
def test_each_bad_option_is_a_usage_error_naming_it(tmp_path, argv, option):
    with pytest.raises(UsageError, match=option):
        check(tmp_path, *argv)


def test_blender_must_be_an_executable_file(tmp_path):
    f = tmp_path / "blender"
    f.write_text("#!/bin/sh\n")
    with pytest.raises(UsageError, match="--blender"):
        check(tmp_path, "--blender", str(f))  # not executable
    with pytest.raises(UsageError, match="--blender"):
        check(tmp_path, "--blender", str(tmp_path))  # a folder
    os.chmod(f, 0o755)
    assert check(tmp_path, "--blender", str(f)).blender == str(f)  # control


def test_nothing_to_render(tmp_path):
    with pytest.raises(UsageError, match="nothing to render"):
        check(tmp_path, scenes=[], blend=[])  # an API caller's empty lists (the CLI's nargs="+" needs one)
    assert check(tmp_path, scenes=["spheres"], blend=[]).scenes == ("spheres",)  # control


def test_frame_limits():
    shape = {"render": {"resolution_x": 4, "resolution_y": 65536, "resolution_percentage": 100}}
    with pytest.raises(scene_desc.FrameTooLarge) as e:
        scene_desc.frame_size(shape, 320, fix="give --resolution WxH")
    msg = str(e.value)
    assert "320 × 5242880" in msg and "16384 pixels a side" in msg and "--resolution WxH" in msg, msg
    with pytest.raises(scene_desc.FrameTooLarge, match="lower the scene's resolution"):
        scene_desc.frame_size(shape)  # the extension's: resolution × percentage as it is
    at_limit = {"render": {"resolution_x": 16384, "resolution_y": 4096, "resolution_percentage": 100}}
    assert scene_desc.frame_size(at_limit) == (16384, 4096)  # control: exactly at both limits
    over = {"render": {"resolution_x": 16384, "resolution_y": 4097, "resolution_percentage": 100}}
    with pytest.raises(scene_desc.FrameTooLarge, match="67,108,864 pixels in all"):
        scene_desc.frame_size(over)
    assert scene_desc.frame_size(shape, 1) == (1, 16384)  # the same shape, 1 pixel wide: within
