"""MaterialX 1.39 export: one ``nodedef`` per method with a ``nodegraph`` of standard nodes.

``ND_phong_approx_<id>_float`` (node ``phong_approx_<id>``) has float inputs ``cos_gamma`` and
``n`` and a float output ``out``; ``NG_phong_approx_<id>_float`` implements it with MaterialX's
stdlib nodes only, one small group of nodes per ``Op`` of the method's program:

* ``fma`` is ``multiply`` then ``add``; ``lt`` and ``select`` are ``ifgreater``;
* ``log2(a)`` is ``ln(a > 0 ? a : 1)·log2(e)`` and ``exp2(a)`` is ``exp(a·ln 2)`` (MaterialX has
  neither), which keeps Cycles' safe log2 (0 for a ≤ 0) and rounds within float32 precision;
* constants that MaterialX's generators would print inexactly (see :func:`printable`) are a
  ``divide`` of two exactly printed numbers;
* ``div``, ``sqrt``, ``acos`` and ``pow`` keep their safe semantics with ``ifequal``/``max``/``clamp``,
  and for ``pow`` the sign and zero cases computed as in the GLSL export (``pow`` of a negative
  base is undefined in GLSL, one of MaterialX's targets).

:func:`check` validates a document with MaterialX's own ``validate()`` against its standard
libraries and, since ``validate()`` accepts a node of an unknown category, also checks that every
node resolves to a stdlib nodedef.
"""

from __future__ import annotations

import math

import numpy as np
from phong_approx.core import models

from . import clike, common

LOG2E = 1.0 / math.log(2.0)
LN2 = math.log(2.0)
FLT_MAX = 3.4028234663852886e38


def nodedef_name(method_id: str) -> str:
    return f"ND_{common.function_name(method_id)}_float"


def nodegraph_name(method_id: str) -> str:
    return f"NG_{common.function_name(method_id)}_float"


def printable(v: float) -> bool:
    """Whether "%f" (6 decimals) gives back the float32 constant ``v``.

    MaterialX 1.39.5's shader generators print every constant input that way: 2^-100 (the x
    prologue's clamp, eq. (2)) would become 0 and most coefficients would lose digits. A constant
    that does not survive it is written as ``divide(C, 2^k)``, C an integer below 2^24: both print
    exactly and the quotient is the float32 constant exactly.
    """
    return float(np.float32(f"{common.f32(v):.6f}")) == common.f32(v)


def exact_ratio(v: float) -> tuple[float, float]:
    """(C, 2^k) with C an integer, |C| < 2^24, and C / 2^k == v in float32 exactly."""
    m, e = math.frexp(common.f32(v))  # v = m·2^e, 0.5 <= |m| < 1, 24 significant bits
    num, k = m * 2.0**24, 24 - e
    while k > 0 and num == int(num) and int(num) % 2 == 0:
        num, k = num / 2, k - 1
    if k < 0:  # |v| >= 2^24: an integer, which printable() accepts; kept for completeness
        return v, 1.0
    return num, 2.0**k


