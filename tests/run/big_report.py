"""A report of a big batch, made from tests/run/report_fixture.py's run: every file a copy of its first
scene under a new name (the same images, linked), one in ten an error. For measuring how the report
opens with hundreds of files: ``python -m tests.run.big_report N OUT`` writes OUT/report/index.html and
prints how long it took.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

from phong_pipeline.client import cache, provenance, report, results
from phong_pipeline.commands import run

from tests.run import report_fixture

METHODS = ("exact", "schlick")


def build(out: Path, n: int) -> tuple[Path, dict]:
    """Write the report of ``n`` files into ``out``; → (its index.html, results.json as written)."""
    out = Path(out)
    scenes0, _store, records0, res0, paths0 = report_fixture.build(out / "fixture", METHODS)
    first = scenes0[0]
    scenes, records, paths = [], [], {}
    for i in range(n):
        name = f"asset_library_item_{i:04d}.blend"
        bad = i % 10 == 3
        s = replace(first, name=name, slug=f"asset_library_item_{i:04d}", builtin=False,
                    description=f"user file /library/{name}", pov={} if bad else dict(first.pov),
                    error=f"{name!r} (--blend) is not a .blend file (no Blender header)" if bad else None)
        scenes.append(s)
        for r in records0:
            if r["scene"] != first.name:
                continue
            if bad:
                records.append(results.record(name, r["method"], r["pass"], "error", s.error, cached=False))
            else:
                records.append({**r, "scene": name})
        if not bad:
            for k, v in paths0.items():
                if len(k) == 4 and k[1] == first.name:
                    paths[(k[0], name, k[2], k[3])] = str(Path("fixture") / v)
    scenes_json = [{"name": s.name, "slug": s.slug, "builtin": s.builtin, "description": s.description,
                    "exponents": s.exponents, "error": s.error, "warnings": s.warnings, "size": list(s.size)}
                   for s in scenes]
    res = results.build(records, list(METHODS), scenes_json, run.method_info(METHODS), res0["settings"],
                        provenance.record({"povray": "test", "blender": "test"}, None, {}, {}, {}, {}), {})
    cache.atomic_write_json(out / "results.json", res)
    return report.write_report(out, res, records, scenes, paths), res


if __name__ == "__main__":
    t0 = time.perf_counter()
    html, _res = build(Path(sys.argv[2]), int(sys.argv[1]))
    print(f"{html}: written in {time.perf_counter() - t0:.1f} s, {html.stat().st_size / 1e6:.1f} MB")
