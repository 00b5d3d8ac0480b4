"""Our FLIP kernel (flipcore.c): built on first use, checked against flip_evaluator, loaded with ctypes.

FLIP's error at a pixel combines per-image quantities: each image's filtered (L*, Hunt-adjusted
a*, b*) and its edge and point feature magnitudes (:func:`features`, an (H, W, 5) float32 array);
:func:`combine` turns two images' features into the error map. So the reference's features are
computed once and reused for every test image (and, in HDR-FLIP, once per exposure), and the
kernel's plain float32 loops vectorise; its values are flip_evaluator's, bit for bit.

The library is compiled with the system C compiler (``cc``) into a build folder, one file per hash
of the source, the compiler's version, the flags and the CPU (``-march=native``): by default
``<venv>/var/phong-approx``, or ``$PHONG_APPROX_BUILD_DIR``; when that cannot be written, a
per-user folder in the temporary directory. Compiling goes to a temporary name that is then
renamed, so worker processes building at once do no harm. A build folder or library that another
user could have written (``core.private.why_untrusted``: not ours, a symlink, group/other-writable)
is never loaded: such a folder is skipped, such a library built again. Before its first use in a process the
kernel is run on a small structured pair (LDR, sRGB and HDR with three exposures, and a tiny
image) beside ``flip_evaluator.evaluate``; any map value more than 1e-6 apart and the kernel is not
used (:func:`available` is False, :func:`why_not` says why), so callers fall back to
flip_evaluator itself, as they do without a compiler. ``PHONG_APPROX_FLIP_KERNEL=nvidia`` always
uses flip_evaluator.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from phong_approx.core import private

SOURCE = Path(__file__).with_name("flipcore.c")
# no FMA contraction and no -ffast-math: the float operations stay those of flip_evaluator's
# (generic x86-64, no FMA); -fno-math-errno only lets sqrtf vectorise (its values are IEEE's)
CFLAGS = ("-std=c99", "-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno", "-fPIC", "-shared")
KINDS = {"linear": 0, "srgb": 1, "hdr": 2}
ENV_KERNEL = "PHONG_APPROX_FLIP_KERNEL"
ENV_BUILD_DIR = "PHONG_APPROX_BUILD_DIR"
TOL = 1e-6

_FP = ctypes.POINTER(ctypes.c_float)
_LOADED: dict = {}  # defines -> (Kernel | None, reason)


class BuildError(RuntimeError):
    pass


def _run_text(cmd) -> str:
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return ""
    return p.stdout + p.stderr


def _cpu() -> str:
    """What -march=native depends on: the CPU's model and flags."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.machine() + platform.processor()
    keep = [ln for ln in text.splitlines() if ln.startswith(("model name", "flags", "Features", "CPU part"))]
    return "\n".join(dict.fromkeys(keep))


def build_key(defines=()) -> str:
    """Hash of what the library is made of: source, compiler version, flags, defines and CPU."""
    cc = shutil.which("cc") or ""
    h = hashlib.sha256()
    for part in (SOURCE.read_bytes(), _run_text([cc, "--version"]).encode() if cc else b"no cc",
                 " ".join(CFLAGS + tuple(f"-D{d}" for d in defines)).encode(), _cpu().encode()):
        h.update(hashlib.sha256(part).digest())
    return h.hexdigest()[:20]


def _user_tmp_path() -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"phong-approx-{uid}"


def _user_tmp() -> Path | None:
    """The per-user folder in the temporary directory, made now; None when it is not this user's alone."""
    d = _user_tmp_path()
    try:
        d.mkdir(mode=0o700, exist_ok=True)
        st = d.lstat()
    except OSError:
        return None
    uid = os.getuid() if hasattr(os, "getuid") else st.st_uid
    if not d.is_dir() or d.is_symlink() or st.st_uid != uid or st.st_mode & 0o022:
        return None
    return d


def build_dirs() -> list[Path]:
    """Where the library may be built, in order (module doc); the temporary one is made when used."""
    if os.environ.get(ENV_BUILD_DIR):
        return [Path(os.environ[ENV_BUILD_DIR])]
    return [Path(sys.prefix) / "var" / "phong-approx", _user_tmp_path()]


def build(defines=()) -> Path:
    """The compiled library (built now if needed); BuildError saying why it cannot be."""
    cc = shutil.which("cc")
    if cc is None:
        raise BuildError("no C compiler: `cc` is not on PATH (Debian: apt-get install gcc)")
    name = f"flipcore-{build_key(defines)}.so"
    unwritable = []
    for d in build_dirs():
        if d == _user_tmp_path() and _user_tmp() is None:
            unwritable.append(f"{d}: not this user's alone")
            continue
        lib = d / name
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            unwritable.append(f"{d}: {e.strerror or e}")
            continue
        why = private.why_untrusted(d)  # a library is code: loading it runs it, before any self-check
        if why:
            unwritable.append(f"{why} (not used)")
            continue
        if lib.is_file() and private.why_untrusted(lib) is None:
            return lib
        try:  # missing, or another user's / writable by others: built again and replaced, never loaded
            fd, tmp = tempfile.mkstemp(prefix=name + ".", suffix=".tmp", dir=d)
        except OSError as e:
            unwritable.append(f"{d}: {e.strerror or e}")
            continue
        os.close(fd)
        cmd = [cc, *CFLAGS, *(f"-D{x}" for x in defines), "-o", tmp, str(SOURCE), "-lm"]
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
            if p.returncode != 0:
                raise BuildError(f"compiling {SOURCE.name} failed ({' '.join(cmd)}):\n{p.stderr.strip()}")
            os.chmod(tmp, 0o755)
            os.replace(tmp, lib)  # atomic: a concurrent build replaces it with the same bytes
        except subprocess.SubprocessError as e:
            raise BuildError(f"compiling {SOURCE.name} failed: {e}") from e
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return lib
    raise BuildError("no writable build folder: " + "; ".join(unwritable))


