"""Records of two runs compared metric for metric.

Cycles is not bit-reproducible run to run: a handful of pixels differ by one float32 ulp (seen:
≤ 3.6e-7 on ≤ 19 of 3,600 pixels for the same cache key), so metrics agree to ~1e-6 relative, not
to the last bit. Everything that is not a float must be equal; floats to rel 1e-4 or abs 1e-7.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

TIMES = {"blender_s", "povray_s", "compare_s", "flip_s", "cached"}


def records(out: Path) -> dict:
    r = json.loads((Path(out) / "results.json").read_text())
    return {(x["scene"], x["method"], x["pass"]): {k: v for k, v in x.items() if k not in TIMES}
            for x in r["records"]}


def differences(a: dict, b: dict, rel=1e-4, abs_=1e-7) -> list:
    out = []
    if a.keys() != b.keys():
        return [("keys", sorted(set(a) ^ set(b)))]
    for k in a:
        for f in a[k].keys() | b[k].keys():
            x, y = a[k].get(f), b[k].get(f)
            if isinstance(x, float) and isinstance(y, float):
                if not math.isclose(x, y, rel_tol=rel, abs_tol=abs_):
                    out.append((k, f, x, y))
            elif x != y:
                out.append((k, f, x, y))
    return out
