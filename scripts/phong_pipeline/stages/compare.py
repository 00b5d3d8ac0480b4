"""Stage 5, compare: a POV-Ray reference and a Blender render (bytes) → metrics and heatmaps (bytes).

Per (scene, method, pass): OpenImageIO's comparison with p99 and fail_fraction
(:func:`phong_pipeline.metrics.compare`), HDR-FLIP on the linear beauty pass and LDR-FLIP on its sRGB
version (the specular pass alone is not an image anyone looks at), heatmaps at every gain, and the
models' *predicted* error: the models core evaluated at each pixel's x = n·log2(cos γ) (the x AOV),
eq. (2), against the exact method's specular pass of the same scene.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

from . import worker_name
from .extract import write_files


def method_files(render: dict, method: str) -> dict:
    """The files of ``method`` in a Blender stage result (fresh or loaded from the cache)."""
    return render["methods"][method]["files"]


def compare_task(ref: dict, render: dict, exact: dict | None, pass_name: str, method_id: str,
                 facts: dict, ids: dict | None = None) -> dict:
    """``{"metrics": {...}, "files": {heat_g*.png, test.png, flip.png?, metrics.json}}`` (module doc).

    ``facts``: :func:`.extract.compare_facts` of the scene; ``ids``: the POV-Ray id pass (its PNG and
    sidecar), for the coverage comparison against the render's ``objid.exr``.
    """
    from phong_approx.core import models

    from .. import cache, metrics

    t_start = time.process_time()  # CPU time of this worker (FLIP's own threads included)
    with tempfile.TemporaryDirectory(prefix="pa-compare-") as tmp:
        tmp = Path(tmp)
        out = tmp / "out"
        out.mkdir()
        test_dir = write_files(method_files(render, method_id), tmp / "test")
        ref_img = metrics.read_image(write_files({f"{pass_name}.exr": ref["files"][f"{pass_name}.exr"]},
                                                 tmp / "ref") / f"{pass_name}.exr")
        test = metrics.read_image(test_dir / f"{pass_name}.exr")
        res = metrics.compare(ref_img, test)
        if ids is not None:
            res.update(_coverage(ref_img, test, ids, test_dir, facts.get("same_geometry"), tmp / "ids"))
        if pass_name == "beauty":
            t_flip = time.process_time()
            hdr = metrics.flip(ref_img, test, hdr=True)
            ldr = metrics.flip(metrics.linear_to_srgb(metrics.rgb(ref_img)),
                               metrics.linear_to_srgb(metrics.rgb(test)), hdr=False)
            res["flip_s"] = time.process_time() - t_flip  # the benchmark reports FLIP's share of the work
            res.update(flip_mean=hdr["flip_mean"], flip_median=hdr["flip_median"],
                       flip_ldr_mean=ldr["flip_mean"], flip_ldr_median=ldr["flip_median"])
            metrics.write_png(out / "flip.png", metrics.false_colour(hdr["map"], "magma"))
        err = metrics.abs_error(ref_img, test)
        for g in metrics.HEATMAP_GAINS:
            metrics.write_png(out / f"heat_g{g}.png", metrics.false_colour(err * g))
        metrics.write_preview(out / "test.png", test)

        # measured against predicted: the models core at the pixels' x, eq. (2)
        x = metrics.read_image(test_dir / "x.exr")[:, :, 0]
        res["by_x"] = metrics.error_by_x(x, err)
        if exact is not None:
            exact_dir = write_files(method_files(exact, "exact"), tmp / "exact")
            res.update(_predicted(models.get(method_id), x, exact_dir, test_dir, facts["exponents"]))
        res["compare_s"] = time.process_time() - t_start
        files = {p.name: p.read_bytes() for p in sorted(out.iterdir())}
    files["metrics.json"] = (json.dumps(cache.clean_json(res), indent=1) + "\n").encode()
    return {"metrics": res, "files": files, "worker": worker_name()}


def _coverage(ref_img, test, ids: dict, test_dir: Path, same: dict | None, folder: Path) -> dict:
    """Coverage (pixels where the renderers see different objects) and shading on the others."""
    from phong_approx.core import coverage

    from .. import render_povray

    if not (test_dir / "objid.exr").is_file():
        return {"coverage_note": "no object-id pass in the Blender render"}
    from .. import metrics

    png = write_files(ids["files"], folder) / "id.png"
    try:
        ref_ids = coverage.decode_ids(render_povray.load_image(png), coverage.ID_SCALE)
        test_ids = coverage.decode_ids(metrics.read_image(test_dir / "objid.exr"))
        parts = coverage.baseline_parts(ref_img, test, ref_ids, test_ids, same)
    except ValueError as e:  # anti-aliased ids cannot be decoded: no coverage figure, said so
        return {"coverage_note": str(e)}
    cov, sh = parts["coverage"], parts["shading"]
    return {"coverage_mismatch": cov["coverage_mismatch"], "hit_fraction": cov["hit_fraction"],
            "coverage_kinds": {k: cov[k] for k in ("ref_only", "test_only", "different")},
            "shading_mean_abs": sh["mean_abs"], "shading_max_abs": sh["max_abs"],
            "shading_fail_fraction": sh["fail_fraction"]}


def _predicted(method, x: np.ndarray, exact_dir: Path, test_dir: Path, exponents: list) -> dict:
    """Predicted error of ``method`` from x (and n where the scene has one), eq. (2); see module doc."""
    from phong_approx.core import models

    from .. import cache, metrics

    n = exponents[0] if len(exponents) == 1 else None
    spec_exact = metrics.read_image(exact_dir / "specular.exr")
    spec_m = metrics.read_image(test_dir / "specular.exr")
    res = {}
    if cache.method_fingerprint(method) == cache.method_fingerprint(models.get("exact")):
        pred = metrics.rgb(spec_exact)  # S = cos^n = 2^x, eq. (2): the exact pass itself, for any n
    else:
        pred = metrics.predicted_specular(method, x, spec_exact, n=n)
    diff_bl = np.abs(metrics.rgb(spec_m).astype(np.float64) - metrics.rgb(spec_exact))
    res["blender_vs_exact_mean_abs"] = float(diff_bl.mean())
    if pred is not None:
        perr = np.abs(pred.astype(np.float64) - metrics.rgb(spec_exact))
        res["predicted_mean_abs"] = float(perr.mean())
        res["predicted_max_abs"] = float(perr.max())
        res["predicted_basis"] = "x" if metrics.x_only(method) or n is None else f"x, n={n:g}"
        res["predicted_by_x"] = metrics.error_by_x(x, perr.max(axis=2))
    else:
        res["predicted_basis"] = ("needs n: the scene has several phong_size values "
                                  f"({', '.join(f'{v:g}' for v in exponents[:6])})"
                                  if exponents else "needs n: unknown")
    return res
