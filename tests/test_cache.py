"""cache.py: keys follow content and definitions, entries are valid only once their manifest is written."""

import dataclasses
import json
import os
from pathlib import Path

from phong_approx.core import models
from phong_pipeline.client import cache


def test_method_fingerprint_follows_definition_not_name():
    m = models.get("paper-quadratic")
    renamed = dataclasses.replace(m, id="other", title="Other", doc="changed text")
    assert cache.method_fingerprint(renamed) == cache.method_fingerprint(m)
    ops = list(m.ops)
    i = next(k for k, o in enumerate(ops) if o.op == "fma")
    o = ops[i]
    ops[i] = models.Op(o.out, o.op, (o.args[0] + 1e-6, *o.args[1:]))  # one coefficient nudged
    nudged = dataclasses.replace(m, ops=tuple(ops))
    assert cache.method_fingerprint(nudged) != cache.method_fingerprint(m)
    fps = {cache.method_fingerprint(x) for x in models.METHODS.values()}
    assert len(fps) == len(models.METHODS)


def test_keys_and_file_hashes(tmp_path):
    a = tmp_path / "a.bin"
    a.write_bytes(b"one")
    h1 = cache.hash_file(a)
    a.write_bytes(b"two!")
    assert cache.hash_file(a) != h1
    k1 = cache.make_key("render", blend=h1, width=48, height=32)
    assert k1 == cache.make_key("render", height=32, width=48, blend=h1)  # order-free
    assert k1 != cache.make_key("render", blend=h1, width=48, height=33)
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "x.json").write_text("{}")
    t1 = cache.hash_tree(tmp_path / "d")
    (tmp_path / "d" / "y.json").write_text("{}")
    assert cache.hash_tree(tmp_path / "d") != t1


def test_store_valid_only_with_manifest(tmp_path):
    store = cache.Store(tmp_path / "c")
    key = cache.make_key("k", v=1)
    assert store.get("k", key) is None
    d = store.path("k", key)
    d.mkdir(parents=True)  # an interrupted attempt's outputs, written before any manifest: not a result
    (d / "beauty.exr").write_bytes(b"123")
    assert store.get("k", key) is None
    got = store.put("k", key, {"beauty.exr": b"12345"}, {"seconds": 1.5})  # replaces the leftover
    assert got["seconds"] == 1.5 and got["files"] == {"beauty.exr": 5} and got["dir"] == str(d)
    assert store.get("k", key)["files"] == {"beauty.exr": 5}
    assert sorted(q.name for q in d.iterdir()) == ["beauty.exr", cache.MANIFEST]
    (d / "beauty.exr").write_bytes(b"12")  # truncated behind our back
    assert store.get("k", key) is None
    assert store.put("k", key, {"beauty.exr": b"12345"})["files"] == {"beauty.exr": 5}  # stored anew
    assert (d / "beauty.exr").read_bytes() == b"12345"
    assert [q.name for q in d.parent.iterdir()] == [key]  # no private folder left beside it


def test_put_keeps_a_finished_entry(tmp_path):
    store = cache.Store(tmp_path)
    key = cache.make_key("k", v=2)
    first = store.put("k", key, {"a.png": b"first"}, {"seconds": 1.0})
    second = store.put("k", key, {"a.png": b"other"}, {"seconds": 2.0})  # a second run storing the same entry
    assert second["seconds"] == 1.0 and second["created"] == first["created"]
    assert (Path(second["dir"]) / "a.png").read_bytes() == b"first"
    (Path(first["dir"]) / cache.MANIFEST).unlink()  # control: without its manifest the entry is not one
    assert store.get("k", key) is None


def test_atomic_json_is_strict_and_leaves_no_temp(tmp_path):
    p = cache.atomic_write_json(tmp_path / "r.json", {"a": float("inf"), "b": [float("nan"), 1.0]})
    assert json.loads(p.read_text()) == {"a": None, "b": [None, 1.0]}
    assert [q.name for q in tmp_path.iterdir()] == ["r.json"]


def test_code_version_ignores_bytecode(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "a.py").write_text("X = 1\n")
    v1 = cache.code_version(pkg)
    (pkg / "__pycache__").mkdir()
    (pkg / "__pycache__" / "a.cpython-311.pyc").write_bytes(b"\0compiled")
    assert cache.code_version(pkg) == v1  # an import must not invalidate the cache
    (pkg / "a.py").write_text("X = 2\n")
    assert cache.code_version(pkg) != v1


def test_link_or_copy_redoes_only_what_changed(tmp_path):
    src = tmp_path / "cache" / "a.png"
    src.parent.mkdir()
    src.write_bytes(b"one")
    link, copy = tmp_path / "out" / "l.png", tmp_path / "out" / "c.png"
    cache.link_or_copy(src, link)
    cache.link_or_copy(src, copy, link=False)
    assert link.stat().st_ino == src.stat().st_ino and copy.stat().st_ino != src.stat().st_ino
    ino_copy = copy.stat().st_ino
    # an unchanged re-run: the same link, the same copy (not written again)
    cache.link_or_copy(src, link)
    cache.link_or_copy(src, copy, link=False)
    assert link.stat().st_ino == src.stat().st_ino and copy.stat().st_ino == ino_copy
    # a copy edited under --out is copied again; a link that became another file is relinked
    copy.write_bytes(b"edited")
    link.unlink()
    link.write_bytes(b"one")
    cache.link_or_copy(src, copy, link=False)
    cache.link_or_copy(src, link)
    assert copy.read_bytes() == b"one" and link.stat().st_ino == src.stat().st_ino
    # a new cache entry at the same path (another inode, same size): both follow it
    src.unlink()
    src.write_bytes(b"two")
    os.utime(src, ns=(0, 12345))
    cache.link_or_copy(src, link)
    cache.link_or_copy(src, copy, link=False)
    assert link.read_bytes() == b"two" and copy.read_bytes() == b"two"
    # link=False never leaves a hard link into the cache (a person may edit the file there)
    os.unlink(copy)
    os.link(src, copy)
    cache.link_or_copy(src, copy, link=False)
    assert copy.stat().st_ino != src.stat().st_ino and copy.read_bytes() == b"two"
