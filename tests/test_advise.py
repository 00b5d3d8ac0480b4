"""`phong-approx advise`: the cheapest method for each material of a scene, checked against formulas.

Unit tests: the usage errors (named option or file, exit 2, nothing rendered) and the material split's
p99 against numpy. Then real runs (Blender, POV-Ray) of a synthetic file (tests/pipeline/make_advise_blend.py):
a rough sphere (n = 7.5), a glossy one (n = 312) and a speck of a few pixels, advised over exact, the
spherical Gaussian and Lyon. Each material's measured error is recomputed here from the formulas
(the spherical Gaussian exp((n + 0.775)(t − 1)), Lyon max(0, 1 − n(1 − t)/8)^8, written out here) over
its pixels' cosines and weights (Cycles' t and K passes), its predicted worst error over a dense
grid of angles; the budget is put between the two materials' figures so the choices must differ,
and the expected choice is derived here from those figures and the cost table. The positive control
of "the baseline fails on its pixels": the same file with POV-Ray's reference 1 % dim
(PHONG_APPROX_TEST_DIM_POV) gets no advice on any material.
"""

from __future__ import annotations

import json
import subprocess
import zlib

import numpy as np
import pytest
from phong_approx.core import advice, breakdown
from phong_pipeline import cli

from tests.pipeline import suite
from tests.run.cli import EXE, REPO, run_env
from tests.tiers import PIPELINE, needs

HERE = suite.HERE
RES = "128x85"
METHODS = "exact,spherical-gaussian,lyon"
N = {"Rough": 7.5, "Glossy": 312.0}  # Principled roughness 0.5 and 0.2 (mapping.roughness_to_phong_size)


def sg(t, n):
    return np.exp((n + 0.775) * (t - 1.0))


def lyon(t, n):
    return np.maximum(0.0, 1.0 - n * (1.0 - t) / 8.0) ** 8


FORMULAS = {"spherical-gaussian": sg, "lyon": lyon}


def _dense_worst(f, n):
    t = np.concatenate([np.linspace(0.0, 1.0, 200_001), 1.0 - np.geomspace(1e-12, 1e-3, 20_001)])
    return float(np.max(np.abs(f(t, n) - t**n)))


# --- usage errors: nothing rendered ----------------------------------------------------------------

def _usage(capsys, *argv):
    rc = cli.main(["advise", *argv])
    return rc, capsys.readouterr().err


def test_bad_input_names_the_option_or_file(capsys, tmp_path):
    blend = tmp_path / "x.blend"
    blend.write_bytes(b"BLENDER-v300")
    rc, err = _usage(capsys, "--blend", str(tmp_path / "missing.blend"), "--max-error", "0.01", "--target", "c")
    assert rc == 2 and "--blend" in err and "missing.blend" in err and "no such file" in err
    rc, err = _usage(capsys, "--blend", str(blend), "--max-error", "0.01", "--target", "vulkan")
    assert rc == 2 and "--target 'vulkan'" in err
    for t in advice.table_targets(advice.load_table()):  # the valid targets are listed
        assert t in err
    for bad in ("-1", "nan", "inf"):
        rc, err = _usage(capsys, "--blend", str(blend), "--max-error", bad, "--target", "c")
        assert rc == 2 and "--max-error must be a finite number ≥ 0" in err, (bad, err)
    rc, err = _usage(capsys, "--blend", str(blend), "--max-error", "0.01", "--target", "c", "--min-pixels", "0")
    assert rc == 2 and "--min-pixels" in err
    rc, err = _usage(capsys, "--blend", str(blend), "--max-error", "0.01", "--target", "c", "--cost",
                     str(tmp_path / "none.json"))
    assert rc == 2 and "--cost" in err and "none.json" in err
    # a file that is not a .blend: run's own check names it, before anything renders
    junk = tmp_path / "junk.blend"
    junk.write_bytes(b"not a blend file")
    rc, err = _usage(capsys, "--blend", str(junk), "--max-error", "0.01", "--target", "c", "--out", str(tmp_path / "o"))
    assert rc == 2 and "junk.blend" in err, err
    # positive control: good options get past the checks (to the run, which is not started here)
    from phong_pipeline.commands import advise as cmd

    args = cli.argparse.Namespace(max_error=0.01, min_pixels=64, blend=str(blend))
    cmd.check(args)
    assert cmd.costs("c", "fast_math", None)[0]["exact"] > 0


