"""A Blender material's Phong parameters, as the extraction and the render stage both read them: a
Phong Approx material's own, a Principled BSDF's mapping, a legacy Diffuse / Glossy mix, or a default."""

from __future__ import annotations


def params_for_material(mat) -> tuple[dict, str]:
    """(params, source) for a Blender material; source is "phong_approx", "principled", one of
    ``legacy_shaders.NOTES`` ("diffuse", "glossy", "diffuse+glossy") or "default".

    params: pigment (3 floats), ambient, diffuse, phong, phong_size, method. Phong Approx materials
    give theirs (``materials.material_params``); others go through ``materials.principled_to_params``
    of their Principled BSDF (``materials.find_principled``), a Diffuse / Glossy / Mix of both
    through ``legacy_shaders.legacy_params``, or a default Principled BSDF's (and for empty slots). The render stage converts user materials with exactly this
    function, so extraction and rendering agree.
    """
    from . import legacy_shaders, materials

    if materials.is_phong_material(mat):
        return _clean_params(materials.material_params(mat)), "phong_approx"
    node = materials.find_principled(mat)
    if node is not None:
        return _clean_params(materials.principled_to_params(node)), "principled"
    legacy = legacy_shaders.legacy_params(mat)
    if legacy is not None:
        return _clean_params(legacy[0]), legacy[1]
    return _clean_params(materials.principled_to_params(None)), "default"


def colour_socket(material, source: str):
    """The socket that gives ``material``'s pigment for its mapping ``source`` (:func:`params_for_material`):
    a Principled BSDF's Base Color, a Diffuse BSDF's Color; None for the others."""
    from . import legacy_shaders, materials

    if source == "principled":
        node = materials.find_principled(material)
        return None if node is None else node.inputs["Base Color"]
    if source == "diffuse":
        node = legacy_shaders.surface(material)
        return None if node is None else node.inputs["Color"]
    return None


def _clean_params(p) -> dict:
    pig = list(p["pigment"])[:3]
    return {
        "pigment": [float(c) for c in pig],
        "ambient": float(p["ambient"]),
        "diffuse": float(p["diffuse"]),
        "phong": float(p["phong"]),
        "phong_size": float(p["phong_size"]),
        "method": str(p.get("method", "exact")),
    }
