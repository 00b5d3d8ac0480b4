"""Pure parts of issue 9: the automatic camera's fit, the coverage comparison, POV-Ray's id pass."""

from __future__ import annotations

import numpy as np
import pytest
from phong_approx.blender import auto_frame
from phong_approx.core import coverage, export_pov
from phong_pipeline.workers import povray

from tests.pipeline import synthetic


def _project(fit, corners, aspect):
    """Corners in frame coordinates: x, y in [-1, 1] at the frame's edges (sensor fit AUTO)."""
    m = fit["matrix"]
    q = (np.asarray(corners) - m[:3, 3]) @ m[:3, :3]
    depth = -q[:, 2]
    hw, hh = auto_frame.half_frame(aspect)
    return q[:, 0] / depth / hw, q[:, 1] / depth / hh, depth


BOXES = {
    "cube": np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float),
    "flat-wide": np.array([[x, y, z] for x in (-5, 7) for y in (2, 3) for z in (0, 0.2)], float),
    "tall-offset": np.array([[x, y, z] for x in (10, 10.5) for y in (-3, -2.5) for z in (0, 6)], float),
}


@pytest.mark.parametrize("aspect", [16 / 9, 1.0, 9 / 16])
@pytest.mark.parametrize("box", list(BOXES))
def test_automatic_camera_frames_the_box(box, aspect):
    """Every corner lands inside the frame, within MARGIN, and the box fills it (one corner at the
    margin): the camera is as close as it can be, in front of everything, with the box in its clip range."""
    corners = BOXES[box]
    fit = auto_frame.fit_camera(corners, aspect)
    x, y, depth = _project(fit, corners, aspect)
    assert depth.min() > fit["clip_start"] and depth.max() < fit["clip_end"]
    extent = max(np.abs(x).max(), np.abs(y).max())
    assert extent == pytest.approx(auto_frame.MARGIN, abs=1e-9)
    # three-quarter view: the camera sits front-right-above the box centre
    off = fit["matrix"][:3, 3] - corners.mean(axis=0)
    assert off[0] > 0 and off[1] < 0 and off[2] > 0
    # positive control: half the distance puts a corner outside the frame
    near = dict(fit, matrix=fit["matrix"].copy())
    near["matrix"][:3, 3] = corners.mean(axis=0) + 0.5 * off
    x2, y2, _ = _project(near, corners, aspect)
    assert max(np.abs(x2).max(), np.abs(y2).max()) > 1.0


def test_automatic_camera_survives_a_point():
    fit = auto_frame.fit_camera(np.zeros((8, 3)), 1.5)
    assert np.isfinite(fit["matrix"]).all() and fit["distance"] > 0


def test_coverage_counts_each_kind_and_masks_shading():
    ref = np.array([[0, 1, 1, 2], [0, 1, 2, 2]])
    test = np.array([[0, 1, 0, 2], [3, 1, 1, 2]])
    c = coverage.coverage(ref, test)
    assert (c["ref_only"], c["test_only"], c["different"], c["n_mismatch"]) == (1, 1, 1, 3)
    assert c["coverage_mismatch"] == pytest.approx(3 / 8)
    assert c["hit_fraction"] == pytest.approx(6 / 8)
    a = np.zeros((2, 4, 3))
    b = a.copy()
    b[~c["mask"]] = 0.5  # big errors only where the ids disagree
    b[0, 1] = 1e-5
    sh = coverage.shading_on(a, b, c["mask"])
    assert sh["pixels"] == 5 and sh["max_abs"] == pytest.approx(1e-5)
    assert sh["mean_abs"] == pytest.approx(1e-5 / 5)
    parts = coverage.baseline_parts(a, b, ref, test)
    assert parts["shading"]["ok"] and not parts["coverage"]["ok"] and not parts["ok"]


def test_duplicate_objects_count_as_one():
    """Coincident duplicates (scene_data.same_geometry, keys as in JSON) are one object; others not."""
    ref = np.array([[5, 5, 4]])
    test = np.array([[8, 13, 9]])
    same = {"8": 5, "13": 5}
    c = coverage.coverage(ref, test, same)
    assert c["n_mismatch"] == 1 and c["different"] == 1
    assert coverage.coverage(ref, test)["n_mismatch"] == 3


