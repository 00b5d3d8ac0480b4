"""Several methods as ONE program: their common subexpressions computed once (no bpy here).

Every method of :mod:`.models` is a straight-line program over the same inputs ``t`` and ``n``,
and most of them start the same way: x = n·log2(max(t, 2^-100)), eq. (2), the clamp
``max(t, 0)``, ``1 − t``, ``n·1/8``. :func:`merge` joins the programs of a set of methods into
one SSA program by hash-consing: an op whose kind and arguments (the *merged* values it reads,
constants by their exact bits) equal an earlier op's is not emitted again, its name is mapped to
the earlier one. The result computes every method's output with exactly the operations of that
method's own program, in its own order, on the same values, so in float32 each output equals the
method's own evaluation bit for bit (numpy here, Cycles' Math nodes in the pipeline's comparison
material, ``phong_approx.blender.comparison``); only the repeated work is gone.

Arguments are not reordered (``max(a, b)`` and ``max(b, a)`` stay two ops): commuted operands
would be a different float operation for a renderer's min/max on signed zeros, and no two of our
programs differ only so. Ops no requested output reads are dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import models

X = "x"  # the name of x = n·log2(max(t, T_MIN)) in every merged program (models.X_PROGRAM's)


@dataclass(frozen=True)
class MergedProgram:
    """One SSA program for several methods.

    ``ops``: the merged program (names unique; inputs ``t`` and ``n``); ``outputs``: method id →
    the name of its result in ``ops``; ``x``: the name of x (eq. (2), always computed: the
    comparison render's x AOV); ``names``: method id → {its own op name → merged name}, every
    value of its program.
    """

    methods: tuple[str, ...]
    ops: tuple[models.Op, ...]
    outputs: dict
    x: str
    names: dict

    def as_method(self) -> models.Method:
        """The merged program as a :class:`models.Method` (output: the first method's), for
        :func:`models.run_program` and the node emitter."""
        return models.Method("merged:" + ",".join(self.methods), "Merged program", self.ops,
                             self.outputs[self.methods[0]])


def _const_key(a: float) -> tuple:
    """A constant by its exact value: 0.0 and -0.0 differ, 1 and 1.0 do not."""
    return ("c", float(a).hex()) if not math.isnan(float(a)) else ("c", "nan")


def merge(method_ids) -> MergedProgram:
    """The merged program of ``method_ids`` (ids or :class:`models.Method`; duplicates dropped,
    order kept) and x; KeyError for an unknown id."""
    methods, seen = [], set()
    for m in method_ids:
        m = m if isinstance(m, models.Method) else models.get(m)
        if m.id not in seen:
            seen.add(m.id)
            methods.append(m)
    if not methods:
        raise ValueError("merge needs at least one method")
    ops: list[models.Op] = []
    by_key: dict = {}
    taken = set(models.INPUTS)
    names: dict = {}

    def fresh(name: str) -> str:
        if name not in taken:
            taken.add(name)
            return name
        j = 1
        while f"{name}_{j}" in taken:
            j += 1
        taken.add(f"{name}_{j}")
        return f"{name}_{j}"

    # x first, so the shared x prologue keeps its plain names (tc, lt2, x)
    for m in [models.X_PROGRAM, *methods]:
        local = {i: i for i in models.INPUTS}
        for o in m.ops:
            args = tuple(local[a] if isinstance(a, str) else float(a) for a in o.args)
            key = (o.op, tuple(("v", a) if isinstance(a, str) else _const_key(a) for a in args))
            got = by_key.get(key)
            if got is None:
                got = fresh(o.out)
                by_key[key] = got
                ops.append(models.Op(got, o.op, args))
            local[o.out] = got
        names[m.id] = {k: v for k, v in local.items() if k not in models.INPUTS}
    outputs = {m.id: names[m.id][m.output] for m in methods}
    x = names[models.X_PROGRAM.id][models.X_PROGRAM.output]
    del names[models.X_PROGRAM.id]
    return MergedProgram(tuple(m.id for m in methods), _live(ops, [*outputs.values(), x]), outputs, x, names)


def _live(ops: list, wanted) -> tuple:
    """``ops`` without those no wanted value depends on (order kept)."""
    need = set(wanted)
    keep = []
    for o in reversed(ops):
        if o.out in need:
            keep.append(o)
            need.update(a for a in o.args if isinstance(a, str))
    return tuple(reversed(keep))


def separate_op_count(method_ids) -> int:
    """Ops of the methods' own programs, each with x where it has none (what one specular group per
    method computes: ``phong_approx.blender.nodes``' X output), summed."""
    total = 0
    for mid in dict.fromkeys(method_ids):
        m = models.get(mid)
        total += len(m.ops) + (0 if m.uses_x else len(models.X_PROGRAM.ops))
    return total


def evaluate(program: MergedProgram, t, n, dtype=np.float64) -> dict:
    """{method id: its output, "x": x} of the merged program at ``t``, ``n`` (broadcast), in ``dtype``."""
    env = models.run_program(program.as_method(), t, n, dtype)
    return {**{m: env[name] for m, name in program.outputs.items()}, X: env[program.x]}
