"""Our FLIP kernel (phong_pipeline.compare.flip_kernel, flipcore.c) gives flip_evaluator.evaluate's maps.

Everything here runs the real flip_evaluator on whole frames beside the kernel: the baseline suite's
render pairs, synthetic pairs with edges on the image border, images smaller than FLIP's filters,
black frames; LDR (linear and sRGB inputs) and HDR with 2 to 5 exposures. The tolerance is 1e-6 on
every map value and on the mean; on this machine (glibc 2.36, gcc 12, flip-evaluator 1.7) the maps
are in fact bit-identical, which the self-check of flip_fast also finds at every load.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import flip_evaluator
import numpy as np
import pytest
from phong_approx.core import compare_metrics
from phong_pipeline.compare import flip as flip_eval
from phong_pipeline.compare import flip_kernel, metrics
from phong_pipeline.workers import povray

from tests.pipeline import suite

TOL = 1e-6


@pytest.fixture(scope="module")
def kernel():
    k = flip_kernel.kernel()
    assert k is not None, flip_kernel.why_not()
    return k


def _nvidia(ref, test, mode, srgb=False, params=None):
    fmap, mean, _ = flip_evaluator.evaluate(np.ascontiguousarray(ref, np.float32), np.ascontiguousarray(test, np.float32),
                                            mode, inputsRGB=srgb, applyMagma=False, parameters=dict(params or {}))
    return np.asarray(fmap, np.float32).reshape(ref.shape[:2]), float(mean)


def _same(k, ref, test, what, counts=(2, 3, 5), linear=True):
    """Kernel and flip_evaluator on the whole pair: LDR (linear and sRGB inputs), HDR at the pair's
    exposures (hdr_exposures) with ``counts`` exposures, or FLIP's own count when ``counts`` is None."""
    lin_r, lin_t = np.clip(ref, 0, 1), np.clip(test, 0, 1)
    cases = [("LDR sRGB", lin_r, lin_t, True, None)] + ([("LDR", lin_r, lin_t, False, None)] if linear else [])
    hr, ht = np.maximum(ref, 0), np.maximum(test, 0)
    own = metrics.hdr_exposures(hr) or {"startExposure": -3.0, "stopExposure": 1.25, "numExposures": 2}
    for n in counts or (own["numExposures"],):
        cases.append((f"HDR×{n}", hr, ht, None, dict(own, numExposures=n)))
    for name, a, b, srgb, p in cases:
        want, want_mean = _nvidia(a, b, "HDR" if p else "LDR", bool(srgb), p)
        got = k.hdr_map(a, b, p) if p else k.ldr_map(a, b, srgb=srgb)
        assert got.shape == want.shape
        assert float(np.abs(got - want).max(initial=0.0)) <= TOL, (what, name)
        assert abs(flip_eval.mean(got) - want_mean) <= TOL, (what, name)


def test_real_render_pairs(kernel):
    out, res = suite.baseline_results()
    n = 0
    for name in res["scenes"]:
        ref = metrics.rgb(povray.load_image(out / name / "pov" / "beauty.png"))
        test = metrics.rgb(metrics.read_image(out / name / "blender" / "beauty.exr"))
        # the pipeline's passes: LDR-FLIP of the sRGB pair, HDR-FLIP at the lit pixels' exposures
        _same(kernel, ref, test, name, counts=None, linear=False)
        bright = np.max(ref, axis=2) > 0.3
        _same(kernel, ref, np.where(bright[..., None], test * 1.25, test).astype(np.float32), f"{name} brighter",
              counts=None, linear=False)
        n += 1
    assert n >= 8


