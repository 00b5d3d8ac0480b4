"""Lights that today's comparison measured wrongly (Fidelity III): POV-Ray's 16-bit scale taken from
the image instead of the lights' bound (and bracketed where the image is bright), lights in the plane
of a visible surface, and more sub-lights than Cycles' shader stack holds. Synthetic files from
tests/pipeline/make_light_classes_blend.py, each through ``phong-approx run`` with a positive control."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from phong_pipeline.workers import povray

from tests.pipeline import suite

WIDTH = 160


def _run(blend, out, *flags, timeout=900):
    p = subprocess.run([str(suite.REPO / ".venv" / "bin" / "phong-approx"), "run", "--blend", str(blend),
                        "--methods", "exact", "--resolution", str(WIDTH), "--out", str(out),
                        "--cache", str(out / "cache"), "--jobs", "1", "--no-report", "--quiet", *flags],
                       capture_output=True, text=True, timeout=timeout, env=suite.child_env(), cwd=suite.REPO)
    res = json.loads((out / "results.json").read_text()) if (out / "results.json").is_file() else None
    return p, res


def _records(res) -> dict:
    return {r["pass"]: r for r in res["records"] if r["method"] == "exact"}


# --- the 16-bit scale, without Blender ----------------------------------------------------------

def _stored(v, s):
    """``v`` as POV-Ray's 16-bit PNG at scale ``s`` stores it, read back (clipped at s)."""
    return np.round(np.clip(v / s, 0.0, 1.0) * 65535.0) / 65535.0 * s


def test_the_images_own_scale_replaces_a_far_bound():
    """Bright lights elsewhere: the bound S = 60 over an image below 0.67. The plan takes one
    exposure just above the image's maximum; stored so, the image differs from the truth by its
    floor, ~90 times below the bound's (independently: rounding simulated here)."""
    rng = np.random.default_rng(3)
    truth = rng.uniform(0.0, 0.67, (60, 80, 3))
    truth[:10] = 0.0  # background
    first = _stored(truth, 60.0)
    plan = povray.exposure_plan(first, 60.0)
    assert len(plan) == 1 and 0.67 < plan[0] < 0.68
    merged = povray.merge_all([(first, 60.0), (_stored(truth, plan[0]), plan[0])])
    got = float(np.mean(np.abs(merged - truth)))
    old = float(np.mean(np.abs(first - truth)))
    assert got == pytest.approx(povray.quantisation_floor(merged, [60.0, plan[0]]), rel=0.05)
    assert old == pytest.approx(povray.quantisation_floor(first, 60.0), rel=0.05)
    assert old > 50 * got and old > 1e-4 > 20 * got
    # the control of the cost: a bound of 1 over an image of 0.35 already leaves ~1e-6, below the
    # goal: no second POV-Ray run
    assert povray.exposure_plan(_stored(truth * 0.5, 1.0), 1.0) == []


def test_a_bright_image_gets_bracketed_exposures():
    """An image itself bright (a highlight of 40 over a field of 0.03 to 5): one exposure at its
    maximum leaves 40/65535/4 ≈ 1.5e-4 per value; brighter brackets take the field, the merged
    floor (and the measured error, rounding simulated here) falls more than 8-fold, to about the
    goal; the highlight, clipped in the brackets, comes from the coarser exposure."""
    rng = np.random.default_rng(4)
    truth = np.repeat(10.0 ** rng.uniform(-1.5, 0.7, (60, 80, 1)), 3, axis=2) * [1.0, 0.8, 0.6]
    truth[20:24, 30:34] = 40.0
    s = 45.0
    first = _stored(truth, s)
    plan = povray.exposure_plan(first, s)
    assert 2 <= len(plan) <= povray.MAX_EXPOSURES
    assert plan == sorted(plan, reverse=True) and plan[0] < s
    merged = povray.merge_all([(first, s), *((_stored(truth, sc), sc) for sc in plan)])
    err = float(np.mean(np.abs(merged - truth)))
    floor = povray.quantisation_floor(merged, [s, *plan])
    assert povray.quantisation_floor(first, s) > 1e-4 > 8 * floor
    assert err == pytest.approx(floor, rel=0.1)
    assert floor < 1.5 * povray.FLOOR_GOAL
    assert np.abs(merged[20:24, 30:34] - 40.0).max() < s / 65535  # the highlight from the base


