"""The comparison's figures, each defined once (:data:`METRICS`), in numpy alone (no OpenImageIO, no bpy).

Both comparison paths compute them here: the pipeline's compare stage
(``phong_pipeline.compare.metrics.compare_and_error``) and the extension's Compare with POV-Ray,
which runs in Blender's Python (no OpenImageIO there). The results' records and CSV columns, the
run's summary, the ranking and the report iterate :data:`METRICS` too, so adding a metric is one
:class:`Metric` entry. The reference is POV-Ray's exact render, the test Blender's, both linear
float (H, W, ≥3); d = |test − ref| per channel value, in float64 (the difference of two float32s):

* ``mean_abs``: mean of d over every channel value; ``rmse``: its root mean square;
* ``max_abs``: the largest d (its pixel: ``max_x``, ``max_y``, ``max_c``);
* ``psnr``: 20·log10(peak / rmse), peak = max(1, the images' largest value) (OpenImageIO's rule),
  None for identical images;
* ``p99_abs``: the 99th percentile over pixels of the largest channel error;
* ``fail_fraction``: the fraction of pixels with any channel off by more than 0.01;
* ``flip_mean``/``flip_median``: HDR-FLIP on the linear beauty pair, ``flip_ldr_*``: LDR-FLIP on its
  sRGB version (computed by FLIP, :func:`flip_figures`; the pipeline on crops, ``compare.flip``).

HDR-FLIP's exposure range is :func:`hdr_exposures` (the lit pixels' median), in both paths. When
``flip_evaluator`` cannot be imported (Blender's own Python has none) :func:`flip_mean` returns None
and says why.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .contract import FAIL_THRESHOLD  # fail_fraction: any channel off by more than this

WARN_THRESHOLD = 1e-4  # n_warn


def rgb(img) -> np.ndarray:
    """The first three channels (a single channel is repeated), float32 (H, W, 3)."""
    img = np.asarray(img, dtype=np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    if img.shape[2] == 1:
        return np.repeat(img, 3, axis=2)
    return img[:, :, :3]


class Diff:
    """|test − ref| of one pair, float64 per channel value (``d``) and per pixel (``per_pixel``: the
    largest channel's), and the images' peak: what every pixel metric is computed from."""

    def __init__(self, ref, test, failthresh: float = FAIL_THRESHOLD):
        ref, test = rgb(ref), rgb(test)
        if ref.shape != test.shape:
            raise ValueError(f"image sizes differ: reference {ref.shape[1]}×{ref.shape[0]}, "
                             f"test {test.shape[1]}×{test.shape[0]}")
        d = np.subtract(test, ref, dtype=np.float64)  # exact: the difference of two float32 fits a float64
        np.abs(d, out=d)
        self.d, self.failthresh = d, failthresh
        self.per_pixel = np.maximum(np.maximum(d[:, :, 0], d[:, :, 1]), d[:, :, 2])
        self.peak = max(1.0, float(ref.max(initial=0.0)), float(test.max(initial=0.0)))
        self.mse = float(np.mean(d * d))


def _psnr(x: Diff):
    return 20.0 * math.log10(x.peak / math.sqrt(x.mse)) if x.mse > 0 else None


@dataclass(frozen=True)
class Metric:
    """One figure of a comparison: how it is computed, read, printed and ranked."""

    name: str  # its key in records, metrics.json, results.csv and the report's data
    label: str  # its column heading (summary, report)
    title: str  # its long name (the extension's panel)
    better: str  # "lower" or "higher": the direction in which a method is better
    fmt: str  # "g": a number; "percent": a fraction shown as a percentage (the extension)
    flip: bool = False  # computed by FLIP (the beauty pass only), not by ``fn``
    fn: Callable | None = None  # Diff -> float | None (pixel metrics)
    rank: tuple | None = None  # the ranking's column: (pass, "mean" | "max" over the scenes), or None
    extension: bool = False  # shown by the extension's Compare with POV-Ray
    gate: str | None = None  # its CI gate, ``--fail-<gate>`` and a --thresholds key (a "lower" metric)

    @property
    def passes(self) -> tuple[str, ...] | None:
        """The passes it is computed on: FLIP's the beauty pass alone, None every pass."""
        return ("beauty",) if self.flip else None


METRICS = (
    Metric("mean_abs", "mean abs", "Mean |error|", "lower", "g", fn=lambda x: float(x.d.mean()),
           rank=("specular", "mean"), extension=True, gate="mean"),
    Metric("rmse", "RMSE", "RMS error", "lower", "g", fn=lambda x: math.sqrt(x.mse)),
    Metric("max_abs", "max abs", "Max |error|", "lower", "g", fn=lambda x: float(x.d.max(initial=0.0)),
           rank=("specular", "max"), extension=True, gate="max"),
    Metric("p99_abs", "p99 abs", "99th pct |error|", "lower", "g",
           fn=lambda x: float(np.percentile(x.per_pixel, 99.0)), rank=("specular", "mean"), extension=True,
           gate="p99"),
    Metric("psnr", "PSNR dB", "PSNR (dB)", "higher", "g", fn=_psnr),
    Metric("fail_fraction", "fail fraction", "Pixels > 0.01", "lower", "percent",
           fn=lambda x: float(np.count_nonzero(x.per_pixel > x.failthresh)) / x.per_pixel.size,
           rank=("beauty", "mean"), extension=True),
    Metric("flip_mean", "HDR-FLIP mean", "FLIP (mean)", "lower", "g", flip=True, rank=("beauty", "mean"),
           extension=True, gate="flip"),
    Metric("flip_median", "HDR-FLIP w. median", "HDR-FLIP (weighted median)", "lower", "g", flip=True),
    Metric("flip_ldr_mean", "LDR-FLIP mean", "LDR-FLIP (mean)", "lower", "g", flip=True),
    Metric("flip_ldr_median", "LDR-FLIP w. median", "LDR-FLIP (weighted median)", "lower", "g", flip=True),
)
BY_NAME = {m.name: m for m in METRICS}
NAMES = tuple(m.name for m in METRICS)
RANKED = tuple(m for m in METRICS if m.rank)


def figures(x: Diff, warnthresh: float = WARN_THRESHOLD) -> dict:
    """Every pixel metric of :data:`METRICS` (FLIP's are FLIP's), the largest error's pixel, and the
    counts of pixels over the fail and warn thresholds (``n_fail``, ``n_warn``)."""
    out = {m.name: m.fn(x) for m in METRICS if m.fn is not None}
    y, xx, c = np.unravel_index(int(np.argmax(x.d)), x.d.shape)
    out.update(max_x=int(xx), max_y=int(y), max_c=int(c), pixels=int(x.per_pixel.size),
               n_fail=int(np.count_nonzero(x.per_pixel > x.failthresh)),
               n_warn=int(np.count_nonzero(x.per_pixel > warnthresh)))
    return out


def compare(ref, test, failthresh: float = FAIL_THRESHOLD) -> dict:
    """:func:`figures` of the pair (the module doc)."""
    return figures(Diff(ref, test, failthresh))


def abs_error(ref, test) -> np.ndarray:
    """Per-pixel largest channel |test − ref|, (H, W) float32."""
    return np.max(np.abs(rgb(test).astype(np.float64) - rgb(ref)), axis=2).astype(np.float32)


# --- FLIP (optional: flip_evaluator) ----------------------------------------------------------

def weighted_median(values) -> float:
    """FLIP's weighted median: each value weighted by itself (FLIP tool, pooling.h getPercentile).

    Zeros weigh nothing, so only the positive values are sorted (the same result, cheaper: most of
    a FLIP map of our scenes is the black background)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = np.sort(v[v != 0])
    total = v.sum()
    if not total > 0:
        return 0.0
    idx = int(np.searchsorted(np.cumsum(v), 0.5 * total, side="right"))
    return float(v[min(idx, v.size - 1)])


_FLIP_LOG2_X: tuple[float, float] | None = None


def flip_log2_x() -> tuple[float, float]:
    """log2 of the tone-mapper values FLIP solves for (x_max, x_min), read off FLIP itself.

    FLIP's exposures are start = log2(x_max / Y_max), stop = log2(x_min / Y_median) (HDR-FLIP,
    Andersson et al. 2021): on a grey image of luminance 1 they are log2 x_max and log2 x_min.
    """
    global _FLIP_LOG2_X
    if _FLIP_LOG2_X is None:
        import flip_evaluator

        grey = np.ones((8, 8, 3), np.float32)
        _m, _e, p = flip_evaluator.evaluate(grey, grey, "HDR", inputsRGB=False, applyMagma=False)
        _FLIP_LOG2_X = (float(p["startExposure"]), float(p["stopExposure"]))
    return _FLIP_LOG2_X


def hdr_exposures(ref: np.ndarray) -> dict:
    """HDR-FLIP's exposure range, with the median luminance taken over the lit pixels only.

    FLIP's own stop exposure uses the median luminance of the whole reference. Our scenes have a
    black background, so that median is 0 and FLIP would sweep ~23 exposures up to 2^24, making
    1e-7 differences in black pixels look like visible errors (and costing 20× the time). The lit
    pixels' median gives the range a viewer of the objects would use; the start exposure and the
    number of exposures (⌈stop − start⌉, at least 2) follow FLIP's rules.
    """
    y = (0.2126 * ref[..., 0] + 0.7152 * ref[..., 1] + 0.0722 * ref[..., 2]).astype(np.float64)
    lit = y[y > 0]
    if lit.size == 0:
        return {}
    log2_xmax, log2_xmin = flip_log2_x()
    start = log2_xmax - math.log2(float(lit.max()))
    median = float(np.partition(lit, lit.size // 2)[lit.size // 2])  # FLIP's median: the upper middle
    stop = max(start, log2_xmin - math.log2(median))
    return {"startExposure": start, "stopExposure": stop, "numExposures": max(2, math.ceil(stop - start))}


def pair_exposures(ref: np.ndarray, tests) -> dict:
    """HDR-FLIP's exposures for ``ref`` against ``tests`` (linear, ≥ 0): :func:`hdr_exposures` of
    the reference, or, when it is black, of the lit tests taken together. FLIP's own range is
    undefined there (its start exposure is log2 of 0) and flip_evaluator then exits the process."""
    return hdr_exposures(ref) or (hdr_exposures(np.maximum.reduce(list(tests))) if len(tests) else {})


def black_flip(shape) -> dict:
    """HDR-FLIP of a pair that is black in both images: none (FLIP picks its exposures from the
    reference's luminance, and all-black has none; flip_evaluator would exit the process)."""
    return {"flip_mean": 0.0, "flip_median": 0.0, "map": np.zeros(shape[:2], np.float32)}


def flip_figures(fmap, mean: float) -> dict:
    """``flip_mean``, ``flip_median`` and the map of one FLIP evaluation: NaNs of the map are 0,
    and a mean that is not finite is the mean of that map."""
    fmap = np.nan_to_num(np.asarray(fmap, dtype=np.float32), nan=0.0)
    mean = float(mean) if math.isfinite(mean) else float(np.mean(fmap))
    return {"flip_mean": mean, "flip_median": weighted_median(fmap), "map": fmap}


def flip(ref: np.ndarray, test: np.ndarray, hdr: bool) -> dict:
    """NVIDIA FLIP (flip_evaluator): HDR-FLIP on linear images, LDR-FLIP on sRGB images in [0, 1].

    HDR-FLIP's exposure range comes from :func:`pair_exposures` (lit pixels' median).

    Returns ``flip_mean``, ``flip_median`` (weighted median) and the error map (H, W) in [0, 1].
    """
    import flip_evaluator

    ref = np.ascontiguousarray(rgb(ref), dtype=np.float32)
    test = np.ascontiguousarray(rgb(test), dtype=np.float32)
    if hdr:
        ref, test = np.maximum(ref, 0), np.maximum(test, 0)
        if not np.any(ref > 0) and not np.any(test > 0):
            return black_flip(ref.shape)
    else:
        ref, test = np.clip(ref, 0, 1), np.clip(test, 0, 1)
    params = pair_exposures(ref, [test]) if hdr else {}
    fmap, mean, _params = flip_evaluator.evaluate(ref, test, "HDR" if hdr else "LDR",
                                                  inputsRGB=not hdr, applyMagma=False, parameters=params)
    return flip_figures(np.asarray(fmap, dtype=np.float32).reshape(ref.shape[:2]), mean)


FLIP_MISSING = ("flip_mean not computed: NVIDIA's flip_evaluator is not installed in this Python "
                "(Blender's own Python has none; `pip install flip-evaluator` into it, or compare with "
                "`phong-approx run`)")


def flip_mean(ref, test) -> tuple[float | None, str]:
    """(HDR-FLIP mean, note): the pipeline's ``flip_mean``; (None, why) without flip_evaluator."""
    try:
        import flip_evaluator  # noqa: F401
    except ImportError:
        return None, FLIP_MISSING
    return flip(ref, test, hdr=True)["flip_mean"], "HDR-FLIP (flip_evaluator), the pipeline's exposure range"
