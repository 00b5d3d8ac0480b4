"""Materials without a Principled BSDF, mapped to a finish the way the Principled mapping is.

Older files (Blender 2.7x) build their materials from a Diffuse BSDF, a Glossy BSDF (or the old
Anisotropic BSDF), or a Mix Shader of the two. :func:`legacy_params` maps the shader feeding the
active Material Output (the Principled mapping's defaults where the shader has no equivalent,
``mapping.DEFAULT_*``):

* Diffuse BSDF → pigment = its Color, ambient 0.1, diffuse 0.6, phong 0 (it has no highlight);
* Glossy BSDF → pigment = its Color, ambient 0.1, diffuse 0, phong 1, phong_size from its roughness
  (``mapping.roughness_to_phong_size``, as the Principled BSDF's);
* Mix Shader (a constant factor f) of a Diffuse and a Glossy BSDF → pigment = the diffuse Color,
  diffuse 0.6·(1 − f), phong f, phong_size from the glossy roughness.

A linked Color or Roughness gives its socket's own value (as for the Principled BSDF). Anything
else returns None (the default Principled's finish, as before). :data:`NOTES` says what was mapped.
"""

from __future__ import annotations

from . import mapping

NOTES = {
    "diffuse": "its Diffuse BSDF is mapped like a Principled BSDF: pigment = its Color, no highlight (phong 0)",
    "glossy": "its Glossy BSDF is mapped like a Principled BSDF: pigment = its Color, diffuse 0, phong 1, "
              "phong_size from its roughness",
    "diffuse+glossy": "its Mix of a Diffuse and a Glossy BSDF is mapped like a Principled BSDF: pigment = the "
                      "diffuse Color, diffuse 0.6·(1 − Fac), phong Fac, phong_size from the glossy roughness",
}
GLOSSY = {"BSDF_GLOSSY", "BSDF_ANISOTROPIC"}


def surface(material):
    """The node feeding the active Material Output's Surface, or None."""
    nt = material.node_tree if material is not None and material.use_nodes else None
    if nt is None:
        return None
    for out in nt.nodes:
        if out.type == "OUTPUT_MATERIAL" and out.is_active_output:
            links = out.inputs["Surface"].links
            return links[0].from_node if links else None
    return None


def _colour(node) -> tuple:
    return tuple(float(c) for c in node.inputs["Color"].default_value[:3])


def _roughness(node) -> float:
    sock = node.inputs.get("Roughness")
    return float(sock.default_value) if sock is not None else 0.5


def legacy_params(material) -> tuple[dict, str] | None:
    """(params, source) for a Diffuse / Glossy / Mix-of-both material (module doc), else None."""
    node = surface(material)
    if node is None:
        return None
    base = {"ambient": mapping.DEFAULT_AMBIENT}
    if node.type == "BSDF_DIFFUSE":
        return {**base, "pigment": _colour(node), "diffuse": mapping.DEFAULT_DIFFUSE, "phong": 0.0,
                "phong_size": mapping.roughness_to_phong_size(0.5)}, "diffuse"
    if node.type in GLOSSY:
        return {**base, "pigment": _colour(node), "diffuse": 0.0, "phong": mapping.DEFAULT_PHONG,
                "phong_size": mapping.roughness_to_phong_size(_roughness(node))}, "glossy"
    if node.type == "MIX_SHADER" and not node.inputs[0].is_linked:
        a, b = (s.links[0].from_node if s.links else None for s in (node.inputs[1], node.inputs[2]))
        kinds = [getattr(n, "type", None) for n in (a, b)]
        f = min(max(float(node.inputs[0].default_value), 0.0), 1.0)
        if kinds[0] == "BSDF_DIFFUSE" and kinds[1] in GLOSSY:
            dif, glo, g = a, b, f
        elif kinds[1] == "BSDF_DIFFUSE" and kinds[0] in GLOSSY:
            dif, glo, g = b, a, 1.0 - f
        else:
            return None
        return {**base, "pigment": _colour(dif), "diffuse": mapping.DEFAULT_DIFFUSE * (1.0 - g),
                "phong": mapping.DEFAULT_PHONG * g,
                "phong_size": mapping.roughness_to_phong_size(_roughness(glo))}, "diffuse+glossy"
    return None