def _edge_pair(h, w, seed):
    """A step edge on the first and last column and row, a gradient, noise, values above 1."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    ref = np.stack([xx / max(w - 1, 1), yy / max(h - 1, 1), np.full((h, w), 0.3, np.float32)], axis=-1)
    ref[:, :1] = 1.8
    ref[-1:, :] = 0.0
    ref[:1, -2:] = 2.5
    test = ref + rng.normal(0, 0.03, ref.shape).astype(np.float32)
    test[:, :2] = 1.8  # the edge moved by a pixel, at the border
    test[-2:, :] = 0.0
    return ref.astype(np.float32), np.maximum(test, 0).astype(np.float32)


@pytest.mark.parametrize("shape", [(40, 56), (23, 31), (9, 30), (5, 7), (2, 3), (1, 1), (1, 25), (30, 1)])
def test_border_edges_and_images_smaller_than_the_filters(kernel, shape):
    assert 2 * kernel.radius + 1 == 21  # shapes below are smaller than the spatial filter
    ref, test = _edge_pair(*shape, seed=sum(shape))
    _same(kernel, ref, test, shape)


def test_black_frames(kernel):
    black = np.zeros((24, 32, 3), np.float32)
    lit = black.copy()
    lit[10:14, 3:9] = 0.6
    p = {"startExposure": -1.0, "stopExposure": 2.0, "numExposures": 4}
    for a, b in ((black, black), (black, lit), (lit, black)):
        for srgb in (False, True):
            want, _ = _nvidia(a, b, "LDR", srgb)
            assert np.array_equal(kernel.ldr_map(a, b, srgb=srgb), want)
        want, _ = _nvidia(a, b, "HDR", params=p)
        assert np.array_equal(kernel.hdr_map(a, b, p), want)
    assert not kernel.ldr_map(black, black).any()


def test_exposures_are_flips(kernel):
    """FLIP's float32 exposure steps, read back from FLIP's own parameters on a grey image."""
    for start, stop, n in ((-1.3, 2.9, 2), (0.1, 0.7, 3), (1.874305060159228, 4.145693726130812, 3), (-5.0, 1.0, 5)):
        got = flip_kernel.exposures({"startExposure": start, "stopExposure": stop, "numExposures": n})
        assert len(got) == n and got[0] == np.float32(start)
        step = np.float32(np.float32(stop) - np.float32(start)) / np.float32(n - 1)
        assert got[-1] == np.float32(np.float32(start) + np.float32(n - 1) * step)


def _tests_of(ref, test):
    """Method-like variants of a Blender render: scaled highlights, a blend, noise."""
    bright = np.max(ref, axis=2, keepdims=True) > 0.3
    return {"blender": test, "brighter": np.where(bright, test * 1.25, test).astype(np.float32),
            "blend": (0.5 * (ref + test)).astype(np.float32), "same": ref.copy(),
            "noisy": np.where(ref > 0, test + np.float32(0.003), 0).astype(np.float32)}


def test_flip_pairs_equals_flip_pair(kernel):
    out, res = suite.baseline_results()
    name = next(iter(res["scenes"]))
    ref = metrics.rgb(povray.load_image(out / name / "pov" / "beauty.png"))
    tests = _tests_of(ref, metrics.rgb(metrics.read_image(out / name / "blender" / "beauty.exr")))
    for passes in (("hdr", "ldr"), ("ldr",), ()):
        many = metrics.flip_pairs(ref, tests, passes)
        threaded = metrics.flip_pairs(ref, tests, passes, threads=2)
        assert list(many) == list(tests)
        for key, t in tests.items():
            one = metrics.flip_pair(ref, t, passes)
            for got in (many[key], threaded[key]):
                assert set(got) == set(one)
                for f, v in one.items():
                    if isinstance(v, np.ndarray):
                        assert np.array_equal(got[f], v), (key, f)
                    else:
                        assert got[f] == v, (key, f)
    assert metrics.flip_pairs(ref, {"same": ref})["same"]["flip_mean"] == 0.0
    with pytest.raises(ValueError, match="sizes differ"):
        metrics.flip_pairs(ref, {"small": ref[:-1]})


def test_forced_nvidia_gives_the_same_values(monkeypatch, kernel):
    ref, test = _edge_pair(60, 80, seed=7)
    test[20:30, 30:50] *= 1.4
    ours = metrics.flip_pair(ref, test)
    calls = []
    real = flip_evaluator.evaluate

    def counted(*a, **kw):  # the real function, counted
        calls.append(a[2])
        return real(*a, **kw)

    monkeypatch.setattr(flip_evaluator, "evaluate", counted)
    assert flip_kernel.available()
    metrics.flip_pair(ref, test)
    assert calls == []  # the kernel computed it
    monkeypatch.setenv(flip_kernel.ENV_KERNEL, "nvidia")
    assert not flip_kernel.available() and "nvidia" in flip_kernel.why_not()
    theirs = metrics.flip_pair(ref, test)
    assert "HDR" in calls and "LDR" in calls
    for key in ("flip_mean", "flip_median", "flip_ldr_mean", "flip_ldr_median"):
        assert abs(ours[key] - theirs[key]) <= TOL, key
    for key in ("map", "ldr_map"):
        assert float(np.abs(ours[key] - theirs[key]).max()) <= TOL, key


def test_self_check_rejects_a_wrong_kernel(monkeypatch, tmp_path):
    """Positive control: the kernel built with another colour exponent (0.7001 for FLIP's 0.7) is
    refused by the self-check, and callers fall back to flip_evaluator."""
    monkeypatch.setenv(flip_kernel.ENV_BUILD_DIR, str(tmp_path))
    wrong = ("FLIPCORE_QC=0.7001f",)
    flip_kernel.forget(wrong)
    lib = tmp_path / f"flipcore-{flip_kernel.build_key(wrong)}.so"
    lib.write_bytes(b"not a library")  # a damaged file is built again (else: an OSError reason)
    assert not flip_kernel.available(wrong)
    assert flip_kernel.why_not(wrong).startswith("self-check: the LDR map differs")
    assert lib.read_bytes()[:4] == b"\x7fELF"
    assert [p.name for p in tmp_path.iterdir()] == [f"flipcore-{flip_kernel.build_key(wrong)}.so"]  # no temporaries


def test_why_not_a_compiler_or_a_compile_error(monkeypatch, tmp_path):
    monkeypatch.setenv(flip_kernel.ENV_BUILD_DIR, str(tmp_path))
    broken = ("FLIPCORE_QC=)",)
    flip_kernel.forget(broken)
    assert not flip_kernel.available(broken)
    assert "compiling flipcore.c failed" in flip_kernel.why_not(broken) and "error" in flip_kernel.why_not(broken)
    assert list(tmp_path.iterdir()) == []  # the temporary output is removed
    nocc = ("FLIPCORE_UNUSED=1",)
    flip_kernel.forget(nocc)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    assert not flip_kernel.available(nocc) and flip_kernel.why_not(nocc).startswith("no C compiler")


def test_unwritable_build_folder_falls_back_to_a_user_temp_folder(monkeypatch, tmp_path, kernel):
    monkeypatch.delenv(flip_kernel.ENV_BUILD_DIR, raising=False)
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setattr(sys, "prefix", str(blocker / "venv"))  # var/ cannot be made under a file
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    dirs = flip_kernel.build_dirs()
    assert dirs[0] == blocker / "venv" / "var" / "phong-approx" and len(dirs) == 2
    assert dirs[1].parent == tmp_path / "tmp" and not dirs[1].exists()  # made only when needed
    # the library this process uses, placed where the fallback looks: found without compiling
    dirs[1].mkdir(mode=0o700)
    shutil.copy(kernel.path, dirs[1] / kernel.path.name)
    assert flip_kernel.build() == dirs[1] / kernel.path.name
    dirs[1].chmod(0o777)  # a folder others may write to is not used
    with pytest.raises(flip_kernel.BuildError, match="not this user's alone"):
        flip_kernel.build()


def test_two_processes_building_at_once(tmp_path):
    env = {**os.environ, flip_kernel.ENV_BUILD_DIR: str(tmp_path)}
    code = "from phong_pipeline.compare import flip_kernel; print(flip_kernel.build())"
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
             for _ in range(2)]
    paths = {p.communicate(timeout=300)[0].strip() for p in procs}
    assert all(p.returncode == 0 for p in procs)
    assert len(paths) == 1
    lib = Path(paths.pop())
    assert [p.name for p in tmp_path.iterdir()] == [lib.name]
    assert flip_kernel.self_check(flip_kernel.Kernel(lib)) == ""


def test_cropped_kernel_flip_equals_whole_frame_on_several_crops(kernel):
    """flip_eval with the kernel on crops (several, on borders) against flip_evaluator's whole frame."""
    rng = np.random.default_rng(3)
    ref = np.zeros((150, 210, 3), np.float32)
    ref[0:20, 0:30] = rng.random((20, 30, 3)) * 2.0       # touching two borders
    ref[75:100, 150:210] = rng.random((25, 60, 3))        # touching the right border
    ref[130:140, 50:65] = 0.4                             # a flat patch: edges only
    tests = {"a": ref * np.float32(1.1), "b": ref.copy(), "c": ref * np.float32(0.9)}
    tests["a"][135, 55] += 0.3
    tests["b"][5, 5] += 0.2                               # one crop only
    assert len(flip_eval.regions(np.any(ref != tests["a"], axis=2), flip_eval.radius())) >= 2
    got = metrics.flip_pairs(ref, tests)
    for key, test in tests.items():
        params = metrics.hdr_exposures(ref)
        want, mean = _nvidia(ref, test, "HDR", params=params)
        assert float(np.abs(got[key]["map"] - want).max()) <= TOL and abs(got[key]["flip_mean"] - mean) <= TOL
        want, mean = _nvidia(metrics.linear_to_srgb(ref), metrics.linear_to_srgb(test), "LDR", srgb=True)
        assert float(np.abs(got[key]["ldr_map"] - want).max()) <= TOL and abs(got[key]["flip_ldr_mean"] - mean) <= TOL


def test_black_reference_and_lit_test_is_measured_not_a_crash():
    """FLIP's own exposure range needs a lit reference; with a black one flip_evaluator exits the
    process. A comparison takes the lit test's range instead and reports the error."""
    ref = np.zeros((24, 32, 3), np.float32)
    test = ref.copy()
    test[8:16, 10:20] = 0.5
    got = metrics.flip_pair(ref, test)
    assert got["flip_mean"] > 0.01 and got["flip_ldr_mean"] > 0.01
    assert float(got["map"][12, 15]) > 0.1 and float(got["map"][0, 0]) == 0.0
    # the extension's Compare with POV-Ray (flip_evaluator on the whole frame) takes the same range
    whole = compare_metrics.flip(ref, test, hdr=True)
    assert whole["flip_mean"] == pytest.approx(got["flip_mean"], abs=1e-6)
    # positive control: plain flip_evaluator on that pair, with its own range, ends the process
    code = ("import numpy as np, flip_evaluator\n"
            "r = np.zeros((24, 32, 3), np.float32); t = r.copy(); t[8:16, 10:20] = 0.5\n"
            "flip_evaluator.evaluate(r, t, 'HDR', inputsRGB=False, applyMagma=False)\n"
            "print('survived')\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode != 0 and "survived" not in p.stdout


def test_a_library_others_could_have_written_is_never_loaded(monkeypatch, tmp_path):
    """A build folder writable by others is not used; a library file of another user's (or writable
    by others) is built again and replaced before anything loads it. Positive control: our own
    library in our own folder is used as it is (same file, not rebuilt)."""
    d = tmp_path / "build"
    d.mkdir(mode=0o755)
    monkeypatch.setenv(flip_kernel.ENV_BUILD_DIR, str(d))
    lib = flip_kernel.build()
    ino = lib.stat().st_ino
    assert flip_kernel.build().stat().st_ino == ino  # control: trusted, reused
    os.chown(lib, 65534, 65534)  # as if another user had planted it
    rebuilt = flip_kernel.build()
    assert rebuilt == lib and lib.stat().st_uid == os.geteuid() and lib.stat().st_ino != ino
    os.chmod(lib, 0o777)
    ino = lib.stat().st_ino
    assert flip_kernel.build().stat().st_ino != ino and lib.stat().st_mode & 0o022 == 0
    os.chmod(d, 0o777)
    with pytest.raises(flip_kernel.BuildError, match="others may write"):
        flip_kernel.build()
