"""Node groups generated from the models core: one Blender node per :class:`~phong_approx.core.models.Op`.

Four kinds of group, all plain ``ShaderNodeTree`` data (a .blend keeps rendering them without
the add-on):

* ``"Phong Approx Specular: <id>"`` (:func:`ensure_specular_group`): inputs "Cos" (cos γ = R·L)
  and "N" (the exponent); outputs "Specular" (the method's S, eq. (1) or its approximation) and
  "X" (x = n·log2(max(cos γ, 2^-100)), eq. (2)).
* ``"Phong Approx Specular Vector: <id>"`` (:func:`ensure_specular_vector_group`): inputs
  "Normal", "To Light", "To Eye", "N"; outputs "Specular", "X", "Cos".
* ``"Phong Approx: <id>"`` (:func:`ensure_phong_group`): POV-Ray's
  ``finish { ambient a diffuse d phong p phong_size n }`` for one light, see the module
  ``materials`` for how a material sums one group per light::

      Color    = ambient·pigment + light·(diffuse·pigment·max(N·L, 0) + phong·S(t, n)·[N·L ≥ ε])
      Specular = light·phong·S(t, n)·[N·L ≥ ε],   t = R·L,   X = n·log2(max(t, 2^-100))

  with N facing the viewer, R the mirrored eye ray and [N·L ≥ ε] POV-Ray's own test that skips
  a light behind the surface, highlight included (``Trace::ComputeOneDiffuseLight``, ε = 1e-10).
* ``"Phong Approx Specular Set: <digest>"`` (:func:`ensure_specular_set_group`, for the pipeline's
  comparison material): inputs "Cos" and "N" as the specular group's; outputs "X" and one
  "Specular <id>" per method of the set: :func:`phong_approx.core.merged.merge`'s ONE program for
  all of them, each output the node-for-node same operations as that method's specular group
  (the same float32 value), the shared ones (x, the clamps, the wrapper's two) computed once.
* ``"Phong Approx Light Terms"`` (:func:`ensure_light_terms_group`, for the pipeline's comparison
  material, ``comparison.py``): the method-free part of the Phong group for one light (Cos, Lit,
  ambient + diffuse, K = light·phong·Lit), built by the same helpers (``nodekit.light_geometry``,
  ``nodekit.ambient_diffuse``, ``nodekit.specular_term``), so a method's colour computed from it is the Phong
  group's, operation for operation.

Robustness (outputs are finite for every input):

* the exponent is clamped, ``n ← max(N, N_MIN)`` with ``N_MIN = 2^-10``: n ≤ 0 would make
  ``cos^n`` infinite at cos γ = 0 and is meaningless for a highlight;
* cos γ is clamped above at 1 (``min(Cos, 1)``), below it every method guards itself (the
  programs clamp t first, see models.py);
* the light at the shaded point: the to-light vector is normalised with Blender's safe
  normalize (zero stays zero), so N·L = R·L = 0 there, a finite colour;
* back faces: the normal is flipped to face the viewer (N ← −N when N·V < 0, V the unit vector
  to the eye), as POV-Ray does.

So the specular group computes exactly ``models.evaluate(method, min(Cos, 1), max(N, N_MIN))``
in float32 (Blender's Math nodes have the same *safe* semantics the models core uses).

Each tree carries custom properties ``phong_approx_version`` (:data:`GROUP_VERSION`, bumped when
the node layout changes) and ``phong_approx_digest`` (a hash of the method's program): an add-on
that finds an older or different tree rebuilds it *in place* (same datablock, same interface
sockets), so materials using it keep their links; a tree made by a newer add-on is left alone.
"""

from __future__ import annotations

import hashlib

import bpy

from ..core import contract, merged, models
from . import nodekit
from .nodekit import COLOR as _COLOR
from .nodekit import FLOAT as _FLOAT
from .nodekit import LIGHT_EPSILON
from .nodekit import SHADER as _SHADER
from .nodekit import VECTOR as _VECTOR

