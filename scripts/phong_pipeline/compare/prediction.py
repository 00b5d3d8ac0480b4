"""The error the models core *predicts* at each pixel, beside the measured one (no bpy).

The predicted error of a several-method render (:func:`predicted_error`) comes from its per-light
AOVs x, t, K and the per-pixel n: every method, every scene, every light. The older form
(:func:`predicted_specular`, single-method renders): the Blender side writes
x = n·log2(max(cos γ, 2^-100)) per pixel (eq. (2)), for the first light only. The exact specular
term is K·2^x with K = light colour·phong, so a Blender `exact` specular pass gives K per pixel
(K = spec / 2^x); the method's specular pass is then predicted as K·S_method. For methods whose
program reads t and n only through x (the paper's log form eq. (3), its quadratics eq. (5), the
refits) this needs x alone; for the others it needs n, which we take from the scene when all its
materials share one phong_size.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from phong_approx.core.contract import N_MIN  # the node groups' clamp of the exponent

from .metrics import read_image, rgb


def x_only(method) -> bool:
    """True when the program reads t and n only through x = n·log2(max(t, T_MIN)) (eq. (2))."""
    from phong_approx.core import models

    prologue = {(o.out, o.op, o.args) for o in models.x_prologue()}
    for o in method.ops:
        if (o.out, o.op, o.args) in prologue:
            continue
        if any(a in ("t", "n", "tc", "lt2") for a in o.args if isinstance(a, str)):
            return False
    return method.uses_x


def predicted_specular(method, x: np.ndarray, spec_exact: np.ndarray, n: float | None = None):
    """The specular pass the models core predicts for ``method``, or None if it can't be predicted.

    ``x``: the x AOV (H, W); ``spec_exact``: Blender's `exact` specular pass (H, W, 3) = K·2^x,
    so K = spec_exact / 2^x per pixel and channel; prediction = K·S_method. Where 2^x underflows
    (x < −120, no highlight left) K is taken as the median K of the scene's lit pixels.
    ``n`` is needed only for methods that are not functions of x alone.
    """
    from phong_approx.core import models

    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 3:
        x = x[:, :, 0]
    spec = rgb(spec_exact).astype(np.float64)
    e = np.exp2(np.maximum(x, -1000.0))
    good = x > -120.0
    k = np.zeros_like(spec)
    k[good] = spec[good] / e[good][:, None]
    lit = good & (np.max(spec, axis=2) > 0)
    if np.any(~good):
        fallback = np.median(k[lit], axis=0) if np.any(lit) else np.zeros(3)
        k[~good] = fallback
    if x_only(method):
        # run the program on t = 2^(x/n) with n = 1: x is all it reads, up to float rounding
        s = models.evaluate(method, np.exp2(np.minimum(x, 0.0)), 1.0)
    elif n is not None and n > 0:
        t = np.exp2(np.minimum(x, 0.0) / n)
        s = models.evaluate(method, t, float(n))
        s = np.where(x < -100.0 * n + 1e-6, models.evaluate(method, 0.0, float(n)), s)
    else:
        return None
    return (k * np.asarray(s, dtype=np.float64)[:, :, None]).astype(np.float32)




def prepare(lights: dict, spec_exact: np.ndarray | None = None) -> dict:
    """What :func:`predicted_error` and :func:`prediction_from` need of a scene whatever the method,
    computed once for all its methods: the pixels some light weighs (K ≠ 0), their float64 xᵢ,
    tᵢ ≤ 1, Kᵢ, n ≥ N_MIN and 2^xᵢ (eq. (2)); the bins of the first light's x (:func:`x_bins`)
    and of n (:func:`n_bins`); exact's specular pass in float64 (``spec_exact``, if given)."""
    k_all = np.asarray(lights["K"])
    shape = np.shape(lights["n"])
    on = np.any(k_all != 0, axis=(0, 3)) if k_all.shape[0] else np.zeros(shape, bool)
    x = np.asarray(lights["x"], dtype=np.float64)[:, on]
    x0 = lights["x"][0] if lights["x"].shape[0] else np.zeros_like(lights["n"])
    return {"shape": shape, "on": on, "x": x, "exp2_x": np.exp2(x),
            "t": np.minimum(np.asarray(lights["t"], dtype=np.float64)[:, on], 1.0),
            "k": k_all[:, on].astype(np.float64),
            "n": np.maximum(np.asarray(lights["n"], dtype=np.float64)[on], N_MIN),
            "lights": lights["x"].shape[0], "x_bins": x_bins(x0), "n_bins": n_bins(lights["n"]),
            "spec_exact": None if spec_exact is None else rgb(spec_exact).astype(np.float64)}


