"""`make addon`'s builder (plain Python, no bpy) against Blender's own blender_ext.py build and validate.

The zips installed and exercised in Blender 4.2, 4.5 and 5.0 are this builder's
(tests/test_addon_blender.py and the others build them with ``validate=True``).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import build_addon  # noqa: E402

GPL3 = Path("/usr/share/common-licenses/GPL-3")


def blender_build(src: Path, out: Path) -> Path:
    """Blender's own ``blender_ext.py build`` of a source folder (manifest at its top)."""
    tool, tags = build_addon.blender_tools()
    subprocess.run([sys.executable, str(tool), "build", "--source-dir", str(src), "--output-filepath", str(out),
                    f"--valid-tags={tags}"], check=True, capture_output=True, text=True)
    return out


def planted_source(tmp_path: Path) -> tuple[Path, Path, list[str]]:
    """A copy of addon/ with files the manifest's patterns must drop, and the names planted."""
    addon = tmp_path / "addon"
    shutil.copytree(ROOT / "addon", addon, ignore=shutil.ignore_patterns("__pycache__"))
    planted = ["core/__pycache__/models.cpython-311.pyc", "blender/stray.pyc", ".hidden", "core/.DS_Store",
               ".git/config"]
    for name in planted:
        (addon / name).parent.mkdir(parents=True, exist_ok=True)
        (addon / name).write_bytes(b"junk")
    return addon, ROOT / "blender_manifest.toml", planted


@pytest.mark.blender
def test_the_file_list_is_blender_ext_builds(tmp_path):
    addon, manifest, planted = planted_source(tmp_path)
    ours = build_addon.build(tmp_path / "ours", manifest=manifest, addon_dir=addon)
    # Blender's build of the same sources, laid out as it wants them: manifest and LICENSE beside __init__.py
    staged = tmp_path / "staged"
    shutil.copytree(addon, staged)
    shutil.copy2(manifest, staged / "blender_manifest.toml")
    shutil.copy2(ROOT / "LICENSE", staged / "LICENSE")
    theirs = blender_build(staged, tmp_path / "theirs.zip")
    with zipfile.ZipFile(ours) as a, zipfile.ZipFile(theirs) as b:
        names_a, names_b = sorted(a.namelist()), sorted(b.namelist())
        assert names_a == names_b
        for n in names_a:
            assert a.read(n) == b.read(n), n
    for name in planted:  # the positive control: they are in the sources, and in neither zip
        assert (staged / name).exists()
        assert name not in names_a
    assert {"__init__.py", "blender_manifest.toml", "LICENSE", "core/models.py", "blender/ui.py"} <= set(names_a)


@pytest.mark.blender
def test_validated_by_blender_and_carries_the_licence(tmp_path):
    zip_path = build_addon.build(tmp_path, validate=True)
    assert zip_path.name == "phong_approx-0.1.0.zip"
    with zipfile.ZipFile(zip_path) as z:
        assert z.read("LICENSE") == GPL3.read_bytes()
    assert (ROOT / "LICENSE").read_bytes() == GPL3.read_bytes()


def test_same_sources_same_bytes(tmp_path):
    a = build_addon.build(tmp_path / "a").read_bytes()
    b = build_addon.build(tmp_path / "b").read_bytes()
    assert a == b


def test_builds_without_bpy_and_validate_then_needs_it(tmp_path):
    # -S: no site-packages, so no bpy (and no numpy): what `make addon` has on a bare machine
    probe = subprocess.run([sys.executable, "-S", "-c", "import importlib.util as u; print(u.find_spec('bpy'))"],
                           capture_output=True, text=True, check=True)
    assert probe.stdout.strip() == "None"
    p = subprocess.run([sys.executable, "-S", str(ROOT / "scripts" / "build_addon.py"), "--out", str(tmp_path)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert Path(p.stdout.strip()) == tmp_path / "phong_approx-0.1.0.zip"
    assert zipfile.ZipFile(tmp_path / "phong_approx-0.1.0.zip").testzip() is None
    p = subprocess.run([sys.executable, "-S", str(ROOT / "scripts" / "build_addon.py"), "--out", str(tmp_path),
                        "--validate"], capture_output=True, text=True)
    assert p.returncode == 2 and "bpy is not installed" in p.stderr


def test_make_addon_needs_no_setup():
    p = subprocess.run(["make", "-n", "addon"], cwd=ROOT, capture_output=True, text=True, check=True)
    assert "build_addon.py" in p.stdout
    assert "setup" not in p.stdout


def test_a_pattern_it_does_not_know_is_an_error(tmp_path, capsys):
    bad = tmp_path / "blender_manifest.toml"
    text = (ROOT / "blender_manifest.toml").read_text()
    assert 'paths_exclude_pattern = ["__pycache__/"' in text
    bad.write_text(text.replace('paths_exclude_pattern = ["__pycache__/"', 'paths_exclude_pattern = ["!keep.py"'))
    with pytest.raises(SystemExit) as e:
        build_addon.build(tmp_path / "dist", manifest=bad)
    assert e.value.code == 2
    assert "'!keep.py'" in capsys.readouterr().err


def test_missing_key_is_named(tmp_path, capsys):
    bad = tmp_path / "blender_manifest.toml"
    bad.write_text((ROOT / "blender_manifest.toml").read_text().replace('maintainer = "Phong Approx team"\n', ""))
    with pytest.raises(SystemExit) as e:
        build_addon.build(tmp_path / "dist", manifest=bad)
    assert e.value.code == 2
    assert "'maintainer'" in capsys.readouterr().err


@pytest.mark.blender
@pytest.mark.parametrize("venv", [".venv-bpy42", ".venv-bpy45", ".venv"])
def test_each_blender_line_validates_it(tmp_path, venv):
    """Blender 4.2's, 4.5's and 5.0's own validators (and tag lists) accept the zip, and refuse a bad tag."""
    (scripts,) = (ROOT / venv / "lib" / "python3.11" / "site-packages" / "bpy").glob("*/scripts")
    tool = scripts / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    tags = scripts / "modules" / "_bpy_internal" / "extensions" / "tags.py"
    assert tool.is_file() and tags.is_file()
    build_addon.validate_zip(build_addon.build(tmp_path / "good"), tool, tags)
    bad = tmp_path / "blender_manifest.toml"
    bad.write_text((ROOT / "blender_manifest.toml").read_text().replace('"Material"', '"Shiny Things"'))
    with pytest.raises(SystemExit) as e:
        build_addon.validate_zip(build_addon.build(tmp_path / "bad", manifest=bad), tool, tags)
    assert e.value.code == 1
