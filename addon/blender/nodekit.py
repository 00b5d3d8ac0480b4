"""The node builder and the per-light shading blocks shared by every Phong Approx node group.

:class:`Builder` adds Math / Vector Math / Mix / group nodes to a tree (laid out in columns);
:func:`light_geometry`, :func:`ambient_diffuse` and :func:`specular_term` are the pieces of eq. (1)
for one light that the artist material's Phong group (``nodes``) and the comparison material's
Light Terms group (``comparison``) both build, so both compute the same float32 operations in the
same order. The light's inputs follow the light-type spec (:mod:`phong_approx.core.lights`).
"""

from __future__ import annotations

import bpy

FLOAT, COLOR, VECTOR, SHADER = "NodeSocketFloat", "NodeSocketColor", "NodeSocketVector", "NodeSocketShader"
LIGHT_EPSILON = 1e-10  # POV-Ray's EPSILON in its "light behind the surface" test

# the inputs of one light on the Phong and Light Terms groups (core.lights.node_constants / drivers)
LIGHT_INPUTS = (
    ("INPUT", "Light Type", FLOAT, 0.0),
    ("INPUT", "Light Vector", VECTOR, (0.0, 0.0, 10.0)),
    ("INPUT", "Light Color", COLOR, (1.0, 1.0, 1.0, 1.0)),
    ("INPUT", "Spot", FLOAT, 0.0),
    ("INPUT", "Spot Axis", VECTOR, (0.0, 0.0, -1.0)),
    ("INPUT", "Spot Outer", FLOAT, 0.0),
    ("INPUT", "Spot Inner", FLOAT, 0.0),
    ("INPUT", "Spot Tightness", FLOAT, 0.0),
)


def io_nodes(tree):
    gin = tree.nodes.new("NodeGroupInput")
    gout = tree.nodes.new("NodeGroupOutput")
    return gin, gout


def sock(sockets, identifier):
    for s in sockets:
        if s.identifier == identifier:
            return s
    raise KeyError(identifier)


class Builder:
    """Adds nodes to a tree, laying them out in columns (readable when opened in the editor)."""

    def __init__(self, tree, x0=0.0):
        self.tree = tree
        self.col = 0
        self.row = 0
        self.x0 = x0

    def place(self, node):
        node.location = (self.x0 + 180.0 * self.col, -160.0 * self.row)
        self.row += 1
        if self.row >= 6:
            self.row = 0
            self.col += 1
        return node

    def link(self, src, dst):
        self.tree.links.new(src, dst)

    def feed(self, socket, value):
        """Connect a socket or set a constant."""
        if isinstance(value, bpy.types.NodeSocket):
            self.link(value, socket)
        else:
            socket.default_value = value

    def math(self, operation, *args, label=""):
        node = self.place(self.tree.nodes.new("ShaderNodeMath"))
        node.operation = operation
        node.use_clamp = False
        if label:
            node.label = label
        for i, a in enumerate(args):
            self.feed(node.inputs[i], a)  # Math inputs are all called "Value": index them
        return node.outputs[0]

    def vmath(self, operation, *args, label=""):
        node = self.place(self.tree.nodes.new("ShaderNodeVectorMath"))
        node.operation = operation
        if label:
            node.label = label
        vec_inputs = [s for s in node.inputs if s.identifier.startswith("Vector")]
        scale = sock(node.inputs, "Scale")
        for i, a in enumerate(args):
            if operation == "SCALE" and i == 1:
                self.feed(scale, a)
            else:
                self.feed(vec_inputs[i], a)
        out = "Value" if operation in ("DOT_PRODUCT", "LENGTH", "DISTANCE") else "Vector"
        return sock(node.outputs, out)

    def mix(self, data_type, factor, a, b, label=""):
        """(1 − f)·a + f·b: exactly a at f = 0 and b at f = 1 (a select, for 0/1 factors)."""
        node = self.place(self.tree.nodes.new("ShaderNodeMix"))
        node.data_type = data_type
        if data_type == "VECTOR":
            node.factor_mode = "UNIFORM"
        node.clamp_factor = True
        if label:
            node.label = label
        suffix = {"FLOAT": "Float", "VECTOR": "Vector", "RGBA": "Color"}[data_type]
        self.feed(sock(node.inputs, "Factor_Float"), factor)
        self.feed(sock(node.inputs, "A_" + suffix), a)
        self.feed(sock(node.inputs, "B_" + suffix), b)
        return sock(node.outputs, "Result_" + suffix)

    def group(self, subtree, label=""):
        node = self.place(self.tree.nodes.new("ShaderNodeGroup"))
        node.node_tree = subtree
        if label:
            node.label = label
        return node


