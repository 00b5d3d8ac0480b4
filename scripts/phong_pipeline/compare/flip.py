"""FLIP (Andersson et al. 2020; HDR-FLIP, 2021) at its real cost: computed only where the two images
differ, by our own kernel (:mod:`phong_pipeline.compare.flip_kernel`) when it is available, else by NVIDIA's
flip_evaluator; the values are flip_evaluator's either way.

Where the time goes: HDR-FLIP is one LDR-FLIP pass per exposure (2 to 4 with our lit-median
range) and the beauty comparison adds LDR-FLIP of the sRGB pair, so 3 to 5 passes. flip_evaluator
1.7 is scalar code; the kernel gives the same map bit for bit an order of magnitude faster, and
the crops below save in proportion to the frame they leave out (figures in docs/benchmarks). What
is left in a pass is mostly glibc's powf, called where FLIP calls it (three per pixel in each
image's CIELab, three per pixel of the error): another function, however close, would not give
FLIP's bits. In the beauty comparison (:func:`phong_pipeline.compare.metrics.flip_pair`, hdr+ldr)
about half of the time is numpy around FLIP (crops, the sRGB conversion, the exposures, mean and
median). Several methods against one reference (:func:`phong_pipeline.compare.metrics.flip_pairs`)
compute the reference's features once per exposure. The kernel's build check and self-check run
once per process. flip_evaluator's OpenMP threads save no CPU with a process per core and cost
time to start on a busy machine (:func:`.flip_setup.set_threads`).

What is cheaper without changing a value: FLIP's error at a pixel depends only on the two images
within FLIP's filter radius R of it (R = 10 px at FLIP's default 67 pixels per degree: the
spatial filter's ⌈3·√(0.04 / 2π²)·ppd⌉ = 10, the feature filter's ⌈3·½·0.082·ppd⌉ = 9), and is 0
where the two agree on that whole neighbourhood (identical filtered values give colour and
feature differences of exactly 0). Our scenes have a black background that both renderers leave
at exactly 0, so FLIP is run on crops: the pixels within R of a differing pixel, grouped in bands
of rows, each crop extended by R more (so every pasted pixel sees its full neighbourhood, or the
true image border, which FLIP clamps as before); the rest of the map is 0. The exposure range is
always taken from the whole reference (:func:`phong_pipeline.compare.metrics.pair_exposures`), the mean is
summed in float32 in FLIP's own order (row by row), so the map and the mean are FLIP's bit for bit
(tests/test_flip_eval.py and tests/test_flip_fast.py compare them with ``flip_evaluator.evaluate``
on whole frames). The kernel runs on the same crops (cheaper than whole frames on both scenes);
with several tests, the reference's features are computed on the union of their crops.

:data:`CHOICES` (``--flip hdr,ldr|ldr|off``, parsed by :func:`parse_choice`) still chooses the passes.
"""

from __future__ import annotations

import numpy as np

from .flip_setup import radius

BAND = 240  # rows per band: fewer, larger crops (each FLIP call has a fixed cost) against a tighter fit
CHOICES = {"hdr,ldr": ("hdr", "ldr"), "ldr": ("ldr",), "off": ()}
DEFAULT_CHOICE = "hdr,ldr"


def parse_choice(text: str) -> tuple:
    """``--flip`` value → the FLIP passes to compute ("hdr", "ldr"); ValueError naming the choices."""
    key = ",".join(p.strip().lower() for p in str(text).split(",") if p.strip())
    if key == "ldr,hdr":
        key = "hdr,ldr"
    if key not in CHOICES:
        raise ValueError(f"--flip {text!r}: choose one of {', '.join(CHOICES)}")
    return CHOICES[key]


def _dilate(v: np.ndarray, r: int) -> np.ndarray:
    """True within r of a True of a 1-D mask, by cumulative sums."""
    if r <= 0:
        return v.astype(bool)
    c = np.concatenate([[0], np.cumsum(v, dtype=np.int64)])
    idx = np.arange(v.size)
    return (c[np.minimum(idx + r + 1, v.size)] - c[np.maximum(idx - r, 0)]) > 0


