"""Image metrics for the comparison: the figures (core.compare_metrics' METRICS), FLIP, heatmaps, previews.

Everything here is pure (numpy / OpenImageIO / flip_evaluator, no bpy) and works on float32
arrays of shape (H, W, C). The reference is always POV-Ray's exact render, the test a Blender render.
The error the models core *predicts* at each pixel is :mod:`phong_pipeline.compare.prediction`'s.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
from phong_approx.core import compare_metrics, palette
from phong_approx.core.compare_metrics import (  # noqa: F401  (the pipeline's names for them)
    FAIL_THRESHOLD,
    WARN_THRESHOLD,
    abs_error,
    hdr_exposures,
    pair_exposures,
    rgb,
    weighted_median,
)

from ..files import replacing
from ..workers import aov_files

oiio = aov_files.single_threaded_oiio()  # workers run one task per core

HEATMAP_GAINS = (1, 10, 100, 1000)
ERROR_PALETTE = "error"  # core.palette: the heatmaps, the same ramp as the add-on's
FLIP_PALETTE = "magma"  # FLIP maps, as FLIP's own tool draws them


# --- image I/O -------------------------------------------------------------------------------

def read_image(path) -> np.ndarray:
    """Any image OpenImageIO reads, as float32 (H, W, C); raises OSError naming the file."""
    path = Path(path)
    buf = oiio.ImageBuf(str(path))
    if buf.has_error:
        raise OSError(f"cannot read image {path}: {buf.geterror()}")
    px = buf.get_pixels(oiio.FLOAT)
    if px is None or buf.has_error:
        raise OSError(f"cannot read image {path}: {buf.geterror()}")
    px = np.asarray(px, dtype=np.float32)
    if px.ndim == 2:
        px = px[:, :, None]
    return px


def write_exr(path, img: np.ndarray) -> Path:
    """float32 OpenEXR, atomically (:func:`phong_pipeline.files.replacing`)."""
    path = Path(path)
    arr = np.ascontiguousarray(np.asarray(img, dtype=np.float32))
    if arr.ndim == 2:
        arr = arr[:, :, None]
    h, w, c = arr.shape
    with replacing(path) as tmp:
        out = oiio.ImageOutput.create(str(path))  # format from the final name's extension
        if out is None:
            raise OSError(f"cannot write {path}: {oiio.geterror()}")
        if not out.open(str(tmp), oiio.ImageSpec(w, h, c, oiio.FLOAT)) or not out.write_image(arr) or not out.close():
            raise OSError(f"cannot write {path}: {out.geterror()}")
    return path


def _save_pil(path, im) -> Path:
    with replacing(path) as tmp:
        try:
            im.save(tmp, format="PNG", compress_level=1)  # previews and heatmaps: speed over bytes
        except (OSError, ValueError) as e:
            raise OSError(f"cannot write {path}: {e}") from None
    return path


def write_png(path, img8: np.ndarray) -> Path:
    """8-bit PNG (grey, RGB or RGBA) from a uint8 array, atomically (Pillow: 1.7× faster here than
    OpenImageIO's writer for the same pixels)."""
    from PIL import Image

    arr = np.ascontiguousarray(np.asarray(img8, dtype=np.uint8))
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    return _save_pil(path, Image.fromarray(arr))


def write_colour_map(path, values01: np.ndarray, cmap: str = ERROR_PALETTE) -> Path:
    """What ``write_png(path, false_colour(values01, cmap))`` shows, as a palette PNG: the colour
    map is the palette, so there is a third of the bytes to compress (10× faster at 1280×720; any
    reader, OpenImageIO included, expands it to the same RGB)."""
    from PIL import Image

    if cmap not in _LUTS:
        _LUTS[cmap] = colour_lut(cmap)
    im = Image.fromarray(_lut_index(values01), mode="P")
    im.putpalette(_LUTS[cmap].tobytes())
    return _save_pil(path, im)


def linear_to_srgb(img: np.ndarray) -> np.ndarray:
    """sRGB transfer function (IEC 61966-2-1) on values clipped to [0, 1]."""
    c = np.clip(np.asarray(img, dtype=np.float64), 0.0, 1.0)
    out = 12.92 * c
    hi = c > 0.0031308  # the power law only where it applies: most of our frames are black
    out[hi] = 1.055 * np.power(c[hi], 1 / 2.4) - 0.055
    return out.astype(np.float32)


def to_uint8(img01: np.ndarray) -> np.ndarray:
    return (np.clip(img01, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


_SRGB8_SHIFT = 14  # float32 bit patterns >> 14: buckets 2^-9 wide relative, at most one code step each


@functools.cache
def srgb8_tables() -> tuple[np.ndarray, np.ndarray]:
    """(code at each bucket's start, the bucket's step threshold or +inf): :func:`srgb8`'s tables,
    made from :func:`to_uint8` ∘ :func:`linear_to_srgb` itself (the definition stays that). Its
    8-bit code is non-decreasing in the float32 input, so each code k = 1…255 begins at one float,
    found by bisection over the bit patterns of [0, 1]; negative, −0, NaN (all code 0 there) and
    the floats above 1 (clipped first) fall in buckets of code 0 with no step."""
    def ref(bits):
        return to_uint8(linear_to_srgb(np.asarray(bits, np.int64).astype(np.int32).view(np.float32))).astype(np.int64)

    k = np.arange(1, 256)
    lo, hi = np.zeros(255, np.int64), np.full(255, int(np.float32(1).view(np.int32)), np.int64)
    while np.any(lo < hi):  # the first float whose code is ≥ k
        mid = (lo + hi) // 2
        ok = ref(mid) >= k
        hi, lo = np.where(ok, mid, hi), np.where(ok, lo, mid + 1)
    n = 1 << (32 - _SRGB8_SHIFT)
    top = int(np.float32(1).view(np.int32)) >> _SRGB8_SHIFT
    base = np.zeros(n, np.uint8)
    base[:top + 1] = np.searchsorted(lo, np.arange(top + 1, dtype=np.int64) << _SRGB8_SHIFT, side="right")
    bucket = lo >> _SRGB8_SHIFT
    if len(np.unique(bucket)) != len(bucket):
        raise AssertionError("two sRGB code steps in one bucket: lower _SRGB8_SHIFT")
    step = np.full(n, np.inf, np.float32)
    inside = (lo & ((1 << _SRGB8_SHIFT) - 1)) != 0  # a step at a bucket's first float is in base
    step[bucket[inside]] = lo[inside].astype(np.int32).view(np.float32)
    return base, step


def srgb8(linear: np.ndarray) -> np.ndarray:
    """``to_uint8(linear_to_srgb(linear))``, the same codes bit for bit, 5× faster: two table
    look-ups by the float32's top bits (:func:`srgb8_tables`)."""
    base, step = srgb8_tables()
    c = np.clip(np.asarray(linear, dtype=np.float32), np.float32(0), np.float32(1))
    i = c.view(np.uint32) >> _SRGB8_SHIFT
    return base[i] + (c >= step[i])


def write_preview(path, linear: np.ndarray) -> Path:
    """sRGB 8-bit PNG preview of a linear image (what the report and LDR-FLIP look at)."""
    return write_png(path, srgb8(rgb(linear)))


# --- comparison ------------------------------------------------------------------------------

def compare(ref: np.ndarray, test: np.ndarray, failthresh: float = FAIL_THRESHOLD,
            warnthresh: float = WARN_THRESHOLD) -> dict:
    """Every pixel metric of ``core.compare_metrics.METRICS`` (mean_abs, rmse, max_abs, p99_abs, psnr,
    fail_fraction, the definitions there), the largest error's pixel (``max_x``, ``max_y``, ``max_c``)
    and ``n_fail``/``n_warn``, the counts of pixels with a channel off by more than the thresholds."""
    return compare_and_error(ref, test, failthresh, warnthresh)[0]


def compare_and_error(ref: np.ndarray, test: np.ndarray, failthresh: float = FAIL_THRESHOLD,
                      warnthresh: float = WARN_THRESHOLD) -> tuple[dict, np.ndarray, np.ndarray]:
    """:func:`compare`, the per-pixel error :func:`abs_error` gives and the float64 |test − ref|
    per channel (H, W, 3), computed once for all three."""
    x = compare_metrics.Diff(ref, test, failthresh)
    return compare_metrics.figures(x, warnthresh), x.per_pixel.astype(np.float32), x.d


# rgb, abs_error, hdr_exposures, pair_exposures, the metrics and FLIP's black-frame and NaN rules:
# one definition, shared with the extension (core.compare_metrics)


def _flip_one(ref, test, hdr: bool, rects=None, prepare=None) -> dict:
    return _flip_many(ref, [test], hdr, None if rects is None else [rects], prepare)[0]


def _flip_many(ref, tests: list, hdr: bool, rects: list | None = None, prepare=None, threads: int = 1) -> list:
    """:func:`_flip_one` for several tests against one reference (its FLIP work shared)."""
    from . import flip as flip_eval

    h, w = ref.shape[:2]
    rects = list(rects) if rects is not None else [None] * len(tests)
    out = [None] * len(tests)
    if hdr:
        ref, tests = np.maximum(ref, 0), [np.maximum(t, 0) for t in tests]
        ref_lit = bool(np.any(ref > 0))
        for i, t in enumerate(tests):
            if not ref_lit and not np.any(t > 0):
                out[i] = compare_metrics.black_flip((h, w))
        lit = [t for t, o in zip(tests, out, strict=True) if o is None]
        params = pair_exposures(ref, lit) if lit else {}
    else:
        params = {}
        if prepare is None:
            ref, tests = np.clip(ref, 0, 1), [np.clip(t, 0, 1) for t in tests]
    todo = [i for i, o in enumerate(out) if o is None]
    maps = flip_eval.evaluate_many(ref, [tests[i] for i in todo], hdr, params, prepare=prepare,
                                   rects=[rects[i] for i in todo], threads=threads)
    for i, fmap in zip(todo, maps, strict=True):
        out[i] = compare_metrics.flip_figures(fmap, flip_eval.mean(fmap))
    return out


def flip(ref: np.ndarray, test: np.ndarray, hdr: bool) -> dict:
    """FLIP (our kernel, else NVIDIA's flip_evaluator): HDR-FLIP on linear images, LDR-FLIP on sRGB
    images in [0, 1].

    HDR-FLIP's exposure range comes from :func:`pair_exposures` (lit pixels' median). FLIP runs only
    where the images differ (:mod:`phong_pipeline.compare.flip`): the same map and mean as
    ``flip_evaluator.evaluate`` on the whole frame, at a fraction of the cost.

    Returns ``flip_mean``, ``flip_median`` (weighted median) and the error map (H, W) in [0, 1].
    """
    ref = np.ascontiguousarray(rgb(ref), dtype=np.float32)
    test = np.ascontiguousarray(rgb(test), dtype=np.float32)
    return _flip_one(ref, test, hdr)


def _srgb01(linear: np.ndarray) -> np.ndarray:
    return np.clip(linear_to_srgb(linear), 0, 1)


_PAIR_KEYS = ("flip_mean", "flip_median", "flip_ldr_mean", "flip_ldr_median", "map", "ldr_map")


def flip_pair(ref: np.ndarray, test: np.ndarray, passes=("hdr", "ldr"), threads: int | None = 1) -> dict:
    """The beauty comparison's FLIP: HDR-FLIP of the linear pair and LDR-FLIP of its sRGB version.

    ``passes``: what ``--flip`` chose (``flip_eval.parse_choice``: ("hdr", "ldr"), ("ldr",), ());
    the crops are found once for both, and the sRGB conversion is done on them only. FLIP is our
    kernel (:mod:`phong_pipeline.compare.flip_kernel`) when it is available, else flip_evaluator; ``threads``:
    flip_evaluator's OpenMP threads (1: with a process per core its threads cost CPU without saving
    any, and comparisons run in parallel processes; None leaves them). Values are those of
    :func:`flip` on the linear pair and on ``linear_to_srgb`` of it.

    Returns ``flip_mean``, ``flip_median``, ``flip_ldr_mean``, ``flip_ldr_median`` (None for a pass
    not computed), ``map`` (HDR) and ``ldr_map`` (None when not computed).
    """
    return flip_pairs(ref, {"test": test}, passes, threads)["test"]


def flip_pairs(ref: np.ndarray, tests: dict, passes=("hdr", "ldr"), threads: int | None = 1) -> dict:
    """:func:`flip_pair` of one reference against several tests: ``{key: flip_pair(ref, tests[key])}``,
    the same values, with the reference's FLIP features computed once per HDR exposure and once
    for LDR-FLIP, for all the tests (with our kernel; flip_evaluator has no way to keep them).

    ``threads``: with the kernel, threads over the tests (1: none); without it, flip_evaluator's
    OpenMP threads as in :func:`flip_pair`.
    """
    from . import flip as flip_eval
    from . import flip_setup

    ref = np.ascontiguousarray(rgb(ref), dtype=np.float32)
    tests = {k: np.ascontiguousarray(rgb(t), dtype=np.float32) for k, t in tests.items()}
    for key, t in tests.items():
        if t.shape != ref.shape:
            raise ValueError(f"FLIP: image sizes differ: reference {ref.shape[1]}×{ref.shape[0]}, "
                             f"{key} {t.shape[1]}×{t.shape[0]}")
    out = {k: dict.fromkeys(_PAIR_KEYS) for k in tests}
    if not passes or not tests:
        return out
    if threads is not None:
        flip_setup.set_threads(threads)
    keys, imgs = list(tests), list(tests.values())
    rects = [flip_eval.regions(np.any(ref != t, axis=2), flip_eval.radius()) for t in imgs]
    workers = max(1, int(threads or 1))
    if "hdr" in passes:
        for key, r in zip(keys, _flip_many(ref, imgs, True, rects=rects, threads=workers), strict=True):
            out[key].update(flip_mean=r["flip_mean"], flip_median=r["flip_median"], map=r["map"])
    if "ldr" in passes:
        res = _flip_many(ref, imgs, False, rects=rects, prepare=_srgb01, threads=workers)
        for key, r in zip(keys, res, strict=True):
            out[key].update(flip_ldr_mean=r["flip_mean"], flip_ldr_median=r["flip_median"], ldr_map=r["map"])
    return out


# --- heatmaps --------------------------------------------------------------------------------

def colour_lut(name: str = ERROR_PALETTE) -> np.ndarray:
    """256 sRGB entries: the error palette (``phong_approx.core.palette``, the add-on's too) or a
    matplotlib colour map by name (FLIP's maps: magma, as FLIP's own tool shows them)."""
    if name == ERROR_PALETTE:
        return palette.lut8()
    from matplotlib import colormaps

    return (colormaps[name](np.linspace(0, 1, 256))[:, :3] * 255 + 0.5).astype(np.uint8)


_LUTS: dict = {}


def warm_up() -> None:
    """What a process pays once before its first comparison: Pillow's PNG writer, the colour maps
    (matplotlib), OpenImageIO's EXR and PNG readers and the FLIP kernel's load and self-check."""
    import tempfile

    from PIL import PngImagePlugin  # noqa: F401

    from . import flip_kernel

    for cmap in (ERROR_PALETTE, FLIP_PALETTE):
        if cmap not in _LUTS:
            _LUTS[cmap] = colour_lut(cmap)
    flip_kernel.available()
    with tempfile.TemporaryDirectory(prefix="pa-warm-") as d:
        for name in ("w.exr", "w.png"):
            p = write_exr(Path(d) / name, np.zeros((2, 2, 3), np.float32)) if name.endswith(".exr") else \
                write_png(Path(d) / name, np.zeros((2, 2, 3), np.uint8))
            read_image(p)


def false_colour(values01: np.ndarray, cmap: str = ERROR_PALETTE) -> np.ndarray:
    """uint8 RGB of values in [0, 1] through a colour map (default: the error palette)."""
    if cmap not in _LUTS:
        _LUTS[cmap] = colour_lut(cmap)
    return _LUTS[cmap][_lut_index(values01)]


def _lut_index(values01: np.ndarray) -> np.ndarray:
    """The colour map's entry (uint8) of each value in [0, 1] (values outside are clipped, NaN is 0)."""
    v = np.clip(np.asarray(values01, dtype=np.float32), 0, 1)  # a new array: the steps below work in place
    v[np.isnan(v)] = 0.0
    v *= 255
    v += 0.5
    return v.astype(np.uint8)


def heatmap(ref: np.ndarray, test: np.ndarray, gain: float) -> np.ndarray:
    """False-colour uint8 RGB of |test − ref|·gain (1 = saturated)."""
    return false_colour(abs_error(ref, test) * gain)
