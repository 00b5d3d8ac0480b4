"""Which method for a material: the cheapest whose error is within a budget, and what it saves.

Format code without bpy, shared by `phong-approx choose`, `phong-approx advise` and the extension's
"Choose methods for this scene":

* :func:`worst_error_at` is a method's predicted worst abs error at one exponent n, over every angle
  (what any camera could show of a material with that n). A method that is a function of
  x = n·log2 cos γ alone has the same worst error at every n (x covers (−∞, 0] whatever n is), so it
  is swept once along x; the others (Schlick, Lyon, the spherical Gaussian, …) are swept along cos γ
  at that n.
* :func:`table_costs` reads a method's cost on a target from the project's cost table
  (``data/cost.json``, a `phong-approx cost` result shipped with the package): ``c`` and
  ``llvmpipe`` are measured ns per evaluation, ``sm_XX`` the modelled SASS cycles per warp the table
  holds for that GPU target.
* :func:`cheapest` is the one choice rule: the lowest cost within the budget, ties to the more
  accurate method; exact (error 0) is always within it.
* :func:`saving` is the cost summed over a scene's materials, weighted by their pixels;
* :func:`material_rows` is the choice for each material of a scene by the model over its n (what
  the extension's "Choose Methods for This Scene" shows and applies; :func:`check_budget` refuses a
  budget that is not a number ≥ 0).
"""

from __future__ import annotations

import functools
import json
import math
import re
from pathlib import Path

import numpy as np

from . import models

COST_TABLE = Path(__file__).resolve().parent / "data" / "cost.json"
X_MIN = -60.0  # 2^-60 ≈ 1e-18: nothing below matters for an absolute error
# the targets the table itself answers for: (its key in a method's row, the unit)
FILE_TARGETS = {"llvmpipe": ("glsl_ns", "ns per evaluation (GLSL on llvmpipe)"),
                "c": ("c_ns", "ns per evaluation (C, -O2)")}
GPU_UNIT = "modelled cycles per warp (SASS)"


class AdviceError(ValueError):
    """A target or cost table the advice cannot use; the message names it."""


def t_grid(n: float) -> np.ndarray:
    """Cosines for one n: uniform on [0, 1], plus dense near 1 (uniform in x down to X_MIN), plus t ≤ 0."""
    xs = np.concatenate([np.linspace(-12.0, 0.0, 6001), np.linspace(X_MIN, -12.0, 1001)])
    return np.unique(np.concatenate([np.linspace(0.0, 1.0, 2001), np.exp2(xs / n), [-1.0, -0.5]]))


def x_sweep() -> np.ndarray:
    """x on (X_MIN, 0], fine enough to catch a function of x's narrow peaks."""
    return np.concatenate([np.linspace(-16.0, 0.0, 400_001), np.linspace(X_MIN, -16.0, 20_001)])


@functools.cache
def _worst_along_x(method_id: str) -> float:
    xs = x_sweep()
    return float(np.max(np.abs(models.evaluate(method_id, np.exp2(xs), 1.0) - np.exp2(xs))))


def worst_error_at(method_id: str, n: float) -> float:
    """Max |method − max(cos γ, 0)^n| over every cos γ at this n."""
    n = float(n)
    if not (math.isfinite(n) and n > 0):
        raise ValueError(f"n must be a positive number, got {n}")
    if models.get(method_id).uses_x:
        return _worst_along_x(method_id)
    t = t_grid(n)
    return float(np.max(np.abs(models.evaluate(method_id, t, n) - np.power(np.maximum(t, 0.0), n))))


def load_table(path: str | Path | None = None) -> dict:
    """A `phong-approx cost` result (default: the table shipped with the package)."""
    path = Path(path) if path else COST_TABLE
    try:
        table = json.loads(path.read_text())
        if not isinstance(table.get("methods"), list):
            raise ValueError("no method rows")
        return table
    except FileNotFoundError:
        raise AdviceError(f"{path}: no such file (`phong-approx cost --out DIR` writes DIR/cost.json)") from None
    except (OSError, ValueError, AttributeError) as e:
        raise AdviceError(f"{path}: not a `phong-approx cost` result ({e})") from None


def table_targets(table: dict) -> list[str]:
    """The targets ``table`` has figures for: c, llvmpipe (when its GLSL was measured there), sm_XX."""
    out = ["c"]
    if "llvmpipe" in str(table.get("device", "")):
        out.append("llvmpipe")
    gpus = set()
    for row in table["methods"]:
        gpus.update(k for k in (row.get("gpu_isa") or {}) if re.fullmatch(r"sm_\d+", k))
    return out + sorted(gpus, key=lambda s: int(s[3:]))