def test_decode_refuses_filtered_ids():
    assert coverage.decode_ids(np.array([[[2.0]], [[3.0000001]]])).ravel().tolist() == [2, 3]
    with pytest.raises(ValueError, match="not an id image"):
        coverage.decode_ids(np.array([[2.5]]))


@pytest.mark.povray
def test_povray_id_pass_holds_exact_ids(tmp_path):
    """POV-Ray's id pass: the object's id exactly (16-bit PNG) where the quad is, 0 elsewhere;
    lights and finish do not leak into it."""
    data = synthetic.quad_objects(cam=synthetic.camera(lens=20.0, tilt_deg=10.0))
    data["objects"][0]["object_id"] = 12345
    data = synthetic.doc(data)
    job = export_pov.write_pov(data, tmp_path, export_pov.ID_PASS, 40, 30)
    assert job["scale"] == 1.0
    sdl = job["pov"].read_text()
    assert "light_source" not in sdl and "texture_list" not in sdl
    r = povray.render(job["ini"], pass_name=export_pov.ID_PASS)
    assert r["ok"], r["message"]
    ids = coverage.decode_ids(povray.load_image(r["image"]), coverage.ID_SCALE)
    org, dirs = export_pov.pixel_rays(data["camera"], 40, 30)
    _val, inside = synthetic.analytic(data, org, dirs)
    assert set(np.unique(ids)) == {0, 12345}
    assert np.array_equal(ids == 12345, inside)


def test_names_cannot_write_sdl(tmp_path):
    """A name with a newline stays inside its // comment (positive control: the raw name would
    start a new SDL line)."""
    evil = "Quad\n#include \"/etc/passwd\"\nsphere { 0, 1 }"
    data = synthetic.quad_objects()
    data["objects"][0]["name"] = evil
    data = synthetic.doc(data)
    data["lights"][0]["name"] = evil
    data["source"] = evil
    for p in (*export_pov.PASSES, export_pov.ID_PASS):
        sdl = export_pov.write_pov(data, tmp_path / p, p, 8, 8)["pov"].read_text()
        assert "#include" not in "\n".join(ln for ln in sdl.splitlines() if not ln.lstrip().startswith("//")
                                          and "//" not in ln)
        assert not any(ln.startswith("#include") or ln.startswith("sphere") for ln in sdl.splitlines())
    assert "\n" in evil and export_pov.sdl_comment(evil).count("\n") == 0


def test_merge_exposures_keeps_clipped_pixels_from_the_base(tmp_path):
    """The k-times-brighter job has scale S/k and its own files; merged, unclipped pixels come from
    it and clipped ones (saturated at S/k) from the base render."""
    data = synthetic.quad_scene(cam=synthetic.camera(lens=20.0))
    base = export_pov.write_pov(data, tmp_path, "beauty", 8, 8)
    bright = export_pov.write_pov(data, tmp_path, "beauty", 8, 8, exposure=4)
    assert bright["ini"].name == "beauty-x4.ini" and bright["scale"] == pytest.approx(base["scale"] / 4)
    s = bright["scale"]
    hi = np.array([[[0.2, 0.2, 0.2], [3.0 * s, 0.1, 0.1]]], np.float32)
    lo = np.array([[[0.2001, 0.2001, 0.2001], [s, 0.1001, 0.1001]]], np.float32)  # second pixel clipped
    m = povray.merge_exposures(hi, lo, s)
    assert m[0, 0].tolist() == pytest.approx(lo[0, 0].tolist()) and m[0, 1].tolist() == pytest.approx(hi[0, 1].tolist())
    with pytest.raises(ValueError):
        export_pov.write_pov(data, tmp_path, export_pov.ID_PASS, 8, 8, exposure=2)


def test_quantisation_floor_is_what_rounding_adds():
    """A random image stored as POV-Ray stores it (round(v/S·65535)) differs from itself by the floor."""
    rng = np.random.default_rng(1)
    s = 20.0
    v = rng.uniform(0, s, (64, 64, 3))
    v[:16] = 0.0  # a black quarter: exact
    q = np.round(v / s * 65535) / 65535 * s
    assert np.mean(np.abs(q - v)) == pytest.approx(povray.quantisation_floor(v, s), rel=0.03)