def test_material_split_p99_and_n():
    rng = np.random.default_rng(3)
    diff = rng.random((6, 8, 3))
    ids = np.ones((6, 8), np.int64)
    mats = np.where(np.arange(8)[None, :] < 3, 11, 22) * np.ones((6, 1), np.int64)
    ids[:, 6:] = 2  # a second object, with material 22 too: the material's pixels span both
    mask = np.ones((6, 8), bool)
    mask[0, 0] = False
    table = {"objects": {}, "materials": {"11": "A", "22": "B"}, "exponents": {"A": 7.5}}
    _, by_m = breakdown.shading_split(diff, ids, mask, table, mats)
    rows = {r["material"]: r for r in by_m}
    worst = diff.max(axis=2)
    for name, mid in (("A", 11), ("B", 22)):
        sel = (mats == mid) & mask
        assert rows[name]["pixels"] == int(sel.sum())
        assert rows[name]["p99_abs"] == pytest.approx(float(np.percentile(worst[sel], 99)), rel=1e-12)
        assert rows[name]["max_abs"] == pytest.approx(float(worst[sel].max()))
    assert rows["A"]["n"] == 7.5 and rows["B"]["n"] is None


# --- real runs --------------------------------------------------------------------------------

@needs(*PIPELINE)
def _advise(*argv, env=None, timeout=900) -> subprocess.CompletedProcess:
    return subprocess.run([str(EXE), "advise", *map(str, argv)], capture_output=True, text=True, timeout=timeout,
                          cwd=REPO, env=env)


def _exr(path) -> dict:
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(path))
    px = np.asarray(buf.get_pixels(oiio.FLOAT), np.float64)
    return {name: px[:, :, i] for i, name in enumerate(buf.spec().channelnames)}


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("advise")
    blend = tmp / "advise.blend"
    suite.run_script(HERE / "make_advise_blend.py", blend)
    out, cache = tmp / "out", tmp / "cache"
    common = ["--blend", blend, "--target", "c", "--methods", METHODS, "--resolution", RES, "--cache", cache, "--json"]
    first = _advise(*common, "--max-error", "1", "--out", out, env=run_env(tmp))
    assert first.returncode == 0, first.stderr[-3000:]
    return {"tmp": tmp, "blend": blend, "out": out, "cache": cache, "common": common, "first": json.loads(first.stdout)}


def _aov(cache, name) -> dict:
    files = sorted(cache.glob(f"blender_aovs/*/*/{name}"))
    assert len(files) == 1, files
    return _exr(files[0])


def _independent(scene) -> dict:
    """{material: {method: max over its pixels of |K·(S(t, n) − t^n)|}} from Cycles' t and K passes."""
    cache, out = scene["cache"], scene["out"]
    t = _aov(cache, "t.exr")["t.0"]
    k = _aov(cache, "K.exr")
    k = np.stack([k[f"K.0.{c}"] for c in "RGB"], axis=-1)
    mats = np.rint(next(iter(_exr(out / "renders" / "advise.blend" / "exact" / "matid.exr").values()))).astype(np.int64)
    got = {}
    for name, n in N.items():
        sel = mats == (zlib.crc32(name.encode()) & (2**23 - 1)) + 1
        tc = np.clip(t[sel], 0.0, 1.0)
        got[name] = {m: float(np.max(k[sel] * np.abs(f(tc, n) - tc**n)[:, None])) for m, f in FORMULAS.items()}
    return got


def test_json_shape_and_measured_errors_match_the_formulas(scene):
    doc = scene["first"]
    assert {"target", "max_error", "metric", "materials", "saving"} <= set(doc)
    assert doc["target"] == "c" and doc["max_error"] == 1.0 and doc["metric"] == "max_abs"
    rows = {r["material"]: r for r in doc["materials"]}
    assert set(rows) == {"Rough", "Glossy", "Speck"}
    for r in rows.values():
        assert {"material", "n", "pixels", "chosen", "methods"} <= set(r)
        assert [m["method"] for m in r["methods"]] == METHODS.split(",")
        for m in r["methods"]:
            assert {"method", "error", "cost"} <= set(m)
    table = {x["id"]: x for x in json.loads(advice.COST_TABLE.read_text())["methods"]}
    want = _independent(scene)
    for name, n in N.items():
        r = rows[name]
        assert r["n"] == pytest.approx(n, rel=1e-6) and r["pixels"] >= 64
        by = {m["method"]: m for m in r["methods"]}
        assert by["exact"]["error"] == 0.0
        for m, f in FORMULAS.items():
            assert by[m]["cost"] == table[m]["c_ns"]
            assert by[m]["error"] == pytest.approx(want[name][m], rel=0.05, abs=1e-5), (name, m)
            assert by[m]["predicted_worst"] == pytest.approx(_dense_worst(f, n), rel=2e-3), (name, m)
    # the figures: the spherical Gaussian is far worse on the rough material, Lyon on the glossy one
    assert want["Rough"]["spherical-gaussian"] > 3 * want["Glossy"]["spherical-gaussian"]
    assert want["Glossy"]["lyon"] > 3 * want["Rough"]["lyon"]
    speck = rows["Speck"]
    assert 0 < speck["pixels"] < 64 and speck["chosen"] is None and speck["reason"].startswith("too small to judge")
    # budget 1: everything fits, so the cheapest on c is chosen; the saving weights each by its pixels
    cheapest = min(FORMULAS, key=lambda m: table[m]["c_ns"])
    assert rows["Rough"]["chosen"] == rows["Glossy"]["chosen"] == cheapest
    px = rows["Rough"]["pixels"] + rows["Glossy"]["pixels"] + speck["pixels"]
    after = (rows["Rough"]["pixels"] + rows["Glossy"]["pixels"]) * table[cheapest]["c_ns"] + \
        speck["pixels"] * table["exact"]["c_ns"]
    assert doc["saving"]["before"] == pytest.approx(px * table["exact"]["c_ns"])
    assert doc["saving"]["after"] == pytest.approx(after)
    assert (scene["out"] / "advice.json").is_file() and (scene["out"] / "results.json").is_file()
    page = (scene["out"] / "advice" / "index.html").read_text()
    for name in rows:
        assert f"<h2>{name}</h2>" in page
    assert rows["Rough"]["heatmap"] and (scene["out"] / rows["Rough"]["heatmap"]).is_file()


