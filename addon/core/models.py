"""Every specular model, defined once as data.

A model is a straight-line program (:class:`Method`): a tuple of :class:`Op` in SSA form over two inputs,
``t`` = cos γ (R·L in POV-Ray's terms) and ``n`` (the Phong exponent, POV-Ray's ``phong_size``). Everything
else reads these definitions: :func:`evaluate` runs a program with numpy (float32 or float64); the Blender
node builder (``phong_approx.blender``) turns each op into one node; :func:`op_counts` counts the cost by
kind of operation for the analysis.

The op set is deliberately what a Blender Math node (and a shading language) offers, with the *safe*
semantics Cycles uses (``svm_math_util.h``): ``log2`` of a value ≤ 0 is 0, ``div`` by 0 is 0, ``sqrt`` of a
negative is 0, ``acos`` clamps. The programs are written so that those guards never decide a result (inputs
are clamped first), which keeps numpy and Blender equal to float32 precision.

Notation follows the paper (Hast, Romanyuk, Lyashenko): x = n·log2(cos γ), eq. (2); the log form Ω, eq. (3);
the quadratics f1 and f2 and the adherent point, eq. (5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

Arg = str | float

# Smallest cosine fed to log2: keeps x finite (about -100·n) for t ≤ 0 without a branch.
# 2**-100 is exact in float32 and far below any visible value of cos^n.
T_MIN = 2.0**-100

LOG2E = 1.0 / math.log(2.0)
HALF_PI = math.pi / 2.0

# kind of every op, for the cost table (analysis) and for readers of the definitions
OP_KIND = {"add": "mad", "sub": "mad", "mul": "mad", "fma": "mad", "max": "select", "min": "select", "lt": "select",
           "select": "select", "clamp": "select", "div": "division", "log2": "log2", "exp2": "exp2", "pow": "pow",
           "sqrt": "sqrt", "cos": "trig", "acos": "trig"}
# number of operands of each op
OP_ARITY = {"add": 2, "sub": 2, "mul": 2, "fma": 3, "max": 2, "min": 2, "lt": 2, "select": 3, "clamp": 1,
            "div": 2, "log2": 1, "exp2": 1, "pow": 2, "sqrt": 1, "cos": 1, "acos": 1}
COST_KINDS = ("log2", "exp2", "pow", "mad", "select", "division", "sqrt", "trig")
INPUTS = ("t", "n")


@dataclass(frozen=True)
class Op:
    """``out = op(*args)``; an arg is the name of an input or earlier op, or a constant. Semantics
    (``fma(a, b, c) = a·b + c``; ``lt(a, b) = 1 if a < b else 0``; ``select(c, a, b) = a if c > 0.5 else b``;
    ``clamp(a) = min(max(a, 0), 1)``, a Math node's Clamp, GLSL's ``clamp(a, 0, 1)``, a GPU's ``.SAT``):
    see :func:`apply_op`."""

    out: str
    op: str
    args: tuple[Arg, ...]

    def __post_init__(self):
        if self.op not in OP_ARITY:
            raise ValueError(f"unknown op {self.op!r} (for {self.out!r})")
        if len(self.args) != OP_ARITY[self.op]:
            raise ValueError(f"op {self.op!r} for {self.out!r} takes {OP_ARITY[self.op]} args")


@dataclass(frozen=True)
class Method:
    """One specular model: its program, the name of its result, and what it is."""

    id: str
    title: str
    ops: tuple[Op, ...]
    output: str
    doc: str = ""
    reference: str = ""
    params: dict = field(default_factory=dict)
    # Coefficients of piecewise quadratics in x, for the analysis and the fitter:
    # ((x_lo, x_hi, (c0, c1, c2)), ...), value 0 below the last x_lo.
    pieces: tuple = ()
    # True for the methods of this project (the refits, cubic-pow4, cubic-pow8), False for the literature's
    ours: bool = False

    @property
    def uses_x(self) -> bool:
        return any(o.out == "x" for o in self.ops)


# --- building blocks -------------------------------------------------------------------------

def x_prologue() -> list[Op]:
    """x = n·log2(max(t, T_MIN)), eq. (2); the clamp makes t ≤ 0 give a very negative x."""
    return [Op("tc", "max", ("t", T_MIN)), Op("lt2", "log2", ("tc",)), Op("x", "mul", ("n", "lt2"))]


def _quadratic(prefix: str, coeffs: tuple[float, float, float]) -> tuple[list[Op], str]:
    """c0 + c1·x + c2·x² by Horner: two fused multiply-adds."""
    c0, c1, c2 = coeffs
    return [Op(f"{prefix}a", "fma", (c2, "x", c1)), Op(f"{prefix}", "fma", (f"{prefix}a", "x", c0))], prefix


def piecewise_quadratic_ops(pieces) -> tuple[list[Op], str]:
    """Program for a piecewise quadratic in x.

    ``pieces`` is ordered from x = 0 downwards, ``((lo, hi, (c0, c1, c2)), ...)``; the result is
    the first piece whose ``lo`` ≤ x, and 0 below the last ``lo`` (the cut-off). Only
    multiply-adds and compare/selects: no division, no angle.
    """
    ops = x_prologue()
    names = []
    for i, (_lo, _hi, coeffs) in enumerate(pieces):
        q, name = _quadratic(f"q{i}", coeffs)
        ops += q
        names.append(name)
    # select from the deepest piece upwards: below lo_i take what is below, else piece i
    acc: Arg = 0.0
    for i in reversed(range(len(pieces))):
        lo = pieces[i][0]
        ops.append(Op(f"b{i}", "lt", ("x", lo)))
        ops.append(Op(f"s{i}", "select", (f"b{i}", acc, names[i])))
        acc = f"s{i}"
    ops.append(Op("y", "max", (acc, 0.0)))
    return ops, "y"


# --- the methods -----------------------------------------------------------------------------

def _exact() -> Method:
    return Method(
        "exact", "Exact cos^n",
        (Op("tc", "max", ("t", 0.0)), Op("y", "pow", ("tc", "n"))), "y",
        doc="max(t, 0)^n, eq. (1)'s specular term as POV-Ray computes it (phong·(R·L)^phong_size).",
        reference="Phong 1975; POV-Ray 3.7",
    )


def _paper_log() -> Method:
    ops = x_prologue() + [
        Op("om", "sub", (1.0, "x")),
        Op("lg", "log2", ("om",)),
        Op("w", "fma", ("lg", -0.5, 1.0)),
        Op("y", "max", ("w", 0.0)),
    ]
    return Method(
        "paper-log", "Paper: log form Ω",
        tuple(ops), "y",
        doc=(
            "Ω = 1 − ½·log2(1 − x), eq. (3), fitted to 2^x on [−1, 0] and used over the whole range. "
            "Ω reaches 0 at x = −3 and is negative below (log2(1 − x) > 2), so the result is "
            "clamped at 0 there: a negative highlight would darken the surface."
        ),
        reference="Hast, Romanyuk, Lyashenko, eq. (3)",
    )


# The paper's printed f1 and f2 (section "The Solution"), and the intervals it gives them.
PAPER_F1 = (1.0, 0.617, 0.124)
PAPER_F2 = (0.64, 0.227, 0.02)
PAPER_SWITCH = -2.0
PAPER_CUTOFF = -8.0  # q = 8: cos^n γ = 2^-8 is the edge of the blooming zone


def _paper_quadratic() -> Method:
    pieces = ((PAPER_SWITCH, 0.0, PAPER_F1), (PAPER_CUTOFF, PAPER_SWITCH, PAPER_F2))
    ops, out = piecewise_quadratic_ops(pieces)
    vertex = -PAPER_F2[1] / (2 * PAPER_F2[2])
    return Method(
        "paper-quadratic", "Paper: quadratics f1, f2",
        tuple(ops), out,
        doc=(
            "f1 = 1 + 0.617x + 0.124x² on [−2, 0] and f2 = 0.64 + 0.227x + 0.02x² on [−8, −2], as printed. "
            "We switch at x = −2, the printed interval boundary (eq. (5)'s adherent point uses other "
            "coefficients, 0.645 and 0.232, and does not lie at −2). Below x = −8 (the q = 8 level) the "
            f"result is 0. f2 has its vertex at x = {vertex:.3f} and turns upward below it (to 0.104 at "
            "x = −8, the artefact the paper itself names); we keep that, as printed, and only clamp its "
            "slightly negative minimum (−0.0041) at 0."
        ),
        reference="Hast, Romanyuk, Lyashenko, f1, f2 and eq. (5)",
        pieces=pieces,
    )


def _schlick() -> Method:
    ops = (
        Op("tc", "max", ("t", 0.0)),
        Op("omt", "sub", (1.0, "tc")),
        Op("d", "fma", ("n", "omt", "tc")),
        Op("y", "div", ("tc", "d")),
    )
    return Method(
        "schlick", "Schlick 1994",
        ops, "y",
        doc="t / (n − n·t + t): one division, no power.",
        reference="C. Schlick, A Fast Alternative to Phong's Specular Model, Graphics Gems IV (1994)",
    )


def _lyon(k: int = 3) -> Method:
    ops = [
        Op("tc", "max", ("t", 0.0)),
        Op("omt", "sub", (1.0, "tc")),
        Op("nk", "mul", ("n", 1.0 / 2**k)),
        Op("m", "mul", ("nk", "omt")),
        Op("b", "sub", (1.0, "m")),
        Op("c0", "max", ("b", 0.0)),
    ]
    for i in range(k):
        ops.append(Op(f"c{i + 1}", "mul", (f"c{i}", f"c{i}")))
    return Method(
        "lyon", f"Lyon 1993 (k = {k})",
        tuple(ops), f"c{k}",
        doc=f"max(0, 1 − n·(1 − t)/2^k)^(2^k) with k = {k}: {k} squarings, no division.",
        reference="R. F. Lyon, Phong Shading Reformulation for Hardware Renderer Simplification, "
        "Apple Technical Report 43 (1993)",
        params={"k": k},
    )


def _romanyuk(k: int = 2) -> Method:
    ops = [
        Op("tc", "max", ("t", -1.0)),
        Op("tcc", "min", ("tc", 1.0)),
        Op("g", "acos", ("tcc",)),
        Op("nk", "mul", ("n", 1.0 / k)),
        Op("s", "sqrt", ("nk",)),
        Op("a0", "mul", ("s", "g")),
        Op("a", "min", ("a0", HALF_PI)),
        Op("c", "cos", ("a",)),
        Op("p1", "max", ("c", 0.0)),
    ]
    for i in range(1, k):
        ops.append(Op(f"p{i + 1}", "mul", (f"p{i}", "p1")))
    return Method(
        "romanyuk", f"Romanyuk (k = {k})",
        tuple(ops), f"p{k}",
        doc=(
            f"cos^k(√(n/k)·γ) with k = {k}, the paper's reference [3]: the same Gaussian fall-off as "
            "cos^n γ near γ = 0 (both ≈ exp(−n·γ²/2)); 0 once the argument reaches π/2. k = 2 keeps "
            "the power to one multiply; it needs the angle γ (acos) and a cosine."
        ),
        reference="O. N. Romanyuk, A. V. Chorny (2004), ref. [3] of the paper",
        params={"k": k},
    )


SG_OFFSET = 0.775


def _spherical_gaussian() -> Method:
    ops = (
        Op("tc", "max", ("t", 0.0)),
        Op("tm1", "sub", ("tc", 1.0)),
        Op("ne", "fma", ("n", LOG2E, SG_OFFSET * LOG2E)),
        Op("e", "mul", ("ne", "tm1")),
        Op("y", "exp2", ("e",)),
    )
    return Method(
        "spherical-gaussian", "Spherical Gaussian",
        ops, "y",
        doc="exp((n + 0.775)·(t − 1)), evaluated as exp2 (log2 e folded into the constants).",
        reference="Spherical-Gaussian Phong lobe of real-time engines (e.g. Lagarde, 2012)",
    )


# Our refits: piecewise quadratics in x, minimax under the constraints (continuous, monotone,
# exactly 1 at x = 0, exactly 0 beyond the cut-off), produced by `phong-approx fit --segments K`.
# tests/test_fit.py checks that the fitter reproduces them.
REFIT_PIECES: dict[int, tuple] = {
    2: (
        (-2.1773, 0.0, (1.0, 0.6161491, 0.1178796)),
        (-6.3166, -2.1773, (0.5059822991405786, 0.16020615731863586, 0.01268128)),
    ),
    3: (
        (-1.4544, 0.0, (1.0, 0.6528732, 0.1483487)),
        (-3.6541, -1.4544, (0.7785517524154624, 0.3464465, 0.04234911)),
        (-7.7932, -3.6541, (0.2767389742523409, 0.07101965510887971, 0.004556452)),
    ),
    4: (
        (-1.0863, 0.0, (1.0, 0.6684727, 0.1668396)),
        (-2.5435, -1.0863, (0.8854124013469359, 0.4569716, 0.0692452)),
        (-4.753, -2.5435, (0.565015652012021, 0.2051527, 0.01976534)),
        (-8.8922, -4.753, (0.16818324970482612, 0.03782611480866108, 0.002126869)),
    ),
}


def _refit(k: int) -> Method:
    pieces = REFIT_PIECES[k]
    ops, out = piecewise_quadratic_ops(pieces)
    return Method(
        f"refit-{k}", f"Refit, {k} quadratics",
        tuple(ops), out,
        doc=(
            f"Our minimax piecewise quadratic in x with {k} segments, continuous, monotone, exactly 1 "
            f"at x = 0 and 0 below the cut-off x = {pieces[-1][0]:.4g}; same operations as the paper's f1/f2."
        ),
        reference="this project (phong-approx fit)",
        pieces=pieces,
        ours=True,
    )


# Ours without the second transcendental: 2^x = p(x)^power with a cubic p, written in d = x + cutoff
# (coeffs: of d^1, d^2, d^3; no constant term, so p = 0 exactly at the cut-off), fitted minimax under
# p(cutoff) = 1 (x = 0), p(0) = 0, p monotone, by `phong-approx fit --power M --degree 3`, which
# reproduces these numbers (tests/test_fit.py checks it). cubic-pow4 is the cheapest (two squarings);
# cubic-pow8 spends one more multiply on a third squaring: 2^(x/8) is flatter over the visible range of
# x, so the same cubic is eight times closer, and its cut-off lies farther out; so far that d = x + 21.39
# in float32 would round x near 0 too coarsely for three squarings, so its program runs Horner in x
# (``horner_in``, see power_poly_ops).
POW_POLYS = {
    "cubic-pow4": {
        "power": 4, "degree": 3, "cutoff": 12.5542,
        "coeffs": (0.07008208966787627, -0.005877118, 0.0005288764),
    },
    "cubic-pow8": {
        "power": 8, "degree": 3, "cutoff": 21.3874,
        "coeffs": (0.04597342542327613, -0.001789708, 8.539252e-05), "horner_in": "x",
    },
}
POW_POLY = POW_POLYS["cubic-pow4"]


def in_powers_of_x(cutoff: float, coeffs) -> tuple[float, ...]:
    """p(d) = Σ_{j ≥ 1} c_j d^j with d = x + cutoff, rewritten as Σ_{k ≥ 0} a_k x^k (float64, exact
    binomial expansion, no rounding): a_0 = p(cutoff) is the value at x = 0."""
    c = (0.0, *map(float, coeffs))
    return tuple(math.fsum(c[j] * math.comb(j, k) * float(cutoff) ** (j - k) for j in range(k, len(c)))
                 for k in range(len(c)))


def power_poly_ops(power: int, cutoff: float, coeffs, horner_in: str = "d") -> tuple[list[Op], str]:
    """y = clamp(p(x + cutoff))^power, eq. (2)'s 2^x as (2^(x/power))^power with p(d) = Σ c_j d^j (j ≥ 1):
    one log2 (in the x prologue), Horner's multiply-adds, log2(power) squarings; no exp2, no pow. p < 0 for
    d < 0 (below the cut-off) and p ≤ 1 up to x = 0, so the clamp to [0, 1] is the cut-off, and on a GPU it
    is free (the last multiply's ``.SAT``).

    ``horner_in`` is the variable Horner's scheme runs in. ``"d"``: x + cutoff is one FFMA with the x
    prologue's multiply, and p = d·(…) has no constant term, so p is exactly 0 at the cut-off. ``"x"``: p in
    powers of x (:func:`in_powers_of_x`), without rounding x + cutoff in float32, whose ulp grows with the
    cut-off and which the squarings then amplify: a far cut-off, many squarings, want ``"x"``."""
    ops = x_prologue()
    if horner_in == "d":
        ops.append(Op("d", "add", ("x", float(cutoff))))
        acc: Arg = float(coeffs[-1])
        for j in range(len(coeffs) - 1, 0, -1):
            ops.append(Op(f"h{j}", "fma", (acc, "d", float(coeffs[j - 1]))))
            acc = f"h{j}"
        ops.append(Op("pd", "mul", (acc, "d")))
    elif horner_in == "x":
        a = in_powers_of_x(cutoff, coeffs)
        acc = a[-1]
        for k in range(len(a) - 2, 0, -1):
            ops.append(Op(f"h{k}", "fma", (acc, "x", a[k])))
            acc = f"h{k}"
        ops.append(Op("pd", "fma", (acc, "x", a[0])))
    else:
        raise ValueError(f"horner_in must be 'd' or 'x', got {horner_in!r}")
    ops.append(Op("p0", "clamp", ("pd",)))
    acc, k = "p0", 0
    while 2**k < power:
        ops.append(Op(f"p{k + 1}", "mul", (acc, acc)))
        acc = f"p{k + 1}"
        k += 1
    if 2**k != power:
        raise ValueError(f"power {power} is not a power of two")
    return ops, acc


_ORDINAL = {2: "2nd", 4: "4th", 8: "8th", 16: "16th"}


def _power_poly(method_id: str) -> Method:
    pp = POW_POLYS[method_id]
    ops, out = power_poly_ops(pp["power"], pp["cutoff"], pp["coeffs"], pp.get("horner_in", "d"))
    squarings = pp["power"].bit_length() - 1
    steps = ("three fused multiply-adds and a multiply (Horner in d = x + cut-off)" if pp.get("horner_in", "d") == "d"
             else "a multiply and three fused multiply-adds (Horner in x)")
    return Method(
        method_id, f"Ours: a cubic in x, to the {_ORDINAL[pp['power']]}",
        tuple(ops), out,
        doc=(
            f"p(x)^{pp['power']} with p a minimax cubic in x = n·log2 cos γ, eq. (2): 2^x = (2^(x/{pp['power']}))^{pp['power']}, "
            f"and 2^(x/{pp['power']}) is smooth enough on [-{pp['cutoff']:g}, 0] for a cubic. One log2, {steps}, "
            f"a clamp to [0, 1] and {squarings} squarings: no exp2 or pow, so on a GPU "
            f"one MUFU instruction instead of pow's two. p = 1 at x = 0, 0 at the cut-off x = -{pp['cutoff']:g} "
            "and below (the clamp), monotone."
        ),
        reference=f"this project (phong-approx fit, power {pp['power']})",
        params=dict(pp),
        ours=True,
    )


def _build() -> dict[str, Method]:
    ms = [_exact(), _paper_log(), _paper_quadratic(), _schlick(), _lyon(), _romanyuk(), _spherical_gaussian()]
    ms += [_refit(k) for k in sorted(REFIT_PIECES)]
    ms += [_power_poly(mid) for mid in POW_POLYS]
    return {m.id: m for m in ms}


# filled at the bottom, once REFIT_PIECES is known
METHODS: dict[str, Method] = {}


def get(method_id: str) -> Method:
    try:
        return METHODS[method_id]
    except KeyError:
        raise KeyError(f"unknown method {method_id!r}; known: {', '.join(METHODS)}") from None


# --- numpy evaluation ------------------------------------------------------------------------

# the ops with no guard, as numpy writes them
_PLAIN = {"add": lambda a: a[0] + a[1], "sub": lambda a: a[0] - a[1], "mul": lambda a: a[0] * a[1],
          "fma": lambda a: a[0] * a[1] + a[2], "max": lambda a: np.maximum(a[0], a[1]),
          "min": lambda a: np.minimum(a[0], a[1]), "exp2": lambda a: np.exp2(a[0]), "cos": lambda a: np.cos(a[0])}


def apply_op(op: str, a, dtype):
    """One op with Cycles' safe semantics (svm_math_util.h), in ``dtype``."""
    with np.errstate(all="ignore"):
        if op in _PLAIN:
            return _PLAIN[op](a)
        if op == "clamp":
            return np.minimum(np.maximum(a[0], dtype(0)), dtype(1))
        if op == "lt":
            return (a[0] < a[1]).astype(dtype)
        if op == "select":
            return np.where(a[0] > 0.5, a[1], a[2]).astype(dtype)
        if op == "div":
            safe = np.where(a[1] == 0, dtype(1), a[1])
            return np.where(a[1] == 0, dtype(0), a[0] / safe)
        if op == "log2":
            pos = a[0] > 0
            return np.where(pos, np.log2(np.where(pos, a[0], dtype(1))), dtype(0))
        if op == "pow":
            base, e = np.broadcast_arrays(a[0], a[1])
            bad = (base < 0) & (e != np.floor(e))
            return np.where(bad, dtype(0), np.power(np.where(bad, dtype(1), base), e))
        if op == "sqrt":
            return np.sqrt(np.maximum(a[0], dtype(0)))
        if op == "acos":
            return np.arccos(np.clip(a[0], dtype(-1), dtype(1)))
    raise ValueError(op)


def run_program(method: Method, t, n, dtype=np.float64, outputs=None) -> dict:
    """All values of ``method``'s program (broadcast over t and n); ``outputs`` names the ones wanted."""
    dtype = np.dtype(dtype).type
    env = {"t": np.asarray(t, dtype=dtype), "n": np.asarray(n, dtype=dtype)}
    for o in method.ops:
        args = [env[a] if isinstance(a, str) else dtype(a) for a in o.args]
        env[o.out] = np.asarray(apply_op(o.op, args, dtype), dtype=dtype)
    if outputs is None:
        return env
    return {k: env[k] for k in outputs}


def evaluate(method_id: str | Method, t, n, dtype=np.float64) -> np.ndarray:
    """The specular factor of a method at cosines ``t`` and exponents ``n`` (broadcast)."""
    m = method_id if isinstance(method_id, Method) else get(method_id)
    return run_program(m, t, n, dtype)[m.output]


def x_of(t, n, dtype=np.float64) -> np.ndarray:
    """x = n·log2(max(t, T_MIN)), eq. (2), exactly as every method and node group computes it."""
    return run_program(X_PROGRAM, t, n, dtype)["x"]


def op_counts(method_id: str | Method) -> dict[str, int]:
    """Cost of one evaluation, by kind of operation (COST_KINDS)."""
    m = method_id if isinstance(method_id, Method) else get(method_id)
    counts = dict.fromkeys(COST_KINDS, 0)
    for o in m.ops:
        counts[OP_KIND[o.op]] += 1
    return counts


def needs_division(method_id) -> bool:
    return op_counts(method_id)["division"] > 0


def needs_angle(method_id) -> bool:
    return op_counts(method_id)["trig"] > 0


def piecewise_eval(pieces, x) -> np.ndarray:
    """Direct evaluation of a piecewise quadratic (for the analysis and the fitter, float64)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.zeros_like(x)
    done = np.zeros(x.shape, dtype=bool)
    for lo, _hi, (c0, c1, c2) in pieces:
        sel = (~done) & (x >= lo)
        y[sel] = c0 + c1 * x[sel] + c2 * x[sel] ** 2
        done |= sel
    return np.maximum(y, 0.0)


METHODS.update(_build())
# The x output of every node group, for methods whose program does not compute x itself.
X_PROGRAM = Method("x", "x = n·log2(cos γ)", tuple(x_prologue()), "x")