def regions(diff: np.ndarray, r: int, band: int = BAND) -> list[tuple[int, int, int, int]]:
    """Rectangles (y0, y1, x0, x1) covering every pixel within r (a square) of a True of ``diff``:
    per band of rows, the runs of needed columns (runs closer than 2r + 1 merged). A band's needed
    rows are those within r of a row with a True; its needed columns, those within r of a True in
    the band's rows ± r: 1-D projections, not the dilated 2-D mask."""
    h = diff.shape[0]
    need_rows = _dilate(diff.any(axis=1), r)
    out = []
    for y0 in range(0, h, band):
        rows = np.flatnonzero(need_rows[y0:y0 + band])
        if rows.size == 0:
            continue
        cols = np.flatnonzero(_dilate(diff[max(y0 - r, 0):y0 + band + r].any(axis=0), r))
        cut = np.flatnonzero(np.diff(cols) > 2 * r + 1)
        for xa, xb in zip(np.r_[cols[0], cols[cut + 1]], np.r_[cols[cut], cols[-1]], strict=True):
            out.append((y0 + int(rows[0]), y0 + int(rows[-1]) + 1, int(xa), int(xb) + 1))
    return out


def mean(fmap: np.ndarray) -> float:
    """FLIP's mean: a float32 sum in row order divided by the pixel count (FLIP.h, evaluate). The
    rows before the first and after the last one holding a non-zero add only +0 to the sum."""
    if not fmap.size:
        return 0.0
    rows = np.flatnonzero(np.any(fmap != 0, axis=1))
    if rows.size == 0:
        return float(np.float32(0) / np.float32(fmap.size))
    total = np.cumsum(fmap[rows[0]:rows[-1] + 1].ravel(), dtype=np.float32)[-1]
    return float(total / np.float32(fmap.size))


def _extend(rect, r: int, h: int, w: int) -> tuple[int, int, int, int]:
    y0, y1, x0, x1 = rect
    return max(y0 - r, 0), min(y1 + r, h), max(x0 - r, 0), min(x1 + r, w)


def evaluate(ref: np.ndarray, test: np.ndarray, hdr: bool, parameters: dict | None = None,
             prepare=None, margin: int | None = None, rects=None) -> np.ndarray:
    """FLIP's error map (H, W) of a float32 RGB pair, computed on crops (module doc).

    ``ref``/``test``: what FLIP would be given (HDR: linear, ≥ 0; LDR: sRGB in [0, 1]), or, with
    ``prepare`` (a per-pixel function, e.g. the sRGB conversion), what ``prepare`` turns into that,
    applied to the crops only. ``parameters``: FLIP's (HDR: the exposures, which must come from the
    whole reference). ``margin``/``rects``: FLIP's radius and the crops, for the tests.
    """
    return evaluate_many(ref, [test], hdr, parameters, prepare, margin, None if rects is None else [rects])[0]


def _kernel_fits(hdr: bool, parameters: dict | None) -> bool:
    """Our kernel does FLIP's defaults (67 pixels per degree, ACES) at given HDR exposures."""
    keys = set(parameters or {})
    return keys == {"startExposure", "stopExposure", "numExposures"} if hdr else not keys


