"""What every language's export shares: names, constants, the comment on each function.

Nothing here knows a method: everything is read from the ``Op`` programs of
``phong_approx.core.models`` (x = n·log2 cos γ is eq. (2) of the paper, the log form eq. (3), the
quadratics f1, f2 eq. (5)). Only names made here from the method ids reach the generated source;
every id is checked against a strict pattern first.
"""

from __future__ import annotations

import math
import re
import unicodedata

import numpy as np
from phong_approx.core import models

_ID = re.compile(r"^[a-z][a-z0-9]*(-[a-z0-9]+)*$")
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")

# the two inputs of every program and their names in the exported functions
PARAM = {"t": "cos_gamma", "n": "n"}

# readable ASCII for the symbols the titles and references use (GLSL 3.30 allows ASCII only)
_ASCII = {"Ω": "Omega", "γ": "gamma", "·": "*", "²": "^2", "−": "-", "–": "-", "—": "-", "≤": "<=",
          "≥": ">=", "√": "sqrt", "π": "pi", "×": "x", "≈": "~", "’": "'", "“": '"', "”": '"'}


def check_id(method_id: str) -> str:
    if not _ID.match(method_id):
        raise ValueError(f"method id {method_id!r} cannot name a function (lower-case letters, digits, '-')")
    return method_id


def function_name(method_id: str) -> str:
    """``phong_approx_<id with - as _>``, the name of the method's function in every language."""
    return "phong_approx_" + check_id(method_id).replace("-", "_")


def var_name(ssa: str) -> str:
    """The local variable of an op's result (prefixed, so it is never a keyword of any language)."""
    if ssa in PARAM:
        return PARAM[ssa]
    if not _NAME.match(ssa):
        raise ValueError(f"op result {ssa!r} cannot name a variable")
    return "v_" + ssa


def ascii_text(s: str) -> str:
    """``s`` as printable ASCII on one line, with no comment terminator in it."""
    s = "".join(_ASCII.get(c, c) for c in s)
    s = unicodedata.normalize("NFKD", s).encode("ascii", "ignore").decode("ascii")
    s = re.sub(r"\s+", " ", s).strip()
    return s.replace("*/", "* /").replace("--", "- -")  # C/GLSL/HLSL block comments and XML comments


def f32(v: float) -> float:
    """The float32 value of a constant, as a Python float (exactly representable as a double)."""
    x = float(np.float32(v))
    if not math.isfinite(x):
        raise ValueError(f"constant {v!r} is not finite in float32")
    return x


def literal(v: float) -> str:
    """A decimal that every parser reads back as the float32 constant ``v`` exactly.

    ``repr`` of the float32 value widened to double: decimal → double is exact for it, and
    decimal → float directly gives the same float, so no double rounding can move it.
    """
    s = repr(f32(v))
    return s if ("." in s or "e" in s) else s + ".0"


def max_errors(methods) -> dict[str, float | None]:
    """The measured max abs error of each method of models.METHODS (phong-approx models)."""
    from ..study import analysis

    return {m.id: (analysis.max_abs_error(m.id)[0] if models.METHODS.get(m.id) is m else None) for m in methods}


def header_lines(m: models.Method, max_error: float | None) -> list[str]:
    """The comment of one exported function: title, reference and the measured max error."""
    err = "not measured" if max_error is None else f"{max_error:.4g}"
    return [
        f"{ascii_text(m.title)} ({m.id})",
        f"Reference: {ascii_text(m.reference) or '-'}",
        f"Max abs error against max(cos_gamma, 0)^n over all n in [1, 1000] and cos_gamma: {err}",
    ]


def resolve(methods) -> list[models.Method]:
    """Method objects from ids (``None``/``["all"]``: all of models.METHODS) or Method objects."""
    if methods is None:
        return list(models.METHODS.values())
    out = []
    for m in methods:
        if isinstance(m, models.Method):
            out.append(m)
        elif m == "all":
            out.extend(models.METHODS.values())
        else:
            out.append(models.get(m))
    seen, unique = set(), []
    for m in out:
        if m.id not in seen:
            check_id(m.id)
            seen.add(m.id)
            unique.append(m)
    return unique
