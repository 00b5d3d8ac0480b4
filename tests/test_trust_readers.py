"""Blender's readers and writers of outside files in a hostile .blend (docs/security.md): off unless allowed.

One synthetic file per reader (tests/pipeline/make_reader_blend.py) aims it at a file outside the
file's folder; tests/pipeline/reader_check.py sets that file's access time to 1970 and opens the
.blend (and evaluates it). The positive control is plain bpy (``open_mainfile`` and an evaluation):
the access time moves (the file was read). The pipeline's opening (``scene_data.open_blend``) leaves
it at 1970 and warns, naming the reader and ``--allow-external-paths``; with that allowance
(``PHONG_APPROX_ALLOW_EXTERNAL_PATHS=1``) the file is read again. A path inside the file's folder
is read as before. Also: IES and OSL Script nodes (read when Cycles renders; plain Cycles also
writes the compiled ``.oso`` beside the script), a real external point cache and a real disk bake
in an outside folder, a disk cache's ``blendcache_*`` written beside the file (off), and the
compositor's File Output node (which the pipeline's render never ran: a regression test). Last,
why the exported POV-Ray job claims no confinement: Debian's POV-Ray reads outside files whatever
its ``povray.conf`` says.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.pipeline import suite
from tests.run.cli import results, run

TIERS = {"blender"}

OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
CONTENTS = {  # the outside file of each reader: small, valid where it is cheap to be
    "import_obj": ("secret.obj", OBJ),
    "import_linked": ("secret.obj", OBJ),
    "import_ply": ("secret.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                   "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                   "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"),
    "import_stl": ("secret.stl", "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                   "vertex 0 1 0\nendloop\nendfacet\nendsolid s\n"),
    "import_csv": ("secret.csv", "x,y,z\n1,2,3\n4,5,6\n"),
    "import_vdb": ("secret.vdb", "not a vdb grid, but read all the same\n"),
    "import_text": ("secret.txt", "the user's secret\n"),
    "mesh_cache": ("secret.mdd", "junk"),
    "ies": ("secret.ies", "IESNA:LM-63-2002\nTILT=NONE\n1 1000 1 3 1 1 2 0 0 0\n1 1 100\n0 45 90\n0\n100 80 10\n"),
    "osl": ("secret.osl", "shader secret(output color Col = color(1, 0, 0)) { Col = color(1, 0, 0); }\n"),
}
RENDERED = ("ies", "osl")  # read when Cycles renders (plain: with OSL on), not when the file is opened
NAMES = {"import_obj": "Import OBJ", "import_linked": "Import OBJ", "import_ply": "Import PLY",
         "import_stl": "Import STL", "import_csv": "Import CSV", "import_vdb": "Import VDB",
         "import_text": "Import Text", "mesh_cache": "Mesh Cache modifier", "ies": "IES Texture node 'Reader' of light",
         "osl": "OSL Script node 'Reader' of material"}


def make(tmp_path, kind, path_in_file=None) -> tuple[Path, Path]:
    """(the .blend in tmp/file, the outside file it reads in tmp/outside)."""
    name, text = CONTENTS[kind]
    (tmp_path / "file").mkdir(exist_ok=True)
    (tmp_path / "outside").mkdir(exist_ok=True)
    target = tmp_path / "outside" / name
    target.write_text(text)
    blend = tmp_path / "file" / f"{kind}.blend"
    suite.run_script(suite.HERE / "make_reader_blend.py", kind, blend, path_in_file or target)
    return blend, target


def check(mode, blend, target, *extra, allow=False, cwd=suite.REPO) -> dict:
    env = suite.child_env()
    env["PHONG_APPROX_ALLOW_EXTERNAL_PATHS"] = "1" if allow else "0"
    p = subprocess.run([sys.executable, str(suite.HERE / "reader_check.py"), mode, str(blend), str(target), *extra],
                       capture_output=True, text=True, timeout=300, env=env, cwd=cwd)
    assert p.returncode == 0 and p.stdout.strip(), p.stdout[-2000:] + p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("kind", sorted(CONTENTS))
def test_a_reader_of_an_outside_file_does_not_read_it(tmp_path, kind):
    blend, target = make(tmp_path, kind)
    assert not target.with_suffix(".oso").exists()
    render = ["render"] if kind in RENDERED else []
    guarded = check("guarded", blend, target, *render)
    assert guarded["read"] == [], guarded
    plain = check("plain", blend, target, *render)
    assert plain["read"] == [str(target)], plain  # the control: plain bpy reads it (opening, or rendering)
    mine = list(dict.fromkeys(w for w in guarded["warnings"] if w.startswith("external file")))
    assert len(mine) == 1 and NAMES[kind] in mine[0] and "'Reader'" in mine[0], guarded["warnings"]
    assert "--allow-external-paths" in mine[0]
    assert (str(target) in mine[0]) != (kind == "import_linked"), mine  # a computed path is named as such
    allowed = check("guarded", blend, target, *render, allow=True)
    assert not any(w.startswith("external file") for w in allowed["warnings"]), allowed
    if kind == "osl":  # plain Cycles also wrote the compiled script beside it; the pipeline renders without OSL
        assert str(target.with_suffix(".oso")) in plain["files"] and str(target.with_suffix(".oso")) not in \
            guarded["files"], (plain, guarded)
    else:
        assert allowed["read"] == [str(target)], allowed


FOLDERS = {"point_cache": "point cache of object 'Cloth''s modifier 'Cloth' reads the external folder",
           "bake": "geometry-nodes bake"}  # the maker writes a real cache or bake into the folder


@pytest.mark.parametrize("kind", sorted(FOLDERS))
def test_a_cache_or_bake_in_an_outside_folder_is_not_read(tmp_path, kind):
    (tmp_path / "file").mkdir()
    target = tmp_path / "outside" / kind
    blend = tmp_path / "file" / f"{kind}.blend"
    suite.run_script(suite.HERE / "make_reader_blend.py", kind, blend, target)
    assert any(p.is_file() for p in target.rglob("*"))
    guarded = check("guarded", blend, target)
    assert guarded["read"] == [], guarded
    mine = [w for w in guarded["warnings"] if w.startswith("external file")]
    assert len(mine) == 1 and FOLDERS[kind] in mine[0] and "--allow-external-paths" in mine[0], mine
    plain = check("plain", blend, target)  # the control: plain bpy reads the cached frames
    assert plain["read"] and all(r.startswith(str(target)) for r in plain["read"]), plain
    allowed = check("guarded", blend, target, allow=True)
    assert allowed["read"] and allowed["warnings"] == [], allowed


def test_a_disk_cache_writes_nothing_beside_the_file(tmp_path):
    """A cloth's disk cache writes blendcache_* beside the file (the working copy, in a run): kept in memory."""
    (tmp_path / "file").mkdir()
    blend = tmp_path / "file" / "disk_cache.blend"
    suite.run_script(suite.HERE / "make_reader_blend.py", "disk_cache", blend, tmp_path / "unused")
    cache = tmp_path / "file" / "blendcache_disk_cache"
    guarded = check("guarded", blend, blend)
    assert not cache.exists() and not any("blendcache" in f for f in guarded["files"]), guarded
    assert any("point cache of object 'Cloth'" in w and "writes to disk" in w for w in guarded["warnings"]), guarded
    plain = check("plain", blend, blend)  # the control: plain bpy writes the frames evaluated
    assert sum(f.startswith(str(cache)) and f.endswith(".bphys") for f in plain["files"]) >= 2, plain


