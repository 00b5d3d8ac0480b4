"""Records of two runs compared metric for metric.

Cycles is not bit-reproducible run to run: a handful of pixels differ by one float32 ulp (seen:
≤ 3.6e-7 on ≤ 19 of 3,600 pixels for the same cache key). Metrics of tiny differences move with
them (seen: a weighted FLIP median 1.546e-4 vs 1.540e-4, the PSNR of `exact` 122.49 vs 122.44 dB),
so everything that is not a float must be equal, and floats (in lists and dicts too: a record's split
by object) agree to abs 1e-5 or rel 1e-3 (seen: the
weighted FLIP median of `exact`, 4.28e-4 vs 4.26e-4).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

SHARE_ABS = 1e-2
TEXT_REL = 1e-2  # a figure a fact quotes has 3 significant digits: 2.55e-07 and 2.54e-07 are one figure
# and a tiny one moves with Cycles' noise by more than that (seen: an object's mean abs 1.09e-06 vs
# 1.13e-06); 2.55e-07 against 3.55e-07 is still a difference
TEXT_ABS = 5e-8
_NUMBER = re.compile(r"\d+(?:\.\d+)?(?:e[-+]?\d+)?")
TIMES = {"blender_s", "povray_s", "compare_s", "flip_s", "cached"}


def records(out: Path) -> dict:
    r = json.loads((Path(out) / "results.json").read_text())
    return {(x["scene"], x["method"], x["pass"]): {k: v for k, v in x.items() if k not in TIMES}
            for x in r["records"]}


def _same(x, y, rel: float, abs_: float) -> bool:
    """Floats within the tolerance, lists and dicts (a record's split by object, …) element by element,
    everything else equal."""
    if isinstance(x, float) and isinstance(y, float):
        return math.isclose(x, y, rel_tol=rel, abs_tol=abs_)
    if isinstance(x, list) and isinstance(y, list):
        if x and all(isinstance(e, dict) and ("object" in e or "material" in e) for e in x + y):
            # a split's rows: their order is by share, and near-equal shares (a row at 1e-19, another at 0)
            # swap places with the noise; compared by what each row names
            x, y = (sorted(v, key=lambda e: (str(e.get("object")), str(e.get("material")))) for v in (x, y))
        return len(x) == len(y) and all(_same(p, q, rel, abs_) for p, q in zip(x, y, strict=True))
    if isinstance(x, dict) and isinstance(y, dict):
        # a share is a fraction of the record's (tiny, for exact) difference: it moves with the noise by
        # up to about a tenth of a percentage point (seen: 0.0629 vs 0.0627); one point is a real change
        return x.keys() == y.keys() and all(_same(x[k], y[k], rel, SHARE_ABS if k == "share" else abs_)
                                            for k in x)
    if isinstance(x, str) and isinstance(y, str):  # a statement that quotes a figure ("mean abs 3.63e-06 …")
        nx, ny = _NUMBER.findall(x), _NUMBER.findall(y)
        return (_NUMBER.sub("#", x) == _NUMBER.sub("#", y) and len(nx) == len(ny)
                and all(_same(float(p), float(q), TEXT_REL, TEXT_ABS) for p, q in zip(nx, ny, strict=True)))
    return x == y


def differences(a: dict, b: dict, rel=1e-3, abs_=1e-5) -> list:
    out = []
    if a.keys() != b.keys():
        return [("keys", sorted(set(a) ^ set(b)))]
    for k in a:
        for f in a[k].keys() | b[k].keys():
            x, y = a[k].get(f), b[k].get(f)
            if not _same(x, y, rel, abs_):
                out.append((k, f, x, y))
    return out
