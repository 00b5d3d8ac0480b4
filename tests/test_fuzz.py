"""Fuzz: the SDL exporter's inputs and `phong-approx eval`'s arguments (fixed seeds, a few seconds).

Every case ends in a clean result or a clean error, never a traceback:

* exporter: names from a hostile alphabet (up to 1,000 characters), material and light values NaN,
  ±inf, negative, huge, tiny; meshes with zero-area triangles, zero/NaN normals, no vertices, indices
  out of range. Either :class:`export_pov.ExportError` (naming what is wrong) or SDL that POV-Ray
  parses and renders as the contract's formula (the quad's analytic image with n clamped to N_MIN,
  what Blender's node groups compute), to its 16-bit quantisation;
* `eval`: random methods, n and cosines (numbers, nan, inf, junk, missing): exit 0 with finite JSON
  values in [0, 1], or exit 2 with a one-line ``error:`` message.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import subprocess

import numpy as np
import pytest
from phong_approx.core import export_pov, models
from phong_pipeline import cli
from phong_pipeline.workers import povray

from tests.pipeline import synthetic

HOSTILE = list("\"'{}#;/*\\<>\n\r\t\x00\x01\x1b\x7f\x85") + ["\u2028", "\u0436", "\u7403", "\U0001f642", "//",
                                                            "/*", "*/", "#include", "#declare", " "]
VALUES = [float("nan"), float("inf"), -float("inf"), -1.0, 0.0, 1e-300, 5e-324, 1e300, -1e6, 0.5, 2.0, 1e6]
W, H = 10, 8
N_EXPORT_CASES = 48


def _name(rng) -> str:
    k = int(rng.choice([0, 1, 5, 40, 1000]))
    return "".join(HOSTILE[i] for i in rng.integers(0, len(HOSTILE), k))


def _case(rng) -> tuple[dict, list[str]]:
    """A mutated quad scene and what was done to it."""
    d = synthetic.quad_objects(lights=[
        {"name": "Key", "type": "POINT", "location": [0.6, 0.4, 3.0], "color": [0.6, 0.5, 0.4]},
        {"name": "Sun", "type": "SUN", "direction": (np.array([-0.3, 0.2, 1.0]) / np.linalg.norm([-0.3, 0.2, 1.0])).tolist(),
         "color": [0.2, 0.3, 0.35]}])
    d = copy.deepcopy(d)
    did = []
    d["scene"], d["source"], d["camera"]["name"] = _name(rng), _name(rng), _name(rng)
    d["objects"][0]["name"], d["materials"][0]["name"] = _name(rng), _name(rng)
    for li in d["lights"]:
        li["name"] = _name(rng)
    m, o = d["materials"][0], d["objects"][0]
    for _ in range(int(rng.integers(0, 3))):
        what = str(rng.choice(["ambient", "diffuse", "phong", "phong_size", "pigment", "light", "mesh"]))
        v = float(rng.choice(VALUES))
        if what == "pigment":
            m["pigment"][int(rng.integers(0, 3))] = v
        elif what == "light":
            li = d["lights"][int(rng.integers(0, 2))]
            key = str(rng.choice(["color", "location" if li["type"] == "POINT" else "direction"]))
            li[key] = list(li[key])
            li[key][int(rng.integers(0, 3))] = v
            what = f"light {key}"
        elif what == "mesh":
            kind = str(rng.choice(["zero-area", "zero normal", "nan normal", "no vertices", "bad index",
                                   "nan vertex"]))
            o["vertices"] = np.array(o["vertices"], dtype=np.float64)
            if kind == "zero-area":  # a third triangle with two equal corners
                o["faces"] = np.vstack([o["faces"], [[0, 0, 1]]]).astype(np.int32)
                o["normal_indices"] = np.vstack([o["normal_indices"], [[0, 0, 0]]]).astype(np.int32)
                o["material"] = np.append(o["material"], 0).astype(np.int32)
                o["smooth"] = np.append(o["smooth"], False)
            elif kind == "zero normal":
                o["normals"] = np.zeros((1, 3))
            elif kind == "nan normal":
                o["normals"] = np.array([[np.nan, 0.0, 1.0]])
            elif kind == "no vertices":
                o["vertices"] = np.zeros((0, 3))
                if rng.random() < 0.5:  # with no faces either: nothing to render
                    o["faces"] = np.zeros((0, 3), np.int32)
                    o["normal_indices"] = np.zeros((0, 3), np.int32)
                    o["material"] = np.zeros(0, np.int32)
                    o["smooth"] = np.zeros(0, bool)
            elif kind == "bad index":
                o["faces"] = o["faces"].copy()
                o["faces"][0, 0] = 7
            else:
                o["vertices"][1, 2] = v if not math.isfinite(v) else float("nan")
            what = f"mesh {kind}"
        else:
            m[what] = v
        did.append(f"{what}={v!r}")
    return d, did


def _expected(d):
    """The contract's image of the quad: POV-Ray's formula with n clamped as the node groups clamp it."""
    dd = copy.deepcopy(d)
    dd["materials"][0]["phong_size"] = max(dd["materials"][0]["phong_size"], export_pov.N_MIN)
    org, dirs = export_pov.pixel_rays(dd["camera"], W, H)
    with np.errstate(over="ignore", invalid="ignore"):  # lights 1e300 away
        return synthetic.analytic(dd, org, dirs, "beauty")


@pytest.mark.povray
def test_fuzz_the_exporter(tmp_path):
    rng = np.random.default_rng(20261214)
    outcomes = {"rendered": 0, "refused": 0}
    for i in range(N_EXPORT_CASES):
        d, did = _case(rng)
        job = tmp_path / f"case{i}"
        try:
            export_pov.write_pov(synthetic.doc(d), job, "beauty", W, H)
        except export_pov.ExportError as e:
            msg = str(e)
            assert "\n" not in msg and len(msg) < 400, (did, msg)  # one readable line
            outcomes["refused"] += 1
            continue
        sdl = (job / "beauty.pov").read_text()
        assert sdl.isascii(), did
        r = povray.render(job / "beauty.ini")
        assert r["ok"], (did, r["message"])
        img = povray.load_image(r["image"])
        assert np.isfinite(img).all(), did
        o = d["objects"][0]
        if len(o["vertices"]) == 0:  # nothing left to draw: black
            assert np.all(img == 0), did
        else:
            want, inside = _expected(d)
            step = export_pov.pass_scale(d, "beauty") / 65535
            assert np.abs(img[inside] - want[inside]).max() <= 2 * step + 5e-5 * max(1.0, np.abs(want).max()), did
            assert np.all(img[~inside] == 0), did
        outcomes["rendered"] += 1
    # both outcomes are exercised, so the fuzz tests each path
    assert outcomes["rendered"] >= 10 and outcomes["refused"] >= 10, outcomes


def _eval_args(rng) -> list[str]:
    good = ["0", "1", "-1", "0.5", "1e-300", "5e-324", "-0", "0.999999", "-0.25", "1e-8"]
    bad = ["1e300", "nan", "inf", "-inf", "2", "-1.0000001", "x", "", "0x10", "\u0661", "--", "1e999"]

    def number(n_ok):
        return str(rng.choice(n_ok if rng.random() < 0.85 else bad))

    args = ["eval"]
    if rng.random() < 0.97:
        args += ["--method", str(rng.choice(list(models.METHODS) if rng.random() < 0.9 else
                                            ["", "EXACT", "exact ", "\u0436", "../x"]))]
    if rng.random() < 0.97:
        args += ["--n", number(["20", "1000", "0.001", "1", "1e-300", "5e-324", "1e300", "0.5"])]
    if rng.random() < 0.97:
        args += ["--cos", *[number(good) for _ in range(int(rng.integers(0, 5)))]]
    return args


def test_fuzz_eval_arguments():
    rng = np.random.default_rng(11)
    codes = {0: 0, 2: 0}
    for _ in range(300):
        args = _eval_args(rng)
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = cli.main(args)
            except SystemExit as e:  # argparse's own usage errors
                code = e.code
        assert code in (0, 2), (args, code, err.getvalue())
        assert "Traceback" not in err.getvalue(), args
        if code == 0:
            d = json.loads(out.getvalue(), parse_constant=lambda c, a=args: pytest.fail(f"{a}: {c} in JSON"))
            assert all(math.isfinite(v) and -1e-12 <= v <= 1 + 1e-12 for v in d["values"]), (args, d)
            assert len(d["values"]) == len(d["cos"])
        else:
            assert "error:" in err.getvalue(), (args, err.getvalue())
        codes[code] += 1
    assert codes[0] >= 30 and codes[2] >= 30, codes


@pytest.mark.parametrize("args", [
    ["eval", "--method", "lyon", "--n", "nan", "--cos", "0.5"],
    ["eval", "--method", "\u0436\n#x", "--n", "3", "--cos", "0.5"],
    ["eval", "--method", "romanyuk", "--n", "1e300", "--cos", "1", "-1", "5e-324"],
])
def test_eval_in_a_real_process_never_prints_a_traceback(args):
    p = subprocess.run([str(cli_exe()), *args], capture_output=True, text=True, timeout=120)
    assert p.returncode in (0, 2) and "Traceback" not in p.stderr, p.stderr


def cli_exe():
    from tests.run.cli import EXE

    return EXE


@pytest.mark.parametrize("where,value,needle", [
    ("material phong", float("nan"), "material 'Quad' phong"),
    ("material ambient", -0.1, "material 'Quad' ambient"),
    ("light color", float("inf"), "light 'Key' color"),
    ("object vertex", float("nan"), "object 'Quad' vertices"),
    ("object normal", 0.0, "object 'Quad': a zero-length normal"),
    ("camera lens", 0.0, "camera 'Camera': lens must be positive"),
    ("camera sensor_width", 0.0, "camera 'Camera': sensor_width must be positive"),
    ("camera pixel_aspect_y", -1.0, "camera 'Camera': pixel_aspect_y must be positive"),
])
def test_bad_values_are_refused_naming_the_culprit(tmp_path, where, value, needle):
    d = synthetic.quad_objects()
    if where == "material phong":
        d["materials"][0]["phong"] = value
    elif where == "material ambient":
        d["materials"][0]["ambient"] = value
    elif where == "light color":
        d["lights"][0]["color"] = [1.0, value, 1.0]
    elif where == "object vertex":
        d["objects"][0]["vertices"] = np.array(d["objects"][0]["vertices"], dtype=np.float64)
        d["objects"][0]["vertices"][2, 0] = value
    elif where == "object normal":
        d["objects"][0]["normals"] = np.zeros((1, 3))
    else:
        d["camera"][where.split()[1]] = value
    with pytest.raises(export_pov.ExportError) as e:
        export_pov.write_pov(synthetic.doc(d), tmp_path, "beauty", W, H)
    assert needle in str(e.value)
    assert not (tmp_path / "beauty.pov").exists()  # nothing half-written


@pytest.mark.povray
@pytest.mark.parametrize("kind", ["no vertices", "only zero-area triangles"])
def test_objects_with_nothing_to_draw_are_left_out(tmp_path, kind):
    d = synthetic.quad_objects()
    o = d["objects"][0]
    if kind == "no vertices":
        o.update(vertices=np.zeros((0, 3)), faces=np.zeros((0, 3), np.int32),
                 normal_indices=np.zeros((0, 3), np.int32), material=np.zeros(0, np.int32), smooth=np.zeros(0, bool))
    else:
        o["faces"] = np.array([[0, 0, 1], [2, 2, 2]], np.int32)
    export_pov.write_pov(synthetic.doc(d), tmp_path, "beauty", W, H)
    assert "mesh2" not in (tmp_path / "beauty.pov").read_text()
    r = povray.render(tmp_path / "beauty.ini")
    assert r["ok"], r["message"]
    assert np.all(povray.load_image(r["image"]) == 0)