def evaluate_many(ref: np.ndarray, tests: list, hdr: bool, parameters: dict | None = None, prepare=None,
                  margin: int | None = None, rects: list | None = None, threads: int = 1) -> list:
    """:func:`evaluate` for several test images against one reference: [map (H, W)] per test.

    With our kernel (:mod:`phong_pipeline.compare.flip_kernel`) the reference's features are computed once
    (per exposure) on the union of the tests' crops and each test's on its own; without it, each
    pair goes to flip_evaluator. ``rects``: per test, its crops or None (found from the pair);
    ``threads``: the kernel's threads over the tests.
    """
    from . import flip_kernel

    h, w = ref.shape[:2]
    r = radius() if margin is None else int(margin)
    rects = [regions(np.any(ref != t, axis=2), r) if rc is None else list(rc)
             for t, rc in zip(tests, rects or [None] * len(tests), strict=True)]
    if not (_kernel_fits(hdr, parameters) and flip_kernel.available()):
        return [_evaluate_nvidia(ref, t, hdr, parameters, prepare, r, rc) for t, rc in zip(tests, rects, strict=True)]
    k = flip_kernel.kernel()
    kind = "hdr" if hdr else "srgb"
    exps = flip_kernel.exposures(parameters) if hdr else [0.0]

    def crop(img, rect):
        ca, cb, cc, cd = _extend(rect, r, h, w)
        c = img[ca:cb, cc:cd]
        return np.ascontiguousarray(prepare(c) if prepare is not None else c, dtype=np.float32)

    # the reference's features, valid on every pixel of every test's crops (their union, by bands)
    if len(rects) == 1:
        own = rects[0]
    else:
        cover = np.zeros((h, w), bool)
        for rc in rects:
            for y0, y1, x0, x1 in rc:
                cover[y0:y1, x0:x1] = True
        own = regions(cover, 0)
    ref_crops = [crop(ref, rect) for rect in own]
    test_crops = [None] * len(tests)  # made by the test's first exposure (in its thread)
    fref = np.zeros((5, h, w), np.float32)  # planar, as the kernel keeps features
    maps = [np.zeros((h, w), np.float32) for _ in tests]

    def one_test(i, e):
        if test_crops[i] is None:
            test_crops[i] = [crop(tests[i], rect) for rect in rects[i]]
        for (y0, y1, x0, x1), c in zip(rects[i], test_crops[i], strict=True):
            ca, _cb, cc, _cd = _extend((y0, y1, x0, x1), r, h, w)
            ft = k.features(c, kind, e)[y0 - ca:y1 - ca, x0 - cc:x1 - cc]
            k.combine(fref.transpose(1, 2, 0)[y0:y1, x0:x1], ft, maps[i][y0:y1, x0:x1], accumulate=hdr)

    pool = None
    if threads and threads > 1 and len(tests) > 1:
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(max_workers=int(threads))
    try:
        for e in exps:
            for (y0, y1, x0, x1), c in zip(own, ref_crops, strict=True):
                ca, _cb, cc, _cd = _extend((y0, y1, x0, x1), r, h, w)
                fref[:, y0:y1, x0:x1] = k.features(c, kind, e).transpose(2, 0, 1)[:, y0 - ca:y1 - ca, x0 - cc:x1 - cc]
            if pool is None:
                for i in range(len(tests)):
                    one_test(i, e)
            else:
                list(pool.map(lambda i, e=e: one_test(i, e), range(len(tests))))
    finally:
        if pool is not None:
            pool.shutdown()
    return maps


def _evaluate_nvidia(ref, test, hdr, parameters, prepare, r, rects) -> np.ndarray:
    """flip_evaluator on each crop, pasted into a map of zeros."""
    import flip_evaluator

    h, w = ref.shape[:2]
    fmap = np.zeros((h, w), np.float32)
    mode = "HDR" if hdr else "LDR"
    for y0, y1, x0, x1 in rects:
        ca, cb, cc, cd = _extend((y0, y1, x0, x1), r, h, w)
        a, b = ref[ca:cb, cc:cd], test[ca:cb, cc:cd]
        if prepare is not None:
            a, b = prepare(a), prepare(b)
        m, _mean, _p = flip_evaluator.evaluate(np.array(a, dtype=np.float32, order="C"),
                                               np.array(b, dtype=np.float32, order="C"), mode,
                                               inputsRGB=not hdr, applyMagma=False, parameters=dict(parameters or {}))
        fmap[y0:y1, x0:x1] = np.asarray(m, dtype=np.float32).reshape(cb - ca, cd - cc)[y0 - ca:y1 - ca, x0 - cc:x1 - cc]
    return fmap
