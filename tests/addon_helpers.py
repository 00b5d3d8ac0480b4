"""Helpers for the extension tests: interpreters, the built zip, scenario subprocesses, EXR reading."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from tests.tiers import needs

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / "tests" / "blender"

# Every test interpreter is required (CI has them all): bpy 5.0 in .venv, the LTS lines in
# .venv-bpy42 and .venv-bpy45 (scripts/setup_bpy_lts.sh).
INTERPRETERS = {
    "5.0": ROOT / ".venv" / "bin" / "python",
    "4.2": ROOT / ".venv-bpy42" / "bin" / "python",
    "4.5": ROOT / ".venv-bpy45" / "bin" / "python",
}


@needs("blender")
def interpreter(version: str) -> Path:
    py = INTERPRETERS[version]
    if version != "5.0":
        # idempotent and fast when the venv is there; creates it on a fresh machine
        subprocess.run([str(ROOT / "scripts" / "setup_bpy_lts.sh"), version], check=True)
    if not py.exists():
        raise AssertionError(f"{py} is missing: run scripts/setup_bpy_lts.sh {version} (Blender {version} tests need it)")
    return py


@needs("blender")
def run_scenario(version: str, script: str, args: list[str], user_resources: Path, timeout=300) -> None:
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user_resources), PYTHONNOUSERSITE="1")
    env.pop("PYTHONPATH", None)  # the scenarios use the installed zip, not the source tree
    user_resources.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([str(interpreter(version)), str(SCRIPTS / script), *args],
                          capture_output=True, text=True, env=env, timeout=timeout, cwd=str(SCRIPTS))
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout[-4000:] + proc.stderr[-8000:])
        raise AssertionError(f"{script} under Blender {version} failed with exit {proc.returncode}")


@needs("blender")
def scenario_once(runs: dict, version: str, script: str, name: str, tmp_path_factory, addon_zip,
                  timeout=300) -> dict:
    """The JSON a scenario writes (``OUT/<name>.json``, with ``"out"``: its folder) under Blender
    ``version``: run the first time a module asks, then kept in ``runs`` (the module's own dict)."""
    import json

    if version not in runs:
        out = tmp_path_factory.mktemp(f"{name}-{version}")
        run_scenario(version, script, ["--zip", str(addon_zip), "--out", str(out)],
                     tmp_path_factory.mktemp(f"res-{name}-{version}"), timeout=timeout)
        runs[version] = {**json.loads((out / f"{name}.json").read_text()), "out": out}
    return runs[version]


def read_exr(path) -> dict[str, np.ndarray]:
    """All channels of a (multi-part) EXR by full name, e.g. 'ViewLayer.Combined.R', as float32 (H, W)."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise AssertionError(f"cannot open {path}: {oiio.geterror()}")
    out = {}
    k = 0
    try:
        while inp.seek_subimage(k, 0):
            spec = inp.spec()
            px = np.asarray(inp.read_image(k, 0, 0, spec.nchannels, "float"))
            for c, name in enumerate(spec.channelnames):
                out[name] = px[..., c]
            k += 1
    finally:
        inp.close()
    return out


def rgb(ch: dict, layer: str) -> np.ndarray:
    return np.stack([ch[f"ViewLayer.{layer}.{c}"] for c in "RGB"], axis=-1)


def value(ch: dict, layer: str) -> np.ndarray:
    return ch[f"ViewLayer.{layer}.X"]