def _finite(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def table_costs(table: dict, target: str, mode: str = "fast_math") -> tuple[dict[str, float], str]:
    """({method id: cost}, unit) on ``target`` from ``table``; methods the table lacks are left out."""
    rows = {r.get("id"): r for r in table["methods"] if isinstance(r, dict)}
    out = {}
    if target in FILE_TARGETS:
        if target == "llvmpipe" and "llvmpipe" not in str(table.get("device", "")):
            raise AdviceError(f"its GLSL figures are from {table.get('device')!r}, not llvmpipe")
        key, unit = FILE_TARGETS[target]
        for mid in models.METHODS:
            if _finite(rows.get(mid, {}).get(key)):
                out[mid] = float(rows[mid][key])
    elif re.fullmatch(r"sm_\d+", target):
        unit = GPU_UNIT
        for mid in models.METHODS:
            v = ((rows.get(mid, {}).get("gpu_isa") or {}).get(target) or {}).get(mode, {}).get("cycles")
            if _finite(v):
                out[mid] = float(v)
    else:
        raise AdviceError(f"target {target!r}: use c, llvmpipe or sm_XX (e.g. sm_90)")
    if "exact" not in out:
        raise AdviceError(f"the cost table has no figure for exact on {target}" + (f" ({mode})" if target.startswith("sm_") else ""))
    return out, unit


def cheapest(errors: dict[str, float | None], cost: dict[str, float], max_error: float) -> str | None:
    """The method of lowest cost whose error is at most ``max_error`` (ties: the smaller error);
    None when no method with a known error and cost is within it."""
    ok = [m for m in cost if errors.get(m) is not None and math.isfinite(errors[m]) and errors[m] <= max_error]
    return min(ok, key=lambda m: (cost[m], errors[m], m)) if ok else None


def saving(rows: list[dict], cost: dict[str, float]) -> dict:
    """Scene cost before (every material exact) and after (each its ``chosen`` method), each
    material weighted by its ``pixels``; materials without a choice stay exact."""
    before = after = 0.0
    for r in rows:
        px = float(r.get("pixels") or 0)
        before += px * cost["exact"]
        after += px * cost.get(r.get("chosen") or "exact", cost["exact"])
    return {"before": before, "after": after, "ratio": (after / before) if before else 1.0}


def check_budget(max_error) -> float:
    """``max_error`` as a float, or :class:`AdviceError` naming it: a budget is a finite number ≥ 0."""
    try:
        e = float(max_error)
    except (TypeError, ValueError):
        raise AdviceError(f"max error {max_error!r} is not a number") from None
    if not (math.isfinite(e) and e >= 0.0):
        raise AdviceError(f"max error {max_error!r}: the budget must be a number ≥ 0 (an absolute error, e.g. 0.01)")
    return e


def material_rows(materials, cost: dict[str, float], max_error: float, error_at=worst_error_at) -> list[dict]:
    """The choice for each material of a scene, by the model over its n.

    ``materials``: [(material name, n, current method id)]; ``cost``: {method id: cost} on the target
    (:func:`table_costs`). Each row: ``material``, ``n``, ``before`` (the current method),
    ``after`` (:func:`cheapest` of the methods ``cost`` holds, by ``error_at(method, n)``, the
    predicted worst error over every angle), ``error`` and ``cost`` of ``after``,
    ``error_before`` and ``cost_before`` of ``before`` (None where the table has no figure for
    it), and ``reason`` (None, or why there is no choice: then ``after`` is None and the material
    keeps its method).
    """
    max_error = check_budget(max_error)
    rows = []
    for name, n, current in materials:
        row = {"material": str(name), "n": float(n), "before": str(current), "after": None, "error": None,
               "cost": None, "error_before": None, "cost_before": cost.get(str(current)), "reason": None}
        rows.append(row)
        try:
            errors = {m: error_at(m, n) for m in cost}
        except ValueError as e:
            row["reason"] = str(e)
            continue
        if current in errors:
            row["error_before"] = errors[current]
        elif current in models.METHODS:  # a method the table has no cost for
            row["error_before"] = error_at(current, n)
        row["after"] = cheapest(errors, cost, max_error)
        if row["after"] is None:
            row["reason"] = f"no method of the cost table is within {max_error:g}"
        else:
            row["error"], row["cost"] = errors[row["after"]], cost[row["after"]]
    return rows