GROUP_VERSION = 3  # 3: spot and area lights (the Spot inputs, the light colour attenuated)
N_MIN = contract.N_MIN  # exact in float32

SPECULAR_PREFIX = "Phong Approx Specular: "
SPECULAR_VECTOR_PREFIX = "Phong Approx Specular Vector: "
SPECULAR_SET_PREFIX = "Phong Approx Specular Set: "
PHONG_PREFIX = "Phong Approx: "

PROP_VERSION = "phong_approx_version"
PROP_DIGEST = "phong_approx_digest"
PROP_METHOD = "phong_approx_method"
PROP_KIND = "phong_approx_kind"

# models op → (Math node operation, how the args map onto its three "Value" inputs)
_MATH = {
    "add": "ADD", "sub": "SUBTRACT", "mul": "MULTIPLY", "fma": "MULTIPLY_ADD",
    "max": "MAXIMUM", "min": "MINIMUM", "lt": "LESS_THAN", "div": "DIVIDE",
    "pow": "POWER", "sqrt": "SQRT", "cos": "COSINE", "acos": "ARCCOSINE",
    "log2": "LOGARITHM",  # LOGARITHM(a, 2)
    "exp2": "POWER",      # POWER(2, a)
}


SPECULAR_INTERFACE = (
    ("INPUT", "Cos", _FLOAT, 1.0),
    ("INPUT", "N", _FLOAT, 20.0),
    ("OUTPUT", "Specular", _FLOAT, None),
    ("OUTPUT", "X", _FLOAT, None),
)
SPECULAR_VECTOR_INTERFACE = (
    ("INPUT", "Normal", _VECTOR, (0.0, 0.0, 1.0)),
    ("INPUT", "To Light", _VECTOR, (0.0, 0.0, 1.0)),
    ("INPUT", "To Eye", _VECTOR, (0.0, 0.0, 1.0)),
    ("INPUT", "N", _FLOAT, 20.0),
    ("OUTPUT", "Specular", _FLOAT, None),
    ("OUTPUT", "X", _FLOAT, None),
    ("OUTPUT", "Cos", _FLOAT, None),
)
PHONG_INTERFACE = (
    ("INPUT", "Pigment", _COLOR, (0.8, 0.8, 0.8, 1.0)),
    ("INPUT", "Ambient", _FLOAT, 0.1),
    ("INPUT", "Diffuse", _FLOAT, 0.6),
    ("INPUT", "Phong", _FLOAT, 1.0),
    ("INPUT", "Phong Size", _FLOAT, 40.0),
    *nodekit.LIGHT_INPUTS,
    ("OUTPUT", "Emission", _SHADER, None),
    ("OUTPUT", "Color", _COLOR, None),
    ("OUTPUT", "Specular", _COLOR, None),
    ("OUTPUT", "X", _FLOAT, None),
)


# --- names and versions (plain functions) --------------------------------------------------

def specular_group_name(method_id: str) -> str:
    return SPECULAR_PREFIX + method_id


def specular_vector_group_name(method_id: str) -> str:
    return SPECULAR_VECTOR_PREFIX + method_id


def phong_group_name(method_id: str) -> str:
    return PHONG_PREFIX + method_id


def method_digest(method: models.Method | None, kind: str) -> str:
    """Hash of everything a group is generated from: the program, the clamps, the kind."""
    if method is None:  # a method-free group (the light terms)
        return hashlib.sha1(repr((kind, LIGHT_EPSILON)).encode()).hexdigest()[:16]
    text = repr((kind, method.ops, method.output, N_MIN, models.T_MIN))
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def needs_rebuild(stored_version, stored_digest, digest: str) -> bool:
    """Rebuild trees made by an older add-on (or from another program); keep a newer add-on's."""
    if not isinstance(stored_version, int) or stored_version < GROUP_VERSION:
        return True
    if stored_version > GROUP_VERSION:
        return False
    return stored_digest != digest