def test_the_floor_of_a_mask_counts_only_its_pixels():
    img = np.zeros((4, 4, 3))
    img[:2] = 0.5
    mask = np.zeros((4, 4), bool)
    mask[:2] = True
    assert povray.quantisation_floor(img, 2.0, mask) == pytest.approx(2.0 / 65535 / 4)
    assert povray.quantisation_floor(img, 2.0) == pytest.approx(2.0 / 65535 / 4 / 2)
    assert povray.quantisation_floor(img, [2.0, 1.0]) == pytest.approx(1.0 / 65535 / 4 / 2)


# --- class 7 through the pipeline ---------------------------------------------------------------

@pytest.fixture(scope="module")
def bright(tmp_path_factory):
    d = tmp_path_factory.mktemp("bright-sum")
    blend = d / "bright-sum.blend"
    suite.run_script(suite.HERE / "make_light_classes_blend.py", "bright-sum", blend)
    return {"fixed": _run(blend, d / "image"), "old": _run(blend, d / "bound", "--povray-scale", "bound")}


def test_strong_lights_aimed_elsewhere_leave_the_shading_at_cycles_noise(bright):
    p, res = bright["fixed"]
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert res["baseline_ok"] and res["settings"]["povray_scale"] == "image"
    for name, r in _records(res).items():
        assert r["shading_mean_abs"] <= 2e-5, name
        assert r["quant_floor"] is not None and r["quant_floor"] <= 1e-5, name
    assert "16-bit floor" in p.stdout  # beside the shading figure on the console


def test_positive_control_the_bound_scale_sits_at_its_floor_and_fails(bright):
    p, res = bright["old"]
    assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
    assert not res["baseline_ok"]
    beauty = _records(res)["beauty"]
    assert beauty["shading_mean_abs"] > 1e-4
    # the whole error is the 16-bit steps of a scale ~60 times the image
    assert beauty["shading_mean_abs"] == pytest.approx(beauty["quant_floor"], rel=0.1)
    assert beauty["quant_floor"] > 20 * _records(bright["fixed"][1])["beauty"]["quant_floor"]


# --- class 8: a light in the plane of a visible surface ------------------------------------------

def test_a_light_in_a_plane_is_found_and_a_terminator_is_not():
    """A tilted plane holding a point light: every pixel's |N·L| is rounding noise; a sphere lit by
    the same light: only its terminator comes near 0, too few pixels to be a plane (computed here
    from the geometry, independently of the code's formula)."""
    from phong_approx.core import grazing

    h, w = 40, 60
    n = np.array([0.2, -0.3, 0.9])
    n /= np.linalg.norm(n)
    u = np.cross(n, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    a, b = np.meshgrid(np.linspace(-2, 2, w), np.linspace(-2, 2, h))
    pos = a[..., None] * u + b[..., None] * v + np.array([0.1, 0.2, 0.3])
    light_in = {"name": "Glow", "location": list(0.7 * u - 0.4 * v + [0.1, 0.2, 0.3])}
    light_off = {"name": "Key", "location": list(0.7 * u + 0.5 * n + [0.1, 0.2, 0.3])}
    normal = np.broadcast_to(n, pos.shape).astype(np.float32)
    ids = np.full((h, w), 3)
    ids[:5] = 0
    got = grazing.in_plane(normal, pos.astype(np.float32), ids, [light_off, light_in], {3: "Floor"})
    assert [(g["light"], g["object"]) for g in got] == [("Glow", "Floor")]
    assert got[0]["pixels"] == np.count_nonzero(ids)
    nl = grazing.min_abs_nl(normal, pos.astype(np.float32), [light_off, light_in], ids != 0)
    assert np.all(nl[ids != 0] < 1e-5) and np.all(nl[ids == 0] == 1.0)
    assert "'Glow'" in grazing.warning(got[0]) and "'Floor'" in grazing.warning(got[0])
    # the control: a sphere (normals = positions) lit by a light at 3 units: its terminator only
    t, p = np.meshgrid(np.linspace(0, np.pi, 200), np.linspace(0, 2 * np.pi, 300))
    sph = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)
    far = {"name": "Lamp", "location": [3.0, 0.0, 0.0]}
    assert grazing.in_plane(sph, sph, np.ones(sph.shape[:2], int), [far], {1: "Ball"}) == []


