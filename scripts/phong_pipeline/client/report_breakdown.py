"""The report's "where the difference is" tables under each scene (template ``breakdown.html.j2``).

From the records' splits (:mod:`phong_approx.core.breakdown`): per (method, pass), the shading
difference by object (with each object's material and known causes) and by material, and the
coverage mismatch by object, biggest share first. Exact's (the baseline) come first and open.
"""

from __future__ import annotations

from . import breakdown_text

TOP = 8  # rows shown per table (the records hold more; `phong-approx explain` prints them)


def _rows(rows: list | None, top: int) -> list[dict]:
    out = []
    for r in (rows or [])[:top] + [r for r in (rows or [])[top:] if r.get("object_id") is None and r.get("count")]:
        out.append({"count": 0, "material": None, "materials": [], "object": None, "povray_only": 0, "blender_only": 0, **r,
                    "causes": breakdown_text.causes(r) if r.get("object_id") else []})
    return out


def scene_view(records: list[dict], scene: str, top: int = TOP) -> list[dict]:
    """One entry per record of ``scene`` with a split: method, pass, the sentence of its biggest share,
    and the three tables' rows."""
    out = []
    mine = [r for r in records if r["scene"] == scene and r.get("by_object") is not None]
    mine.sort(key=lambda r: (r["method"] != "exact",))
    for r in mine:
        lead = r["by_object"][0] if r["by_object"] and r["by_object"][0]["share"] > 0 else None
        cov = r.get("coverage_by_object") or []
        out.append({"method": r["method"], "pass": r["pass"], "open": r["method"] == "exact",
                    "sentence": breakdown_text.shading_sentence(lead) if lead else "no shading difference",
                    "coverage_sentence": breakdown_text.coverage_sentence(cov[0]) if cov else "",
                    "by_object": _rows(r["by_object"], top), "by_material": _rows(r.get("by_material"), top),
                    "coverage_by_object": _rows(cov, top)})
    return out