# --- tree helpers ---------------------------------------------------------------------------

def _sync_interface(tree, spec) -> None:
    """Give ``tree`` exactly the sockets of ``spec``; keep existing ones (and their identifiers,
    hence the links of every group node using the tree) when they already match.

    Blender lists a tree's outputs before its inputs, so inputs and outputs are compared apart.
    """
    iface = tree.interface

    def sockets():
        return [it for it in iface.items_tree if it.item_type == "SOCKET"]

    def key(items):
        return {io: [(name, st) for i2, name, st in items if i2 == io] for io in ("INPUT", "OUTPUT")}

    have = key([(it.in_out, it.name, it.socket_type) for it in sockets()])
    want = key([(io, name, st) for io, name, st, _ in spec])
    if have != want:
        iface.clear()
        for io, name, st, _ in spec:
            iface.new_socket(name, in_out=io, socket_type=st)
    by_name = {(it.in_out, it.name): it for it in sockets()}
    for io, name, _st, default in spec:
        if default is not None:
            by_name[(io, name)].default_value = default


def ensure_group(name: str, kind: str, method: models.Method | None, spec, build) -> bpy.types.ShaderNodeTree:
    digest = method_digest(method, kind)
    tree = bpy.data.node_groups.get(name)
    if tree is not None and tree.bl_idname != "ShaderNodeTree":
        raise ValueError(f"node group {name!r} exists but is a {tree.bl_idname}, not a shader node group")
    if tree is not None and not needs_rebuild(tree.get(PROP_VERSION), tree.get(PROP_DIGEST), digest):
        return tree
    if tree is None:
        tree = bpy.data.node_groups.new(name, "ShaderNodeTree")
    return _rebuild(tree, kind, method, spec, build, digest)


def _rebuild(tree, kind, method, spec, build, digest) -> bpy.types.ShaderNodeTree:
    """Regenerate ``tree`` in place: same datablock, users keep pointing at it."""
    tree.nodes.clear()
    _sync_interface(tree, spec)
    build(tree, method)
    tree[PROP_VERSION] = GROUP_VERSION
    tree[PROP_DIGEST] = digest
    if method is not None:
        tree[PROP_METHOD] = method.id
    tree[PROP_KIND] = kind
    return tree


def emit_program(b: nodekit.Builder, method: models.Method, t, n) -> dict:
    """One node per op of ``method`` (models.Op), inputs ``t`` and ``n`` given as sockets.

    Returns the environment name → output socket. ``select(c, a, b)`` is a Mix (float) node with
    factor c, A = b, B = a; c is always an ``lt`` result (exactly 0 or 1) in our programs, other
    conditions get a GREATER_THAN(c, 0.5) node first so the semantics stay models' ``c > 0.5``.
    """
    env = {"t": t, "n": n}
    booleans = set()

    def arg(a):
        return env[a] if isinstance(a, str) else float(a)

    for o in method.ops:
        a = [arg(x) for x in o.args]
        if o.op == "select":
            cond = a[0]
            if not (isinstance(o.args[0], str) and o.args[0] in booleans):
                cond = b.math("GREATER_THAN", cond, 0.5, label=f"{o.out}: c > 0.5")
            env[o.out] = b.mix("FLOAT", cond, a[2], a[1], label=f"{o.out} = select")
            continue
        if o.op == "clamp":  # max(a, 0) with the Math node's Clamp: min(max(a, 0), 1), exactly
            env[o.out] = b.math("MAXIMUM", a[0], 0.0, label=f"{o.out} = clamp")
            env[o.out].node.use_clamp = True
            continue
        if o.op == "log2":
            a = [a[0], 2.0]
        elif o.op == "exp2":
            a = [2.0, a[0]]
        env[o.out] = b.math(_MATH[o.op], *a, label=f"{o.out} = {o.op}")
        if o.op == "lt":
            booleans.add(o.out)
    return env