class Kernel:
    """The loaded library (:func:`kernel`); the methods take and give numpy arrays."""

    def __init__(self, path: Path):
        lib = ctypes.CDLL(str(path))
        lib.flip_default_ppd.restype = ctypes.c_float
        lib.flip_default_ppd.argtypes = []
        lib.flip_radius.restype = ctypes.c_int
        lib.flip_radius.argtypes = [ctypes.c_float]
        lib.flip_features.restype = ctypes.c_int
        lib.flip_features.argtypes = [_FP, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_float,
                                      ctypes.c_float, _FP]
        lib.flip_combine.restype = None
        lib.flip_combine.argtypes = [_FP, ctypes.c_long, ctypes.c_long, _FP, ctypes.c_long, ctypes.c_long,
                                     _FP, ctypes.c_long, ctypes.c_int, ctypes.c_int, ctypes.c_int]
        self.lib, self.path = lib, path
        self.ppd = lib.flip_default_ppd()  # FLIP's default, as a float32, passed back at run time
        self.radius = int(lib.flip_radius(self.ppd))

    def features(self, img: np.ndarray, kind: str = "linear", exposure: float = 0.0) -> np.ndarray:
        """FLIP's per-image features (H, W, 5): L*, a*·L/100, b*·L/100, edge, point magnitude.

        ``kind``: "linear" (linear RGB, clamped to [0, 1]: LDR-FLIP's input), "srgb" (decoded first,
        as FLIP's inputsRGB) or "hdr" (× 2^exposure, ACES tone mapping, clamped: one HDR-FLIP exposure).
        The array is a view of planar (5, H, W) storage, the layout :meth:`combine` reads.
        """
        img = np.ascontiguousarray(img, dtype=np.float32)
        if img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"features: need an (H, W, 3) image, got {img.shape}")
        h, w = img.shape[:2]
        out = np.empty((5, h, w), np.float32)
        rc = self.lib.flip_features(img.ctypes.data_as(_FP), h, w, KINDS[kind], float(np.float32(exposure)),
                                    self.ppd, out.ctypes.data_as(_FP))
        if rc != 0:
            raise MemoryError(f"flip_features failed ({rc})")
        return out.transpose(1, 2, 0)

    @staticmethod
    def _planar(f: np.ndarray) -> np.ndarray:
        p = f.transpose(2, 0, 1)
        if p.dtype != np.float32 or p.strides[2] != 4 or p.shape[0] != 5:
            p = np.ascontiguousarray(p, dtype=np.float32)
        return p

    def combine(self, fref: np.ndarray, ftest: np.ndarray, out: np.ndarray | None = None,
                accumulate: bool = False) -> np.ndarray:
        """FLIP's error map (H, W) from two images' features (windows of larger arrays need no copy).

        ``accumulate``: keep, per pixel, the larger of the error and ``out``'s value (HDR-FLIP's
        maximum over exposures), as FLIP does (a NaN error never replaces)."""
        r, t = self._planar(fref), self._planar(ftest)
        if r.shape != t.shape:
            raise ValueError(f"combine: feature shapes differ: {fref.shape} and {ftest.shape}")
        h, w = r.shape[1:]
        if out is None:
            out = np.zeros((h, w), np.float32)
        if out.shape != (h, w) or out.dtype != np.float32 or out.strides[1] != 4:
            raise ValueError("combine: out must be a float32 (H, W) array with contiguous rows")
        if h and w:
            self.lib.flip_combine(r.ctypes.data_as(_FP), r.strides[0] // 4, r.strides[1] // 4,
                                  t.ctypes.data_as(_FP), t.strides[0] // 4, t.strides[1] // 4,
                                  out.ctypes.data_as(_FP), out.strides[0] // 4, h, w, int(bool(accumulate)))
        return out

    def ldr_map(self, ref: np.ndarray, test: np.ndarray, srgb: bool = False) -> np.ndarray:
        """LDR-FLIP of a whole pair (``srgb``: the inputs are sRGB, FLIP's inputsRGB)."""
        kind = "srgb" if srgb else "linear"
        return self.combine(self.features(ref, kind), self.features(test, kind))

    def hdr_map(self, ref: np.ndarray, test: np.ndarray, parameters: dict) -> np.ndarray:
        """HDR-FLIP of a whole pair at FLIP's exposures for ``parameters`` (:func:`exposures`)."""
        out = np.zeros(ref.shape[:2], np.float32)
        for e in exposures(parameters):
            self.combine(self.features(ref, "hdr", e), self.features(test, "hdr", e), out, accumulate=True)
        return out


def exposures(parameters: dict) -> list:
    """HDR-FLIP's exposures for startExposure, stopExposure, numExposures, as FLIP computes them
    (float32: step = (stop − start) / (n − 1), exposure i = start + i·step)."""
    start = np.float32(parameters["startExposure"])
    stop = np.float32(parameters["stopExposure"])
    n = int(parameters["numExposures"])
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.float32(stop - start) / np.float32(n - 1)
        return [np.float32(start + np.float32(i) * step) for i in range(n)]


def _self_check_pairs():
    """Small structured pairs: gradients, an edge (moved in the test, touching the border), noise,
    values above 1 for HDR; and a tiny one, smaller than the filters."""
    rng = np.random.default_rng(20200720)
    h, w = 48, 64
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    ref = np.stack([xx / (w - 1), yy / (h - 1), 0.5 + 0.5 * np.sin(xx / 5.0) * np.cos(yy / 7.0)], axis=-1)
    ref[:, 40:] *= 0.3
    ref = ref.astype(np.float32)
    test = ref + rng.normal(0.0, 0.02, ref.shape).astype(np.float32)
    test[:, 37:40] *= 0.3
    test[:3, :] = ref[:3, ::-1]
    tiny_ref = rng.random((5, 7, 3), dtype=np.float32)
    tiny_test = np.clip(tiny_ref + rng.normal(0.0, 0.1, tiny_ref.shape), 0, 1).astype(np.float32)
    return (np.clip(ref, 0, 1), np.clip(test, 0, 1)), (tiny_ref, tiny_test), (ref * 3.0, np.abs(test) * 3.0)


def self_check(k: Kernel) -> str:
    """'' when the kernel's maps are flip_evaluator's (within 1e-6), else what differs."""
    import flip_evaluator

    from . import flip_setup

    if k.radius != flip_setup.radius():
        return f"the kernel's filter radius {k.radius} is not flip_setup.radius() {flip_setup.radius()}"
    (lr, lt), (tr, tt), (hr, ht) = _self_check_pairs()
    params = {"startExposure": -2.5, "stopExposure": 1.5, "numExposures": 3}
    cases = [("LDR", lr, lt, False, {}), ("LDR (sRGB)", lr, lt, True, {}), ("LDR (tiny)", tr, tt, True, {}),
             ("HDR", hr, ht, False, params)]
    prev = flip_setup.threads()  # flip_evaluator single-threaded: its OpenMP start costs more than the check
    flip_setup.set_threads(1)
    try:
        for name, a, b, srgb, p in cases:
            want, _mean, _p = flip_evaluator.evaluate(a, b, "HDR" if p else "LDR", inputsRGB=srgb,
                                                      applyMagma=False, parameters=dict(p))
            want = np.asarray(want, np.float32).reshape(a.shape[:2])
            got = k.hdr_map(a, b, p) if p else k.ldr_map(a, b, srgb)
            d = np.abs(got.astype(np.float64) - want)
            if not (np.isfinite(d).all() and float(d.max()) <= TOL):
                return f"self-check: the {name} map differs from flip_evaluator's by up to {float(np.nanmax(d)):.3g}"
    finally:
        if prev is not None:
            flip_setup.set_threads(prev)
    return ""


def kernel(defines=()) -> Kernel | None:
    """The checked kernel (built and loaded once per process), or None (:func:`why_not`).
    ``defines``: extra ``-D`` definitions, for the tests' positive control (FLIPCORE_QC)."""
    defines = tuple(defines)
    if defines not in _LOADED:
        k, reason = None, ""
        try:
            path = build(defines)
            try:
                k = Kernel(path)
            except OSError:  # a library that does not load (damaged file): built again, once
                path.unlink(missing_ok=True)
                k = Kernel(build(defines))
            reason = self_check(k)
        except (BuildError, OSError, MemoryError) as e:
            reason = str(e)
        except ImportError as e:
            reason = f"flip_evaluator cannot be imported for the self-check: {e}"
        _LOADED[defines] = (None if reason else k, reason)
    return _LOADED[defines][0]


def why_not(defines=()) -> str:
    """Why the kernel is not used ('' when it is)."""
    if os.environ.get(ENV_KERNEL, "").strip().lower() == "nvidia":
        return f"{ENV_KERNEL}=nvidia: flip_evaluator is used"
    kernel(defines)
    return _LOADED[tuple(defines)][1]


def available(defines=()) -> bool:
    """True when FLIP is computed by our kernel (not forced off, built, and the self-check passed)."""
    return not why_not(defines)


def forget(defines=()) -> None:
    """Forget what this process found for a build (``defines``): its next use loads or builds again."""
    _LOADED.pop(tuple(defines), None)