def flip_and_reflect(b: Builder, normal, to_eye):
    """N facing the viewer (POV-Ray flips back faces) and R = 2(V·N)N − V, the mirrored eye ray.

    With D = −V the camera→point direction this is POV-Ray's R = D − 2(D·N)N.
    """
    nn = b.vmath("NORMALIZE", normal, label="N")
    v = b.vmath("NORMALIZE", to_eye, label="V")
    vn = b.vmath("DOT_PRODUCT", nn, v, label="V·N")
    back = b.math("LESS_THAN", vn, 0.0, label="back face")
    sign = b.math("MULTIPLY_ADD", back, -2.0, 1.0, label="±1")
    nf = b.vmath("SCALE", nn, sign, label="N facing viewer")
    vnf = b.math("MULTIPLY", vn, sign, label="V·N (facing)")
    two_vn = b.math("MULTIPLY", vnf, 2.0)
    r2 = b.vmath("SCALE", nf, two_vn)
    r = b.vmath("SUBTRACT", r2, v, label="R")
    return nf, r


def spot_attenuation(b: Builder, l_point, gin):
    """a(c) of :mod:`phong_approx.core.lights` (POV-Ray's spotlight), 1 exactly when Spot is 0.

    c = A·(−L): the cosine between the light's axis and the light→point direction.
    """
    axis = b.vmath("NORMALIZE", gin["Spot Axis"], label="A")
    c = b.math("MULTIPLY", b.vmath("DOT_PRODUCT", l_point, axis), -1.0, label="c = A·(P − light)")
    lo, hi = gin["Spot Outer"], gin["Spot Inner"]
    x0 = b.math("DIVIDE", b.math("SUBTRACT", c, lo), b.math("SUBTRACT", hi, lo), label="x")  # safe: 0 / 0 = 0
    x = b.math("MINIMUM", b.math("MAXIMUM", x0, 0.0), 1.0)
    smooth = b.math("MULTIPLY", b.math("MULTIPLY", x, x), b.math("MULTIPLY_ADD", x, -2.0, 3.0), label="x²(3 − 2x)")
    below = b.math("LESS_THAN", c, lo, label="c < outer")
    inside = b.math("SUBTRACT", 1.0, b.math("LESS_THAN", c, hi), label="c ≥ inner")
    spline = b.mix("FLOAT", inside, b.mix("FLOAT", below, smooth, 0.0), 1.0, label="spline")
    front = b.math("GREATER_THAN", c, 0.0, label="c > 0")
    pw = b.math("POWER", b.math("MAXIMUM", c, 0.0), gin["Spot Tightness"], label="c^tightness")
    a = b.math("MULTIPLY", b.math("MULTIPLY", pw, spline), front, label="a(c)")
    return b.mix("FLOAT", gin["Spot"], 1.0, a, label="attenuation")


def light_geometry(b: Builder, gin):
    """cos γ = R·L, max(N·L, 0), the "light in front" gate and the light's colour at the point.

    ``gin``: the group input's outputs (the :data:`LIGHT_INPUTS`). Shared by the Phong group and
    the comparison render's light-terms group, so both compute the same float32 operations in the
    same order.
    """
    geo = b.place(b.tree.nodes.new("ShaderNodeNewGeometry"))
    # Incoming points from the shaded point towards the camera (perspective and orthographic)
    nf, r = flip_and_reflect(b, geo.outputs["Normal"], geo.outputs["Incoming"])
    to_point = b.vmath("SUBTRACT", gin["Light Vector"], geo.outputs["Position"])
    l_point = b.vmath("NORMALIZE", to_point, label="L (point)")  # safe: zero stays zero
    l_sun = b.vmath("NORMALIZE", gin["Light Vector"], label="L (sun)")
    lv = b.mix("VECTOR", gin["Light Type"], l_point, l_sun, label="L")
    cos = b.vmath("DOT_PRODUCT", r, lv, label="cos γ = R·L")
    nl = b.vmath("DOT_PRODUCT", nf, lv, label="N·L")
    nl0 = b.math("MAXIMUM", nl, 0.0, label="max(N·L, 0)")
    # POV-Ray skips a light whose direction is behind the (viewer-facing) normal, highlight
    # included (Trace::ComputeOneDiffuseLight: N·L < EPSILON → return): gate the specular term
    behind = b.math("LESS_THAN", nl, LIGHT_EPSILON, label="light behind")
    lit = b.math("SUBTRACT", 1.0, behind, label="lit")
    # POV-Ray attenuates the light's colour (Attenuate_Light) before diffuse and highlight use it
    colour = b.vmath("SCALE", gin["Light Color"], spot_attenuation(b, l_point, gin), label="light colour at P")
    return cos, nl0, lit, colour


def ambient_diffuse(b: Builder, pigment, ambient, diffuse, light_color, nl0):
    """ambient·pigment and light·diffuse·pigment·max(N·L, 0), eq. (1) without its highlight."""
    amb = b.vmath("SCALE", pigment, ambient, label="ambient·pigment")
    lp = b.vmath("MULTIPLY", pigment, light_color, label="light·pigment")
    dnl = b.math("MULTIPLY", diffuse, nl0)
    dif = b.vmath("SCALE", lp, dnl, label="diffuse term")
    return amb, dif


def specular_term(b: Builder, phong, s, lit, light_color):
    """light·(phong·S)·lit: the highlight of one light, in this order (the pipeline relies on it)."""
    ps0 = b.math("MULTIPLY", phong, s)
    ps = b.math("MULTIPLY", ps0, lit)
    return b.vmath("SCALE", light_color, ps, label="specular term")