def _wrapper(b: nodekit.Builder, gin):
    """t = min(Cos, 1), n = max(N, N_MIN): what every specular group feeds its program."""
    t = b.math("MINIMUM", gin.outputs["Cos"], 1.0, label="t = min(Cos, 1)")
    n = b.math("MAXIMUM", gin.outputs["N"], N_MIN, label="n = max(N, N_MIN)")
    return t, n


def _build_specular(tree, method):
    gin, gout = nodekit.io_nodes(tree)
    gin.location = (-300.0, 0.0)
    b = nodekit.Builder(tree)
    t, n = _wrapper(b, gin)
    env = emit_program(b, method, t, n)
    if "x" not in env:  # the method has no x of its own: compute eq. (2) for the X output
        xprog = models.X_PROGRAM
        env_x = emit_program(b, xprog, t, n)
        x = env_x["x"]
    else:
        x = env["x"]
    b.link(env[method.output], gout.inputs["Specular"])
    b.link(x, gout.inputs["X"])
    gout.location = (180.0 * (b.col + 1), 0.0)


def set_output(method_id: str) -> str:
    """The name of ``method_id``'s output on a specular set group."""
    return f"Specular {method_id}"


def _set_interface(program: merged.MergedProgram) -> tuple:
    return (*SPECULAR_INTERFACE[:2], ("OUTPUT", "X", _FLOAT, None),
            *(("OUTPUT", set_output(m), _FLOAT, None) for m in program.methods))


def _build_specular_set(tree, program: merged.MergedProgram):
    gin, gout = nodekit.io_nodes(tree)
    gin.location = (-300.0, 0.0)
    b = nodekit.Builder(tree)
    t, n = _wrapper(b, gin)
    env = emit_program(b, program.as_method(), t, n)
    b.link(env[program.x], gout.inputs["X"])
    for m, name in program.outputs.items():
        b.link(env[name], gout.inputs[set_output(m)])
    gout.location = (180.0 * (b.col + 1), 0.0)


def set_digest(program: merged.MergedProgram) -> str:
    """Hash of everything a specular set group is generated from."""
    text = repr(("specular-set", program.ops, program.outputs, program.x, N_MIN, models.T_MIN))
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def ensure_specular_set_group(method_ids) -> bpy.types.ShaderNodeTree:
    """``"Phong Approx Specular Set: <digest>"``: Cos, N → X and "Specular <id>" per method, ONE
    merged program (:func:`phong_approx.core.merged.merge`; reused while its digest matches)."""
    program = merged.merge(method_ids)
    digest = set_digest(program)
    name = SPECULAR_SET_PREFIX + digest
    tree = bpy.data.node_groups.get(name)
    if tree is not None and tree.bl_idname == "ShaderNodeTree" and tree.get(PROP_DIGEST) == digest \
            and tree.get(PROP_VERSION) == GROUP_VERSION:
        return tree
    if tree is None or tree.bl_idname != "ShaderNodeTree":
        tree = bpy.data.node_groups.new(name, "ShaderNodeTree")
    tree.nodes.clear()
    _sync_interface(tree, _set_interface(program))
    _build_specular_set(tree, program)
    tree[PROP_VERSION] = GROUP_VERSION
    tree[PROP_DIGEST] = digest
    tree[PROP_KIND] = "specular-set"
    return tree


def _build_specular_vector(tree, method):
    gin, gout = nodekit.io_nodes(tree)
    gin.location = (-300.0, 0.0)
    b = nodekit.Builder(tree)
    _nf, r = nodekit.flip_and_reflect(b, gin.outputs["Normal"], gin.outputs["To Eye"])
    lv = b.vmath("NORMALIZE", gin.outputs["To Light"], label="L")
    cos = b.vmath("DOT_PRODUCT", r, lv, label="cos γ = R·L")
    spec = b.group(ensure_specular_group(method.id))
    b.link(cos, spec.inputs["Cos"])
    b.link(gin.outputs["N"], spec.inputs["N"])
    b.link(spec.outputs["Specular"], gout.inputs["Specular"])
    b.link(spec.outputs["X"], gout.inputs["X"])
    b.link(cos, gout.inputs["Cos"])
    gout.location = (180.0 * (b.col + 1), 0.0)


