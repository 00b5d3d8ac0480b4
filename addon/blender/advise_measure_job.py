"""The renders of Choose Methods (Measured), run in a child process on a saved copy of the user's file.

``blender -b --factory-startup --python advise_measure_job.py -- job.json`` (Blender), or
``python advise_measure_job.py job.json`` where Blender is the ``bpy`` module, as
:mod:`compare_job`. It opens the copy as the comparison pipeline does
(:func:`render_contract.open_and_prepare`: materials converted, the contract's Cycles settings: one
sample at each pixel's centre, no bounces), sets every material's ambient and diffuse to 0 (so a
render's pixels are the specular term alone), renders the view once per method of ``methods``
(``materials.set_method`` on every material between renders) into ``<method>.exr``, then paints
each material its id (:func:`phong_approx.core.contract.material_id`, the pipeline's "matid") as an
emission and renders ``ids.exr``. ``job.json``: ``blend``, ``scene``, ``methods``, ``width``,
``height``, ``out_dir``; the answer is ``out_dir/child.json`` (``ok``, ``message``, ``warnings``,
``files`` {method: file}, ``ids_file``, ``material_ids`` {user material name: id}).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import compare_job  # noqa: E402  (its bootstrap(): this extension's package as phong_approx)


def _paint_ids(mats) -> dict:
    """Every converted material's surface: an emission of its user material's id; {user name: id}."""
    from phong_approx.blender import object_id
    from phong_approx.core.contract import material_id

    ids = {}
    for mat in mats:
        nt = mat.node_tree
        out = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputMaterial" and n.is_active_output), None)
        if out is None:
            continue
        source = mat.get(object_id.SOURCE_KEY, mat.name) or None
        mid = material_id(source)
        if source is not None:
            ids[source] = mid
        em = nt.nodes.new("ShaderNodeEmission")
        em.inputs["Color"].default_value = (float(mid), float(mid), float(mid), 1.0)
        em.inputs["Strength"].default_value = 1.0
        nt.links.new(em.outputs[0], out.inputs["Surface"])
    return ids


def run(job: dict) -> dict:
    import bpy
    from phong_approx.blender import materials, render_contract, scene_data

    out = Path(job["out_dir"])
    w, h = int(job["width"]), int(job["height"])
    scene, warnings, mats = render_contract.open_and_prepare(job["blend"], "exact", True, w / h,
                                                             scene=job.get("scene"))
    for mat in mats:
        materials.set_params(mat, ambient=0.0, diffuse=0.0)
    files = {}

    def render(path):
        render_contract.apply_render_settings(scene, w, h, output=path)
        render_contract.rgb_exr_output(scene, path)
        with scene_data.blender_quiet() as q:
            bpy.ops.render.render(write_still=True)
        if not path.is_file():
            raise RuntimeError("Blender wrote no image:\n" + "\n".join(q.text.splitlines()[-8:]))

    for method in job["methods"]:
        for mat in mats:
            materials.set_method(mat, method)
        render(out / f"{method}.exr")
        files[method] = f"{method}.exr"
    ids = _paint_ids(mats)
    render(out / "ids.exr")
    return {"ok": True, "message": "ok", "warnings": list(dict.fromkeys(warnings)), "files": files,
            "ids_file": "ids.exr", "material_ids": ids, "width": w, "height": h}


if __name__ == "__main__":
    compare_job.serve(run)