def predicted_error(method, lights: dict, blender_specular: np.ndarray | None = None, prep: dict | None = None) -> dict:
    """The error the models core predicts for ``method``, from a comparison render's per-light AOVs.

    ``lights`` is ``aov_files.read_light_aovs``: per light i of each pixel's material xᵢ (eq. (2)),
    tᵢ = cos γᵢ, Kᵢ = lightᵢ·phong·litᵢ (RGB), and the pixel's n. The specular pass of a method is
    Σᵢ Kᵢ·S(tᵢ, n), the exact one Σᵢ Kᵢ·2^xᵢ (eq. (2): 2^x = max(t, 2^-100)^n), so the predicted
    error per pixel and channel is |Σᵢ Kᵢ·(S(tᵢ, n) − 2^xᵢ)|, evaluated in float64 by the models
    core with the groups' clamps (t ≤ 1, n ≥ N_MIN). S is taken at tᵢ rather than at 2^(xᵢ/n):
    the same wherever tᵢ > 2^-100, and right where it is not (Romanyuk's S for n < 2 depends on
    t < 0, which x cannot tell apart). ``prep``: :func:`prepare` of ``lights``, shared by a scene's
    methods (made here when not given).

    Returns ``predicted_mean_abs`` / ``predicted_max_abs`` (mean / max over pixels and channels,
    as ``compare`` counts them), ``predicted_basis`` and ``predicted_map`` (H, W: the largest
    channel); with ``blender_specular`` (the method's Blender specular pass of the same render)
    also ``predicted_vs_blender_max_abs``, the largest per-pixel difference between the predicted
    and the rendered specular pass.
    """
    from phong_approx.core import models

    m = method if isinstance(method, models.Method) else models.get(method)
    prep = prepare(lights) if prep is None else prep
    # only pixels some light weighs (K ≠ 0) can have an error: the sums run over those alone
    shape, on, t, k, n = prep["shape"], prep["on"], prep["t"], prep["k"], prep["n"]
    diff = np.zeros(n.shape + (3,), np.float64)
    spec = np.zeros_like(diff)
    for i in range(t.shape[0]):
        s = models.evaluate(m, t[i], n)
        diff += k[i] * (s - prep["exp2_x"][i])[..., None]
        spec += k[i] * s[..., None]
    err = np.abs(diff)
    pixels = int(np.prod(shape))
    emap = np.zeros(shape, np.float32)
    emap[on] = err.max(axis=1) if err.size else 0.0
    nl = prep["lights"]
    out = {"predicted_mean_abs": float(err.sum() / (3 * pixels)) if pixels else 0.0,
           "predicted_max_abs": float(err.max()) if err.size else 0.0,
           "predicted_basis": f"per-light t, x, K and per-pixel n AOVs ({nl} "
                              f"light{'s' if nl != 1 else ''}): |Σ K·(S(t, n) − 2^x)|",
           "predicted_map": emap}
    if blender_specular is not None:
        full = np.zeros(shape + (3,), np.float64)
        full[on] = spec
        out["predicted_vs_blender_max_abs"] = float(np.abs(full - rgb(blender_specular)).max())
    return out


def x_bins(x: np.ndarray, lo: float = -16.0, bins: int = 32) -> dict:
    """The bins of :func:`error_by_x`: x in [lo, 0] in ``bins`` equal steps (its pixels, their bin, the counts)."""
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 3:
        x = x[:, :, 0]
    edges = np.linspace(lo, 0.0, bins + 1)
    sel = (x >= lo) & (x < 0.0)
    idx = np.clip(np.digitize(x[sel], edges) - 1, 0, bins - 1)
    return {"sel": sel, "idx": idx, "count": np.bincount(idx, minlength=bins), "bins": bins,
            "centres": 0.5 * (edges[:-1] + edges[1:])}