class _Graph:
    """Adds stdlib nodes to one nodegraph; operands are node names, interface names or constants."""

    def __init__(self, ng):
        self.ng = ng

    def _feed(self, node, port: str, a) -> None:
        inp = node.addInput(port, "float")
        if isinstance(a, tuple):  # ("if", name): an interface input of the nodedef
            inp.setInterfaceName(a[1])
        elif isinstance(a, str):
            inp.setNodeName(a)
        elif printable(a):
            inp.setValueString(common.literal(a))
        else:  # see printable(): an integer over a power of two, both printed exactly
            num, den = exact_ratio(a)
            c = self.node("divide", f"{node.getName()}_{port}_c", in1=num, in2=den)
            inp.setNodeName(c)

    def node(self, category: str, name: str, **ports) -> str:
        n = self.ng.addNode(category, name, "float")
        for port, a in ports.items():
            self._feed(n, port, a)
        return name

    def emit(self, o: models.Op, args) -> str:
        """The nodes of one op; returns the name of the node carrying its value."""
        out, a = o.out, args
        simple = {"add": "add", "sub": "subtract", "mul": "multiply", "max": "max", "min": "min"}
        if o.op in simple:
            return self.node(simple[o.op], out, in1=a[0], in2=a[1])
        if o.op == "fma":
            p = self.node("multiply", out + "_mul", in1=a[0], in2=a[1])
            return self.node("add", out, in1=p, in2=a[2])
        if o.op == "lt":  # a < b  <=>  b > a
            return self.node("ifgreater", out, value1=a[1], value2=a[0], in1=1.0, in2=0.0)
        if o.op == "select":
            return self.node("ifgreater", out, value1=a[0], value2=0.5, in1=a[1], in2=a[2])
        if o.op == "div":
            d = self.node("ifequal", out + "_den", value1=a[1], value2=0.0, in1=1.0, in2=a[1])
            q = self.node("divide", out + "_q", in1=a[0], in2=d)
            return self.node("ifequal", out, value1=a[1], value2=0.0, in1=0.0, in2=q)
        if o.op == "log2":
            s = self.node("ifgreater", out + "_arg", value1=a[0], value2=0.0, in1=a[0], in2=1.0)
            ln = self.node("ln", out + "_ln", **{"in": s})
            return self.node("multiply", out, in1=ln, in2=LOG2E)
        if o.op == "exp2":
            e = self.node("multiply", out + "_arg", in1=a[0], in2=LN2)
            return self.node("exp", out, **{"in": e})
        if o.op == "sqrt":
            c = self.node("max", out + "_arg", in1=a[0], in2=0.0)
            return self.node("sqrt", out, **{"in": c})
        if o.op == "acos":
            c = self.node("clamp", out + "_arg", **{"in": a[0], "low": -1.0, "high": 1.0})
            return self.node("acos", out, **{"in": c})
        if o.op == "cos":
            return self.node("cos", out, **{"in": a[0]})
        if o.op == "clamp":
            return self.node("clamp", out, **{"in": a[0], "low": 0.0, "high": 1.0})
        if o.op == "pow":
            return self._pow(out, a[0], a[1])
        raise ValueError(f"op {o.op!r} has no MaterialX form")

    def _pow(self, out, a, b) -> str:
        # m = a == 0 ? (b > 0 ? 0 : inf) : |a|^b ; sign = a < 0 ? (b integral ? ±1 : 0) : 1 ; b == 0 -> 1
        absa = self.node("absval", out + "_abs", **{"in": a})
        pw = self.node("power", out + "_pow", in1=absa, in2=b)
        inf = self.node("multiply", out + "_inf", in1=FLT_MAX, in2=2.0)  # overflows to +inf at run time
        zero = self.node("ifgreater", out + "_zero", value1=b, value2=0.0, in1=0.0, in2=inf)
        m = self.node("ifequal", out + "_mag", value1=a, value2=0.0, in1=zero, in2=pw)
        fl = self.node("floor", out + "_floor", **{"in": b})
        md = self.node("modulo", out + "_mod", in1=b, in2=2.0)
        odd = self.node("ifequal", out + "_odd", value1=md, value2=0.0, in1=1.0, in2=-1.0)
        integral = self.node("ifequal", out + "_int", value1=b, value2=fl, in1=odd, in2=0.0)
        sign = self.node("ifgreater", out + "_sign", value1=0.0, value2=a, in1=integral, in2=1.0)
        sm = self.node("multiply", out + "_sm", in1=sign, in2=m)
        return self.node("ifequal", out, value1=b, value2=0.0, in1=1.0, in2=sm)


