"""The comparison's figures in numpy alone (no OpenImageIO, no bpy): what Blender's Python can compute.

The pipeline computes its figures with OpenImageIO (``phong_pipeline.compare.metrics.compare``); Blender's
Python has no OpenImageIO, so the extension's Compare with POV-Ray uses :func:`compare` here, which
follows the same definitions (the tests check both give the same numbers on the same images):

* ``mean_abs``: mean of |test − ref| over every channel value (OpenImageIO's ``meanerror``);
* ``max_abs``: the largest |test − ref| of any channel value (``maxerror``), with its pixel;
* ``p99_abs``: the 99th percentile over pixels of the largest channel error;
* ``fail_fraction``: the fraction of pixels with any channel off by more than 0.01 (issue 4).

The reference is POV-Ray's exact render, the test Blender's, both linear float (H, W, ≥3).
``flip_mean`` is HDR-FLIP (NVIDIA's ``flip_evaluator``) with the pipeline's exposure range
(:func:`hdr_exposures`, which the pipeline's ``metrics.flip`` uses too; the pipeline evaluates FLIP
on crops, ``flip_eval``, which gives flip_evaluator's whole-frame map and mean, what :func:`flip` does). When ``flip_evaluator``
cannot be imported (Blender's own Python has none) :func:`flip_mean` returns None and says why.
"""

from __future__ import annotations

import math

import numpy as np

FAIL_THRESHOLD = 0.01


def rgb(img) -> np.ndarray:
    """The first three channels (a single channel is repeated), float32 (H, W, 3)."""
    img = np.asarray(img, dtype=np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    if img.shape[2] == 1:
        return np.repeat(img, 3, axis=2)
    return img[:, :, :3]


def compare(ref, test, failthresh: float = FAIL_THRESHOLD) -> dict:
    """mean_abs, max_abs (+ max_x, max_y, max_c), rmse, p99_abs, fail_fraction, pixels (module doc)."""
    ref, test = rgb(ref), rgb(test)
    if ref.shape != test.shape:
        raise ValueError(f"image sizes differ: reference {ref.shape[1]}×{ref.shape[0]}, "
                         f"test {test.shape[1]}×{test.shape[0]}")
    diff = np.abs(test.astype(np.float64) - ref.astype(np.float64))
    per_pixel = diff.max(axis=2)
    y, x, c = np.unravel_index(int(np.argmax(diff)), diff.shape)
    return {
        "mean_abs": float(diff.mean()),
        "rmse": float(np.sqrt(np.mean(diff * diff))),
        "max_abs": float(diff.max()),
        "max_x": int(x), "max_y": int(y), "max_c": int(c),
        "p99_abs": float(np.percentile(per_pixel, 99.0)),
        "fail_fraction": float(np.count_nonzero(per_pixel > failthresh)) / per_pixel.size,
        "pixels": int(per_pixel.size),
    }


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


def _flip_log2_x() -> tuple[float, float]:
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
    log2_xmax, log2_xmin = _flip_log2_x()
    start = log2_xmax - math.log2(float(lit.max()))
    median = float(np.partition(lit, lit.size // 2)[lit.size // 2])  # FLIP's median: the upper middle
    stop = max(start, log2_xmin - math.log2(median))
    return {"startExposure": start, "stopExposure": stop, "numExposures": max(2, math.ceil(stop - start))}


def pair_exposures(ref: np.ndarray, tests) -> dict:
    """HDR-FLIP's exposures for ``ref`` against ``tests`` (linear, ≥ 0): :func:`hdr_exposures` of
    the reference, or, when it is black, of the lit tests taken together. FLIP's own range is
    undefined there (its start exposure is log2 of 0) and flip_evaluator then exits the process."""
    return hdr_exposures(ref) or (hdr_exposures(np.maximum.reduce(list(tests))) if len(tests) else {})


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
            # HDR-FLIP picks its exposures from the reference's luminance: all-black has none
            z = np.zeros(ref.shape[:2], np.float32)
            return {"flip_mean": 0.0, "flip_median": 0.0, "map": z}
    else:
        ref, test = np.clip(ref, 0, 1), np.clip(test, 0, 1)
    params = pair_exposures(ref, [test]) if hdr else {}
    fmap, mean, _params = flip_evaluator.evaluate(ref, test, "HDR" if hdr else "LDR",
                                                  inputsRGB=not hdr, applyMagma=False, parameters=params)
    fmap = np.asarray(fmap, dtype=np.float32).reshape(ref.shape[:2])
    fmap = np.nan_to_num(fmap, nan=0.0)
    mean = float(mean) if math.isfinite(mean) else float(np.mean(fmap))
    return {"flip_mean": mean, "flip_median": weighted_median(fmap), "map": fmap}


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
