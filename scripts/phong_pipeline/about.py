"""What this copy of phong-approx is: its version, the results.json schema, and its git commit.

Stdlib only, so that ``phong-approx --version`` starts in milliseconds.
"""

from __future__ import annotations

import re
import subprocess
from functools import cache
from pathlib import Path

DIST = "phong-approx"
# results.json's layout. Bumped when a key is removed or renamed or its meaning changes; keys added
# beside the old ones leave it as it is (readers ignore keys they do not know).
SCHEMA_VERSION = 1
_HERE = Path(__file__).resolve().parent


@cache
def version() -> str:
    """The installed distribution's version; from a source tree not installed, its pyproject.toml's."""
    from importlib import metadata

    try:
        return metadata.version(DIST)
    except metadata.PackageNotFoundError:
        pass
    for parent in _HERE.parents:
        pyproject = parent / "pyproject.toml"
        if pyproject.is_file():
            m = re.search(r'^version\s*=\s*"([^"]+)"', pyproject.read_text(), re.M)
            if m:
                return m.group(1)
    return "unknown"


def _git(*args: str) -> str | None:
    try:
        p = subprocess.run(["git", "-C", str(_HERE), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None  # no git, or it hung
    return p.stdout.strip() if p.returncode == 0 else None


@cache
def source() -> dict:
    """``{"version", "commit", "dirty"}``; commit and dirty are None unless this code is a git checkout.

    A checkout means this very file is tracked there: an installed copy inside some other repository
    (a venv in a work tree) is not that repository's commit.
    """
    out = {"version": version(), "commit": None, "dirty": None}
    if _git("ls-files", "--error-unmatch", Path(__file__).name) is None:
        return out
    out["commit"] = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no")
    out["dirty"] = None if status is None else bool(status)
    return out
