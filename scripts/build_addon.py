"""Build the Blender extension zip: ``dist/phong_approx-<version>.zip``.

usage: python scripts/build_addon.py [--out DIR] [--blender-ext PATH]

Stages ``blender_manifest.toml`` and the contents of ``addon/`` (the package: ``__init__.py``
must sit beside the manifest; ``core/`` and ``blender/`` go with it) into a temp dir, runs
Blender's ``blender_ext.py build``, then ``blender_ext.py validate`` on the zip with Blender's
own list of valid tags. ``blender_ext.py`` comes from the bpy wheel of this interpreter (or
``--blender-ext``); it runs under plain Python, so bpy is never imported here.
Exit status: 0 on success, 2 for bad input (missing manifest/tool), 1 when build or validate fail.
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def find_bpy_scripts() -> Path | None:
    """``.../site-packages/bpy/<X.Y>/scripts`` of the installed bpy wheel (without importing it)."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        return None
    for loc in spec.submodule_search_locations:
        for scripts in sorted(Path(loc).glob("*/scripts")):
            if (scripts / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py").exists():
                return scripts
    return None


def stage(src_manifest: Path, addon_dir: Path, dest: Path) -> None:
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy2(src_manifest, dest / "blender_manifest.toml")
    for item in addon_dir.iterdir():
        if item.name == "__pycache__" or item.name.startswith("."):
            continue
        if item.is_dir():
            shutil.copytree(item, dest / item.name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(item, dest / item.name)


def build(out_dir: Path, blender_ext: Path | None = None, valid_tags: Path | None = None,
          manifest: Path = ROOT / "blender_manifest.toml", addon_dir: Path = ROOT / "addon") -> Path:
    """Build and validate; returns the zip path. Raises SystemExit(2) for bad input, (1) on failure."""
    if not manifest.is_file():
        raise SystemExit(_err(f"manifest not found: {manifest}", 2))
    if not (addon_dir / "__init__.py").is_file():
        raise SystemExit(_err(f"add-on package not found: {addon_dir}/__init__.py", 2))
    try:
        meta = tomllib.loads(manifest.read_text())
    except tomllib.TOMLDecodeError as e:
        raise SystemExit(_err(f"{manifest}: invalid TOML: {e}", 2)) from None
    for key in ("id", "version"):
        if key not in meta:
            raise SystemExit(_err(f"{manifest}: missing {key!r}", 2))
    scripts = find_bpy_scripts()
    if blender_ext is None:
        if scripts is None:
            raise SystemExit(_err("bpy is not installed in this interpreter; pass --blender-ext PATH", 2))
        blender_ext = scripts / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    if not blender_ext.is_file():
        raise SystemExit(_err(f"blender_ext.py not found: {blender_ext}", 2))
    if valid_tags is None and scripts is not None:
        cand = scripts / "modules" / "_bpy_internal" / "extensions" / "tags.py"
        valid_tags = cand if cand.is_file() else None
    out_dir.mkdir(parents=True, exist_ok=True)
    zip_path = out_dir / f"{meta['id']}-{meta['version']}.zip"
    tags_arg = [f"--valid-tags={valid_tags}"] if valid_tags else []
    with tempfile.TemporaryDirectory(prefix="phong_approx_build_") as tmp:
        staged = Path(tmp) / meta["id"]
        stage(manifest, addon_dir, staged)
        if zip_path.exists():
            zip_path.unlink()
        _run([sys.executable, str(blender_ext), "build", "--source-dir", str(staged),
              "--output-filepath", str(zip_path), *tags_arg], "build")
    _run([sys.executable, str(blender_ext), "validate", *tags_arg, str(zip_path)], "validate")
    return zip_path


def _err(msg: str, code: int) -> int:
    print(f"build_addon: error: {msg}", file=sys.stderr)
    return code


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout + proc.stderr)
        raise SystemExit(_err(f"blender_ext.py {what} failed (exit {proc.returncode})", 1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "dist", help="output directory (default dist/)")
    ap.add_argument("--blender-ext", type=Path, help="path of Blender's blender_ext.py (default: from bpy)")
    ap.add_argument("--valid-tags", type=Path, help="tags file (default: Blender's own list)")
    a = ap.parse_args(argv)
    zip_path = build(a.out, a.blender_ext, a.valid_tags)
    print(zip_path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