def test_the_choices_differ_by_material(scene):
    want = _independent(scene)
    # a budget between the figures: Lyon fits the rough one only, the Gaussian the glossy one only
    lo = max(want["Rough"]["lyon"], want["Glossy"]["spherical-gaussian"])
    hi = min(want["Rough"]["spherical-gaussian"], want["Glossy"]["lyon"])
    assert lo < hi / 2
    e = float(np.sqrt(lo * hi))
    p = _advise(*scene["common"], "--max-error", e, env=run_env(scene["tmp"]))
    assert p.returncode == 0, p.stderr[-3000:]
    rows = {r["material"]: r for r in json.loads(p.stdout)["materials"]}
    assert rows["Rough"]["chosen"] == "lyon" and rows["Glossy"]["chosen"] == "spherical-gaussian"
    # by the model over every angle (function units): 1e-2 lies between the same figures
    pred = {name: {m: _dense_worst(f, n) for m, f in FORMULAS.items()} for name, n in N.items()}
    assert pred["Rough"]["lyon"] < 1e-2 < pred["Rough"]["spherical-gaussian"]
    assert pred["Glossy"]["spherical-gaussian"] < 1e-2 < pred["Glossy"]["lyon"]
    p = _advise(*scene["common"], "--max-error", "0.01", "--any-view", env=run_env(scene["tmp"]))
    assert p.returncode == 0, p.stderr[-3000:]
    rows = {r["material"]: r for r in json.loads(p.stdout)["materials"]}
    assert rows["Rough"]["chosen"] == "lyon" and rows["Glossy"]["chosen"] == "spherical-gaussian"
    # --min-pixels is the threshold (the speck is advised below it: the positive control of "too small"),
    # and p99 is at most the largest pixel, below it on the rough sphere's Gaussian
    p = _advise(*scene["common"], "--max-error", e, "--metric", "p99_abs", "--min-pixels", "16",
                env=run_env(scene["tmp"]))
    assert p.returncode == 0, p.stderr[-3000:]
    doc = json.loads(p.stdout)
    rows = {r["material"]: r for r in doc["materials"]}
    assert doc["metric"] == "p99_abs" and rows["Speck"]["chosen"] is not None
    first = {r["material"]: {m["method"]: m["error"] for m in r["methods"]} for r in scene["first"]["materials"]}
    for name, r in rows.items():
        for m in r["methods"]:
            assert m["error"] <= first[name][m["method"]] + 1e-12
    assert {m["method"]: m["error"] for m in rows["Rough"]["methods"]}["spherical-gaussian"] < \
        first["Rough"]["spherical-gaussian"]
    # the console: a table, a line per material
    p = _advise(*[a for a in scene["common"] if a != "--json"], "--max-error", e, "--metric", "p99_abs",
                env=run_env(scene["tmp"]))
    assert p.returncode == 0, p.stderr[-3000:]
    lines = p.stdout.splitlines()
    assert any(ln.split()[:1] == ["'Rough'"] for ln in lines) and any("too small to judge" in ln for ln in lines)
    assert "saved" in lines[-1]


def test_a_material_failing_the_baseline_gets_no_advice(scene):
    tmp = scene["tmp"] / "dim"
    tmp.mkdir()
    common = [a if a != scene["cache"] else tmp / "cache" for a in scene["common"]]
    p = _advise(*common, "--max-error", "1", env=run_env(tmp, dim_pov="advise"))
    assert p.returncode == 0, p.stderr[-3000:]
    rows = {r["material"]: r for r in json.loads(p.stdout)["materials"]}
    for name in N:
        assert rows[name]["chosen"] is None, rows[name]
        assert rows[name]["reason"].startswith("the baseline fails on its pixels"), rows[name]["reason"]
    # positive control: the same file and budget with a true reference (the module's first run) is advised
    first = {r["material"]: r for r in scene["first"]["materials"]}
    assert all(first[name]["chosen"] for name in N)