def _build_phong(tree, method):
    gin, gout = nodekit.io_nodes(tree)
    gin.location = (-300.0, 0.0)
    b = nodekit.Builder(tree)
    cos, nl0, lit, light = nodekit.light_geometry(b, gin.outputs)
    spec = b.group(ensure_specular_group(method.id))
    b.link(cos, spec.inputs["Cos"])
    b.link(gin.outputs["Phong Size"], spec.inputs["N"])
    # colour = ambient·pigment + light·(diffuse·pigment·max(N·L, 0) + phong·S)
    amb, dif = nodekit.ambient_diffuse(b, gin.outputs["Pigment"], gin.outputs["Ambient"], gin.outputs["Diffuse"],
                                       light, nl0)
    spc = nodekit.specular_term(b, gin.outputs["Phong"], spec.outputs["Specular"], lit, light)
    c1 = b.vmath("ADD", amb, dif)
    col = b.vmath("ADD", c1, spc, label="colour")
    em = b.place(tree.nodes.new("ShaderNodeEmission"))
    b.link(col, em.inputs["Color"])
    em.inputs["Strength"].default_value = 1.0
    b.link(em.outputs["Emission"], gout.inputs["Emission"])
    b.link(col, gout.inputs["Color"])
    b.link(spc, gout.inputs["Specular"])
    b.link(spec.outputs["X"], gout.inputs["X"])
    gout.location = (180.0 * (b.col + 1), 0.0)


# --- the contract ---------------------------------------------------------------------------

def ensure_specular_group(method_id: str) -> bpy.types.ShaderNodeTree:
    """``"Phong Approx Specular: <id>"``: Cos, N → Specular, X (reused, rebuilt when outdated)."""
    method = models.get(method_id)
    return ensure_group(specular_group_name(method_id), "specular", method, SPECULAR_INTERFACE, _build_specular)


def ensure_specular_vector_group(method_id: str) -> bpy.types.ShaderNodeTree:
    """``"Phong Approx Specular Vector: <id>"``: Normal, To Light, To Eye, N → Specular, X, Cos."""
    method = models.get(method_id)
    return ensure_group(
        specular_vector_group_name(method_id), "specular-vector", method,
        SPECULAR_VECTOR_INTERFACE, _build_specular_vector,
    )


def ensure_phong_group(method_id: str) -> bpy.types.ShaderNodeTree:
    """``"Phong Approx: <id>"``: POV-Ray's finish for one light (eq. (1) with the method's S)."""
    method = models.get(method_id)
    return ensure_group(phong_group_name(method_id), "phong", method, PHONG_INTERFACE, _build_phong)


def upgrade_groups() -> list[str]:
    """Rebuild in place every outdated Phong Approx group of the file; returns their names.

    Groups of methods this add-on does not know are left as they are (they still render).
    Every tree is rebuilt itself, whatever its name: copies such as ``"Phong Approx: exact.001"``
    (appended or duplicated groups) included.
    """
    how = {"specular": (SPECULAR_INTERFACE, _build_specular),
           "specular-vector": (SPECULAR_VECTOR_INTERFACE, _build_specular_vector),
           "phong": (PHONG_INTERFACE, _build_phong)}
    done = []
    for tree in list(bpy.data.node_groups):
        kind, mid = tree.get(PROP_KIND), tree.get(PROP_METHOD)
        if kind not in how or mid not in models.METHODS or tree.library is not None \
                or tree.bl_idname != "ShaderNodeTree":
            continue
        digest = method_digest(models.METHODS[mid], kind)
        if needs_rebuild(tree.get(PROP_VERSION), tree.get(PROP_DIGEST), digest):
            _rebuild(tree, kind, models.METHODS[mid], *how[kind], digest)
            done.append(tree.name)
    return done