@pytest.fixture(scope="module")
def in_plane(tmp_path_factory):
    d = tmp_path_factory.mktemp("in-plane")
    out = {}
    for kind in ("in-plane", "in-plane-off"):
        blend = d / f"{kind}.blend"
        suite.run_script(suite.HERE / "make_light_classes_blend.py", kind, blend)
        out[kind] = _run(blend, d / kind)
    return out


def test_a_light_in_a_planes_surface_is_named_and_its_pixels_left_out(in_plane):
    p, res = in_plane["in-plane"]
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert res["baseline_ok"]
    said = [w for w in res["scenes"][0]["warnings"] if "lies in the plane" in w]
    assert len(said) == 1 and "light 'Glow'" in said[0] and "object 'Floor'" in said[0], said
    for name, r in _records(res).items():
        assert r["nl_left_out"] > 0.5, name  # the floor fills most of the frame
        assert r["shading_mean_abs"] <= 1e-4 and r["shading_fail_fraction"] <= 0.002, name
        # positive control: without leaving them out (the full frame: no coverage mismatch here)
        # the rounding of N·L decides the highlight, and the figure fails
        assert r["coverage_mismatch"] == 0
        assert r["mean_abs"] > 1e-2 and r["fail_fraction"] > 0.1, name


def test_control_the_light_lifted_off_the_plane_is_not_warned_of(in_plane):
    p, res = in_plane["in-plane-off"]
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert res["baseline_ok"]
    assert not [w for w in res["scenes"][0]["warnings"] if "lies in the plane" in w]
    for name, r in _records(res).items():
        assert r["nl_left_out"] < 0.01, name
        assert r["mean_abs"] <= 1e-4 and r["fail_fraction"] <= 0.002, name


# --- class 9: more sub-lights than Cycles' shader stack holds --------------------------------------

@pytest.fixture(scope="module")
def many_points(tmp_path_factory):
    d = tmp_path_factory.mktemp("many-points")
    blend = d / "many-points.blend"
    suite.run_script(suite.HERE / "make_light_classes_blend.py", "many-points", blend)
    return {"batched": _run(blend, d / "batched"), "off": _run(blend, d / "off", "--no-light-batches")}


def test_seventy_point_lights_render_in_batches_and_the_baseline_holds(many_points):
    """The sum of the batches is POV-Ray's one render of all 70 lights (the ambient term, 0.1 of
    each material, counted once: in every batch it would be off by 0.06 × the extra batches)."""
    p, res = many_points["batched"]
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert res["baseline_ok"]
    assert res["scenes"][0]["compared"]["sub_lights"] == 70
    k = res["scenes"][0]["light_batches"]
    assert k > 1
    said = [w for w in res["scenes"][0]["warnings"] if "batches" in w]
    assert len(said) == 1 and f"{k} batches" in said[0] and "70 sub-lights" in said[0], said
    assert f"rendered in {k} batches" in p.stdout  # the cost on the console
    for name, r in _records(res).items():
        assert r["light_batches"] == k, name
        assert r["shading_mean_abs"] <= 1e-4 and r["fail_fraction"] <= 0.002, name


def test_positive_control_without_batches_the_shader_runs_out_of_stack(many_points):
    p, res = many_points["off"]
    assert p.returncode == 1, p.stdout[-3000:] + p.stderr[-3000:]
    assert not res["baseline_ok"]
    recs = _records(res)
    assert all(r["status"] == "error" and "out of SVM stack" in r["message"] for r in recs.values()), recs
