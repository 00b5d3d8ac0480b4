"""Libraries linked from the user's file's own folder are sent to the workers with it.

A task opens its copy of the .blend in a scratch folder; a collection linked from ``//lib.blend``
names nothing there unless the client sends the library (and the library's own side files) with
the file (``client.side_files``). First the side files without Blender (byte strings standing for
.blend files), then a file made by tests/pipeline/make_library_blend.py, whose only content is a
collection instance from ``//lib.blend``, through ``phong-approx run``; the positive control sends
images only (``PHONG_APPROX_CONTROL_IMAGES_ONLY=1``, as before): nothing to frame, and the message
names the missing library.
"""

from __future__ import annotations

import json
import os

import pytest
from phong_pipeline.client import side_files
from phong_pipeline.stages import extract

from tests.pipeline import suite
from tests.run.cli import EXE

WIDTH = 80


def _fake_blend(path, *refs: str, data: bytes = b""):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"BLENDER-v500" + b"".join(b"\x01" + r.encode() + b"\x00" for r in refs) + data)
    return path


def test_libraries_and_their_own_side_files_are_sent(tmp_path, monkeypatch):
    user = tmp_path / "user"
    main = _fake_blend(user / "main.blend", "//lib.blend", "//tex/a.png", "//../outside.blend", "//gone.blend")
    _fake_blend(user / "lib.blend", "//parts/inner.blend", "//tex/lib.png", "//main.blend")
    # the inner library lives in parts/: its //tex is parts/tex, its //../tex/a.png the main file's tex
    _fake_blend(user / "parts" / "inner.blend", "//tex/inner.png", "//../tex/a.png", "//../../outside.png",
                "//../lib.blend")
    for rel in ("tex/a.png", "tex/lib.png", "parts/tex/inner.png"):
        (user / rel).parent.mkdir(parents=True, exist_ok=True)
        (user / rel).write_bytes(rel.encode())
    _fake_blend(tmp_path / "outside.blend")
    (tmp_path / "outside.png").write_bytes(b"x")
    got = side_files.side_files(main)
    assert got == {"lib.blend": user / "lib.blend", "tex/a.png": user / "tex" / "a.png",
                   "parts/inner.blend": user / "parts" / "inner.blend", "tex/lib.png": user / "tex" / "lib.png",
                   "parts/tex/inner.png": user / "parts" / "tex" / "inner.png"}
    # the cache key: a library's bytes, and those of a library's own image, are in it
    key = side_files.blend_id(main, lambda p: str(p.read_bytes()))
    (user / "parts" / "tex" / "inner.png").write_bytes(b"edited")
    key2 = side_files.blend_id(main, lambda p: str(p.read_bytes()))
    _fake_blend(user / "lib.blend", "//parts/inner.blend", "//tex/lib.png", "//main.blend", data=b"edited")
    assert len({key, key2, side_files.blend_id(main, lambda p: str(p.read_bytes()))}) == 3
    # bounded: no deeper than MAX_DEPTH levels of libraries
    chain = tmp_path / "chain"
    for k in range(side_files.MAX_DEPTH + 3):
        _fake_blend(chain / f"l{k}.blend", f"//l{k + 1}.blend")
    _fake_blend(chain / f"l{side_files.MAX_DEPTH + 3}.blend")
    assert sorted(side_files.side_files(chain / "l0.blend")) == [f"l{k}.blend" for k in range(1, side_files.MAX_DEPTH + 2)]
    # the positive control: images only, as before
    monkeypatch.setenv(side_files.CONTROL_ENV, "1")
    assert side_files.side_files(main) == {"tex/a.png": user / "tex" / "a.png"}


def test_a_side_file_never_replaces_the_copy(tmp_path):
    (tmp_path / "scene.blend").write_bytes(b"the copy")
    done = extract.write_side_files({"scene.blend": b"a library of that name", "lib.blend": b"lib"}, tmp_path)
    assert done == ["lib.blend"] and (tmp_path / "scene.blend").read_bytes() == b"the copy"


# --- a real file through the pipeline --------------------------------------------------------------

@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    d = tmp_path_factory.mktemp("library")
    suite.run_script(suite.HERE / "make_library_blend.py", d)
    return {"dir": d, "blend": d / "user" / "main.blend"}


def _run(lib, name, **env):
    import subprocess

    out = lib["dir"] / name
    p = subprocess.run([str(EXE), "run", "--blend", str(lib["blend"]), "--methods", "exact", "--resolution",
                        str(WIDTH), "--out", str(out), "--cache", str(lib["dir"] / "cache"), "--jobs", "1",
                        "--no-report", "--quiet"], capture_output=True, text=True, timeout=900,
                       env={**suite.child_env(), **env}, cwd=suite.REPO)
    res = json.loads((out / "results.json").read_text()) if (out / "results.json").exists() else None
    return p, res


@pytest.mark.povray
@pytest.mark.cluster
def test_a_linked_collection_from_the_files_folder_is_rendered_and_compared(lib):
    p, res = _run(lib, "sent")
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    scene = res["scenes"][0]
    assert not scene.get("error"), scene
    recs = {r["pass"]: r for r in res["records"] if r["method"] == "exact"}
    for p_ in ("beauty", "specular"):
        r = recs[p_]
        assert r["status"] == "ok" and r["mean_abs"] <= 2e-5 and r["max_abs"] <= 1e-4, r
        assert r["coverage_mismatch"] == 0 and r["shading_fail_fraction"] == 0, r
    c = scene["compared"]
    assert c["objects"] == 2 and c["materials"] == {"principled": 2}  # the ball and the tile, from the library
    assert c["textures"] == ["LibTiled"]  # the library's own image (tex/lib.png, named only by lib.blend)
    text = json.dumps(scene)
    assert "not found" not in text


@pytest.mark.povray
@pytest.mark.cluster
def test_positive_control_without_libraries_nothing_to_frame_names_the_library(lib):
    p, res = _run(lib, "images-only", **{side_files.CONTROL_ENV: "1"})
    assert p.returncode != 0
    text = json.dumps(res) + p.stdout + p.stderr
    assert "nothing to frame" in text and "linked library not found: '//lib.blend'" in text
    assert os.environ.get(side_files.CONTROL_ENV) is None