def test_a_compositor_file_output_writes_nothing_outside(tmp_path):
    """Holds already (the pipeline renders with the compositor off): kept as a regression test."""
    (tmp_path / "file").mkdir()
    target = tmp_path / "outside" / "render"
    target.mkdir(parents=True)
    blend = tmp_path / "file" / "file_output.blend"
    suite.run_script(suite.HERE / "make_reader_blend.py", "file_output", blend, target)
    guarded = check("guarded", blend, target, "render")
    assert list(target.iterdir()) == [], guarded
    check("plain", blend, target, "render")  # the control: plain bpy's render writes the node's image
    assert [p.name for p in target.iterdir()] == ["written.exr"]


def test_relative_paths_climbing_out_are_outside_and_inside_ones_are_read(tmp_path):
    blend, target = make(tmp_path, "import_obj", "//../outside/secret.obj")
    assert check("plain", blend, target)["read"] == [str(target)]
    guarded = check("guarded", blend, target)
    assert guarded["read"] == [] and "'//../outside/secret.obj'" in guarded["warnings"][0], guarded
    # a plain relative path is the working directory's (in a run: wherever it was started)
    blend, target = make(tmp_path, "import_obj", "secret.obj")
    assert check("plain", blend, target, cwd=target.parent)["read"] == [str(target)]
    guarded = check("guarded", blend, target, cwd=target.parent)
    assert guarded["read"] == [] and "'secret.obj'" in guarded["warnings"][0], guarded
    inside = tmp_path / "file" / "mine.obj"
    inside.write_text(OBJ)
    blend, _ = make(tmp_path, "import_obj", "//mine.obj")
    guarded = check("guarded", blend, inside)
    assert guarded["read"] == [str(inside)] and guarded["warnings"] == [], guarded


def test_the_pipeline_run_does_not_read_an_import_nodes_file(tmp_path):
    blend, target = make(tmp_path, "import_obj")
    os.utime(target, (0, target.stat().st_mtime))
    out = tmp_path / "out"
    p = run(["--blend", str(blend), "--methods", "exact", "--out", str(out), "--quiet", "--jobs", "1",
             "--resolution", "32x24"])
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert target.stat().st_atime < 1, "the run read the outside file"
    warnings = results(out)["scenes"][0]["warnings"]
    assert any("Import OBJ node 'Reader'" in w and "--allow-external-paths" in w for w in warnings), warnings


@pytest.mark.povray
def test_povray_conf_does_not_confine_debians_povray(tmp_path):
    """Why the exported job's povray.conf claims no confinement: with it in place (HOME set to the job
    folder, as the runner does), Debian's POV-Ray still reads a file outside the folder."""
    import shutil

    from phong_approx.core import export_pov

    job, outside = tmp_path / "job", tmp_path / "outside"
    (job / ".povray" / "3.7").mkdir(parents=True)
    outside.mkdir()
    (job / ".povray" / "3.7" / "povray.conf").write_text(export_pov.POVRAY_CONF.format(folder=job))
    secret = outside / "secret.inc"
    secret.write_text("#declare Secret = 7;\n")
    os.utime(secret, (0, secret.stat().st_mtime))
    (job / "scene.pov").write_text(f'#version 3.7;\n#include "{secret}"\n#if (Secret = 7) #debug "READ-SECRET\\n" #end\n'
                                   "camera { location <0, 0, -3> look_at 0 }\nsphere { 0, 1 pigment { rgb 1 } }\n")
    p = subprocess.run([shutil.which("povray"), "+Iscene.pov", "-D", "+W8", "+H8", "+GD"], cwd=job,
                       env={"HOME": str(job), "PATH": os.environ["PATH"]}, capture_output=True, text=True, timeout=120)
    assert "READ-SECRET" in p.stdout + p.stderr and secret.stat().st_atime > 1, p.stderr[-2000:]
    assert "NOT a confinement" in export_pov.POVRAY_CONF