def error_by_x(x: np.ndarray, err: np.ndarray, lo: float = -16.0, bins: int = 32, binned: dict | None = None) -> dict:
    """Mean per-pixel error binned by x in [lo, 0] (for the report's error-against-x plot);
    ``binned``: :func:`x_bins` of ``x`` made once for several errors (``x`` is then not read)."""
    b = x_bins(x, lo, bins) if binned is None else binned
    sums = np.bincount(b["idx"], weights=err[b["sel"]], minlength=b["bins"])
    counts = b["count"]
    mean = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    return {"x": b["centres"].tolist(), "mean_abs": [None if not math.isfinite(v) else float(v) for v in mean],
            "count": counts.astype(int).tolist()}


def n_bins(n: np.ndarray) -> dict:
    """The groups of :func:`error_by_n`: the pixels with n > 0, each one's distinct n and the counts."""
    n = np.asarray(n, dtype=np.float64)
    sel = n > 0
    values, inv = np.unique(n[sel], return_inverse=True)
    return {"sel": sel, "values": values, "inv": inv, "count": np.bincount(inv, minlength=values.size)}


def error_by_n(n: np.ndarray, err: np.ndarray, binned: dict | None = None) -> dict:
    """Mean per-pixel error per phong_size n (the per-pixel n AOV; pixels with n ≤ 0 are the background).

    For the report's error-against-n plot, now measurable on every scene: ``{"n": [...],
    "mean_abs": [...], "count": [...]}``, one entry per distinct n, ascending. ``binned``:
    :func:`n_bins` of ``n`` made once for several errors."""
    b = n_bins(n) if binned is None else binned
    values, counts = b["values"], b["count"]
    sums = np.bincount(b["inv"], weights=np.asarray(err, dtype=np.float64)[b["sel"]], minlength=values.size)
    return {"n": values.tolist(), "mean_abs": (sums / np.maximum(counts, 1)).tolist(), "count": counts.tolist()}


def prediction_record(method_id: str, shared_dir, method_dir, exact_dir) -> dict:
    """The record fields of a method's predicted error, from the files of a comparison render.

    ``shared_dir``: the scene's x.exr, t.exr, K.exr, n.exr (``aov_files``); ``method_dir`` and
    ``exact_dir``: the method's and exact's specular.exr of the same render. Gives
    ``predicted_mean_abs``, ``predicted_max_abs``, ``predicted_basis``, ``blender_vs_exact_mean_abs``
    (mean |specular_method − specular_exact|), ``predicted_by_x`` (binned by the first light's x,
    as :func:`error_by_x`) and ``predicted_by_n`` (:func:`error_by_n`).
    """
    from ..workers import aov_files

    return prediction_from(method_id, aov_files.read_light_aovs(shared_dir),
                           read_image(Path(method_dir) / "specular.exr"), read_image(Path(exact_dir) / "specular.exr"))


def prediction_from(method_id: str, lights: dict, spec_method: np.ndarray, spec_exact: np.ndarray,
                    prep: dict | None = None) -> dict:
    """:func:`prediction_record` from the arrays: ``lights`` as ``aov_files.read_light_aovs`` gives
    them, the method's and exact's specular passes (H, W, ≥ 3) of the same render; ``prep``:
    :func:`prepare` of ``lights`` and ``spec_exact``, shared by a scene's methods."""
    prep = prepare(lights, spec_exact) if prep is None else prep
    pred = predicted_error(method_id, lights, prep=prep)
    err = pred.pop("predicted_map")
    pred["blender_vs_exact_mean_abs"] = float(np.abs(rgb(spec_method).astype(np.float64) - prep["spec_exact"]).mean())
    pred["predicted_by_x"] = error_by_x(None, err, binned=prep["x_bins"])
    pred["predicted_by_n"] = error_by_n(None, err, binned=prep["n_bins"])
    return pred
