"""Build the Blender extension zip: ``dist/phong_approx-<version>.zip``, in plain Python (no bpy).

usage: python3 scripts/build_addon.py [--out DIR] [--validate [--blender-ext PATH] [--valid-tags PATH]]

The zip is what Blender's own ``blender_ext.py build`` makes of a folder holding
``blender_manifest.toml``, the contents of ``addon/`` (the package: ``__init__.py`` beside the
manifest; ``core/`` and ``blender/`` go with it) and ``LICENSE``: every file, less those matched by
the manifest's ``[build] paths_exclude_pattern`` (gitignore rules: ``name/`` a folder, ``/x``
anchored at the top, a name without ``/`` at any depth) or, without it, by Blender's default
patterns. A pattern this builder does not know (``!``, ``**``) is an error rather than a guess.
The tests check that the file list equals ``blender_ext.py build``'s and that Blender's
``validate`` accepts the zip; ``--validate`` runs that check here too (``blender_ext.py`` from the
bpy wheel of this interpreter, or ``--blender-ext``; it runs under plain Python, bpy is never
imported). Needs Python 3.11+ (tomllib) and nothing else.
Exit status: 0 on success, 2 for bad input (missing manifest, key or tool), 1 when validate fails.
"""

from __future__ import annotations

import argparse
import fnmatch
import importlib.util
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    sys.exit("build_addon: error: Python 3.11 or newer is needed (tomllib); run it with python3.11")

ROOT = Path(__file__).resolve().parent.parent
MANIFEST = "blender_manifest.toml"
# what blender_ext.py build excludes when the manifest has no [build] table
DEFAULT_EXCLUDE = ["__pycache__/", ".*", "/*.zip", "*.blend[1-9]"]
# the keys blender_ext.py requires of every manifest (its full check is `validate`)
REQUIRED = ("schema_version", "id", "version", "name", "tagline", "maintainer", "type", "license",
            "blender_version_min")
ZIP_DATE = (2000, 1, 1, 0, 0, 0)  # fixed, so that the same sources give the same zip bytes


def _err(msg: str, code: int) -> int:
    print(f"build_addon: error: {msg}", file=sys.stderr)
    return code


class Excluder:
    """gitignore-style ``paths_exclude_pattern`` matching, for the subset of rules blender_ext documents."""

    def __init__(self, patterns: list[str], where: str):
        self.rules = []
        for p in patterns:
            if not isinstance(p, str) or not p or p.startswith("!") or "**" in p:
                raise SystemExit(_err(f"{where}: paths_exclude_pattern {p!r} is not supported by this builder "
                                      "(negation and ** are not); use blender_ext.py build", 2))
            dir_only = p.endswith("/")
            body = p.rstrip("/")
            anchored = "/" in body  # gitignore: a slash anywhere but at the end anchors at the top
            self.rules.append((body.lstrip("/"), dir_only, anchored))

    def excluded(self, rel: str, is_dir: bool) -> bool:
        name = rel.rsplit("/", 1)[-1]
        for body, dir_only, anchored in self.rules:
            if dir_only and not is_dir:
                continue
            if fnmatch.fnmatchcase(rel if anchored else name, body):
                return True
        return False


def package_files(sources: list[tuple[Path, str]], excluder: Excluder) -> list[tuple[Path, str]]:
    """``[(file, name in the zip)]`` sorted: each source is a file, or a folder whose contents go at the top."""
    out: dict[str, Path] = {}
    for src, name in sources:
        if src.is_file():
            out[name] = src
            continue
        for dirpath, dirnames, filenames in os.walk(src):
            base = Path(dirpath).relative_to(src).as_posix()
            prefix = "" if base == "." else base + "/"
            dirnames[:] = sorted(d for d in dirnames if not excluder.excluded(prefix + d, True))
            for f in filenames:
                if not excluder.excluded(prefix + f, False):
                    out[prefix + f] = Path(dirpath) / f
    return sorted(((p, n) for n, p in out.items()), key=lambda t: t[1])


def read_manifest(manifest: Path) -> dict:
    if not manifest.is_file():
        raise SystemExit(_err(f"manifest not found: {manifest}", 2))
    try:
        meta = tomllib.loads(manifest.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise SystemExit(_err(f"{manifest}: invalid TOML: {e}", 2)) from None
    missing = [k for k in REQUIRED if k not in meta]
    if missing:
        raise SystemExit(_err(f"{manifest}: missing {', '.join(repr(k) for k in missing)}", 2))
    return meta


def build(out_dir: Path, manifest: Path = ROOT / MANIFEST, addon_dir: Path = ROOT / "addon",
          license_file: Path = ROOT / "LICENSE", validate: bool = False, blender_ext: Path | None = None,
          valid_tags: Path | None = None) -> Path:
    """Write the zip (atomically) and return its path; ``validate``: then Blender's ``validate`` on it.

    Raises SystemExit(2) for bad input, SystemExit(1) when Blender's validator refuses the zip.
    """
    meta = read_manifest(manifest)
    if not (addon_dir / "__init__.py").is_file():
        raise SystemExit(_err(f"add-on package not found: {addon_dir}/__init__.py", 2))
    if not license_file.is_file():
        raise SystemExit(_err(f"licence text not found: {license_file}", 2))
    patterns = (meta.get("build") or {}).get("paths_exclude_pattern", DEFAULT_EXCLUDE)
    files = package_files([(manifest, MANIFEST), (license_file, "LICENSE"), (addon_dir, "")],
                          Excluder(patterns, str(manifest)))
    out_dir.mkdir(parents=True, exist_ok=True)
    zip_path = out_dir / f"{meta['id']}-{meta['version']}.zip"
    fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=f".{zip_path.name}.")
    try:
        with os.fdopen(fd, "wb") as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as z:
            for path, name in files:
                info = zipfile.ZipInfo(name, ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                z.writestr(info, path.read_bytes())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would hide the zip from other users
        os.replace(tmp, zip_path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    if validate:
        validate_zip(zip_path, blender_ext, valid_tags)
    return zip_path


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


def blender_tools(blender_ext: Path | None = None, valid_tags: Path | None = None) -> tuple[Path, Path | None]:
    """(blender_ext.py, Blender's tag list or None), from the arguments or this interpreter's bpy."""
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
    return blender_ext, valid_tags


def validate_zip(zip_path: Path, blender_ext: Path | None = None, valid_tags: Path | None = None) -> None:
    """Blender's ``blender_ext.py validate`` with its own tag list; SystemExit(1) when it refuses."""
    tool, tags = blender_tools(blender_ext, valid_tags)
    tags_arg = [f"--valid-tags={tags}"] if tags else []
    proc = subprocess.run([sys.executable, str(tool), "validate", *tags_arg, str(zip_path)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout + proc.stderr)
        raise SystemExit(_err(f"blender_ext.py validate refused {zip_path} (exit {proc.returncode})", 1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "dist", help="output directory (default dist/)")
    ap.add_argument("--validate", action="store_true", help="then run Blender's blender_ext.py validate on it")
    ap.add_argument("--blender-ext", type=Path, help="path of Blender's blender_ext.py (default: from bpy)")
    ap.add_argument("--valid-tags", type=Path, help="tags file (default: Blender's own list)")
    a = ap.parse_args(argv)
    print(build(a.out, validate=a.validate, blender_ext=a.blender_ext, valid_tags=a.valid_tags))
    return 0


if __name__ == "__main__":
    sys.exit(main())
