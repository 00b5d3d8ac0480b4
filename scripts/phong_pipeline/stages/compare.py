"""Stage 5, compare: a POV-Ray reference and a Blender render (bytes) → metrics and heatmaps (bytes).

Per (scene, method, pass): OpenImageIO's comparison with p99 and fail_fraction
(:func:`phong_pipeline.metrics.compare`); the coverage comparison (pixels where the renderers see
different objects, :mod:`phong_approx.core.coverage`) and shading on the others; HDR-FLIP on the
linear beauty pass and LDR-FLIP on its sRGB version (the specular pass alone is not an image anyone
looks at; ``--flip`` chooses); heatmaps at every gain; and the models' *predicted* error
(:func:`phong_pipeline.metrics.prediction_record`): |Σᵢ Kᵢ·(S(xᵢ, n) − 2^xᵢ)| from every light's
x = n·log2(cos γ), eq. (2), weight K and the per-pixel n, beside the measured Blender-vs-exact error.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from . import scratch, worker_name
from .extract import write_files


def method_files(render: dict, method: str) -> dict:
    """The files of ``method`` in a Blender stage result (fresh or loaded from the cache)."""
    return render["methods"][method]["files"]


def compare_task(ref: dict, render: dict, exact: dict, aovs: dict, pass_name: str, method_id: str,
                 facts: dict, ids: dict | None = None, flip: str = "hdr,ldr") -> dict:
    """``{"metrics": {...}, "files": {heat_g*.png, test.png, flip.png?, metrics.json}}`` (module doc).

    ``render`` / ``exact``: Blender stage results holding ``method_id``'s / exact's files (the same
    render or not: their pixels are the same either way); ``aovs``: the scene's per-light AOVs and
    object ids (``{"shared": {"files"}}``); ``facts``: :func:`.extract.compare_facts`; ``ids``: the
    POV-Ray id pass (PNG and sidecar); ``flip``: the ``--flip`` choice (:mod:`phong_pipeline.flip_eval`).
    """
    from .. import cache, flip_eval, metrics

    t_start = time.process_time()  # CPU time of this worker (FLIP's own threads included)
    with scratch("pa-compare-") as tmp:
        tmp = Path(tmp)
        out = tmp / "out"
        out.mkdir()
        test_dir = write_files(method_files(render, method_id), tmp / "test")
        exact_dir = write_files(method_files(exact, "exact"), tmp / "exact")
        shared = write_files(aovs["shared"]["files"], tmp / "shared")
        ref_img = metrics.read_image(write_files({f"{pass_name}.exr": ref["files"][f"{pass_name}.exr"]},
                                                 tmp / "ref") / f"{pass_name}.exr")
        test = metrics.read_image(test_dir / f"{pass_name}.exr")
        res = metrics.compare(ref_img, test)
        if ids is not None:
            res.update(_coverage(ref_img, test, ids, shared, facts.get("same_geometry"), tmp / "ids"))
        if pass_name == "beauty":
            t_flip = time.process_time()
            f = metrics.flip_pair(ref_img, test, passes=flip_eval.parse_choice(flip), threads=1)
            res["flip_s"] = time.process_time() - t_flip  # the benchmark reports FLIP's share of the work
            res.update({k: f[k] for k in ("flip_mean", "flip_median", "flip_ldr_mean", "flip_ldr_median")})
            if f.get("map") is not None:
                metrics.write_png(out / "flip.png", metrics.false_colour(f["map"], "magma"))
        err = metrics.abs_error(ref_img, test)
        for g in metrics.HEATMAP_GAINS:
            metrics.write_png(out / f"heat_g{g}.png", metrics.false_colour(err * g))
        metrics.write_preview(out / "test.png", test)

        # measured against predicted: the models core at every light's x and the pixel's n, eq. (2)
        x = metrics.read_image(shared / "x.exr")[:, :, 0]  # the first light's x, for the error-by-x plot
        res["by_x"] = metrics.error_by_x(x, err)
        res["by_n"] = _max_by_n(metrics.read_image(shared / "n.exr")[:, :, 0], err)
        res.update(metrics.prediction_record(method_id, shared, test_dir, exact_dir))
        res["compare_s"] = time.process_time() - t_start
        files = {p.name: p.read_bytes() for p in sorted(out.iterdir())}
    files["metrics.json"] = (json.dumps(cache.clean_json(res), indent=1) + "\n").encode()
    return {"metrics": res, "files": files, "worker": worker_name()}


def _max_by_n(n, err) -> dict:
    """The largest per-pixel error per phong_size n (the per-pixel n AOV; n ≤ 0 is the background),
    for the report's error-against-n plot on every scene, whatever mix of n it has."""
    import numpy as np

    sel = n > 0
    values, inv = np.unique(n[sel], return_inverse=True)
    worst = np.zeros(values.size)
    np.maximum.at(worst, inv, np.asarray(err, dtype=np.float64)[sel])
    return {"n": values.tolist(), "max_abs": worst.tolist()}


def _coverage(ref_img, test, ids: dict, shared: Path, same: dict | None, folder: Path) -> dict:
    """Coverage (pixels where the renderers see different objects) and shading on the others."""
    from phong_approx.core import coverage

    from .. import metrics, render_povray

    if not (shared / "objid.exr").is_file():
        return {"coverage_note": "no object-id pass in the Blender render"}
    png = write_files(ids["files"], folder) / "id.png"
    try:
        ref_ids = coverage.decode_ids(render_povray.load_image(png), coverage.ID_SCALE)
        test_ids = coverage.decode_ids(metrics.read_image(shared / "objid.exr"))
        parts = coverage.baseline_parts(ref_img, test, ref_ids, test_ids, same)
    except ValueError as e:  # anti-aliased ids cannot be decoded: no coverage figure, said so
        return {"coverage_note": str(e)}
    cov, sh = parts["coverage"], parts["shading"]
    return {"coverage_mismatch": cov["coverage_mismatch"], "hit_fraction": cov["hit_fraction"],
            "coverage_kinds": {k: cov[k] for k in ("ref_only", "test_only", "different")},
            "shading_mean_abs": sh["mean_abs"], "shading_max_abs": sh["max_abs"],
            "shading_fail_fraction": sh["fail_fraction"]}
