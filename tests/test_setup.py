"""The set-up script refuses a Python other than 3.11 with a clear message, before touching anything."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_setup_refuses_other_python(tmp_path):
    fake_bin = tmp_path / "bin"
    fake_bin.mkdir()
    # a python3 that claims 3.10 and fails the version check, and no python3.11 on PATH
    fake = fake_bin / "python3"
    fake.write_text('#!/bin/sh\nif [ "$1" = "--version" ]; then echo "Python 3.10.99"; exit 0; fi\nexit 1\n')
    fake.chmod(0o755)
    # only the tools the script needs, so that no real python is found
    for tool in ("dirname", "id", "rm", "env"):
        (fake_bin / tool).symlink_to(shutil.which(tool))
    venv = tmp_path / "venv"
    env = {"PATH": str(fake_bin), "VENV": str(venv), "HOME": str(tmp_path)}
    p = subprocess.run([shutil.which("bash"), str(REPO / "scripts" / "setup.sh")], env=env, capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert "Python 3.11 is required" in p.stderr
    assert "Python 3.10.99" in p.stderr
    assert not venv.exists()


def make_plan(target: str) -> str:
    p = subprocess.run(["make", "-n", target], cwd=REPO, capture_output=True, text=True, env={**os.environ})
    assert p.returncode == 0, p.stderr
    return p.stdout


@pytest.mark.povray  # the full set-up (POV-Ray's among it) has been done: the tiers that need it ran it
def test_setup_is_fast_noop_target_exists():
    # `make -n setup` on a set-up tree plans no set-up command (the stamp is newer than its inputs)
    plan = make_plan("setup")
    assert "scripts/setup.sh" not in plan.replace("command -v povray >/dev/null 2>&1 || scripts/setup.sh", "")


def test_fast_tier_plans_no_setup_once_the_venv_is_made():
    # either set-up (the venv alone, or the full one, which stamps the venv too) leaves the fast tier nothing
    plan = make_plan("test-fast")
    assert "scripts/setup.sh" not in plan and "-m unit -n" in plan
    # the positive control: a target whose stamp is older than its inputs plans the set-up
    assert "scripts/setup.sh" in subprocess.run(["make", "-n", "-W", "requirements.lock", "test-fast"], cwd=REPO,
                                                capture_output=True, text=True).stdout