def add_method(doc, m: models.Method, max_error: float | None) -> None:
    fn = common.function_name(m.id)
    nd = doc.addNodeDef(nodedef_name(m.id), "float", fn)
    nd.setNodeGroup("math")
    nd.setDocString(" ".join(common.header_lines(m, max_error)))
    for name in (common.PARAM["t"], common.PARAM["n"]):
        nd.addInput(name, "float").setValueString("1.0")
    ng = doc.addNodeGraph(nodegraph_name(m.id))
    ng.setNodeDef(nd)
    g = _Graph(ng)
    names = {k: ("if", v) for k, v in common.PARAM.items()}
    for o in clike.live_ops(m):
        common.var_name(o.out)  # the same name check as the other languages
        args = [names[a] if isinstance(a, str) else common.f32(a) for a in o.args]
        names[o.out] = g.emit(o, args)
    res = names[m.output]
    output = ng.addOutput("out", "float")
    if isinstance(res, tuple):  # the output is an input: pass it through a node
        res = g.node("dot", "passthrough", **{"in": res})
    output.setNodeName(res)


def document(methods=None, max_errors=None):
    import MaterialX as mx

    methods = common.resolve(methods)
    if max_errors is None:
        max_errors = common.max_errors(methods)
    doc = mx.createDocument()
    doc.setDocString("Phong Approx: cheap Phong highlights, generated by `phong-approx export --lang mtlx` "
                     "from addon/core/models.py. Each nodedef approximates max(cos_gamma, 0)^n.")
    for m in methods:
        add_method(doc, m, max_errors.get(m.id))
    return doc


def export(methods=None, max_errors=None) -> str:
    import MaterialX as mx

    return mx.writeToXmlString(document(methods, max_errors))


def own_nodedefs(doc) -> list:
    """The nodedefs of ``doc`` itself (``getNodeDefs()`` also lists the data library's)."""
    return [c for c in doc.getChildren() if c.getCategory() == "nodedef"]


def stdlib():
    """MaterialX's standard data libraries, as shipped in the pinned wheel."""
    import MaterialX as mx

    lib = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), lib)
    return lib


def check(doc, lib=None) -> list[str]:
    """Problems of ``doc`` (empty when none): MaterialX's ``validate()`` and unresolved nodes."""
    lib = lib or stdlib()
    doc.setDataLibrary(lib)
    ok, msg = doc.validate()
    problems = [] if ok else [msg.strip()]
    for ng in [c for c in doc.getChildren() if c.getCategory() == "nodegraph"]:
        for node in ng.getNodes():
            if node.getNodeDef() is None:
                problems.append(f"{ng.getName()}/{node.getName()}: no stdlib nodedef for <{node.getCategory()}>")
    return problems


def generate(doc, target: str, lib=None) -> dict[str, str]:
    """Source generated by MaterialX's ``target`` generator ('glsl' or 'osl') for an instance of each
    nodedef: {nodedef name: pixel-stage source}. Raises on any generator error."""
    import MaterialX as mx
    from MaterialX import PyMaterialXGenShader as mx_gen

    if target == "glsl":
        from MaterialX import PyMaterialXGenGlsl as mod

        gen = mod.GlslShaderGenerator.create()
    elif target == "osl":
        from MaterialX import PyMaterialXGenOsl as mod

        gen = mod.OslShaderGenerator.create()
    else:
        raise ValueError(f"unknown MaterialX target {target!r}")
    lib = lib or stdlib()
    doc.setDataLibrary(lib)
    ctx = mx_gen.GenContext(gen)
    ctx.registerSourceCodeSearchPath(mx.getDefaultDataSearchPath())
    out = {}
    for nd in own_nodedefs(doc):
        inst = doc.addNode(nd.getNodeString(), "inst_" + nd.getName(), "float")
        inst.setNodeDefString(nd.getName())
        try:
            shader = gen.generate(inst.getName(), inst, ctx)
            out[nd.getName()] = shader.getSourceCode(mx_gen.PIXEL_STAGE)
        finally:
            doc.removeNode(inst.getName())
    return out
