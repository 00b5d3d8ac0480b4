"""Where a record's difference is, as text: the console's lines for failing scenes and `explain`'s.

Reads the rows of :mod:`phong_approx.core.breakdown` that a record carries (``by_object``,
``coverage_by_object``, results.json) and says the biggest share in one sentence —
"92 % of the shading difference is on object 'floor' (material 'Wood')" — with each top object's
known causes (its ``facts``), or "no known cause".
"""

from __future__ import annotations

NO_CAUSE = "no known cause"


def _pct(share: float) -> str:
    v = 100.0 * float(share)
    return f"{v:.0f} %" if v >= 1 or v == 0 else f"{v:.2g} %"


def _quoted(v) -> str:
    return repr(str(v))


def material_words(row: dict) -> str:
    """" (material 'Wood')", or " (materials 'Wood', 'Steel')" for an object with several."""
    if row.get("materials"):
        return " (materials " + ", ".join(_quoted(m) for m in row["materials"][:3]) + \
            (f" and {len(row['materials']) - 3} more" if len(row["materials"]) > 3 else "") + ")"
    return f" (material {_quoted(row['material'])})" if row.get("material") else ""


def shading_sentence(row: dict) -> str:
    mat = material_words(row)
    return f"{_pct(row['share'])} of the shading difference is on object {_quoted(row['object'])}{mat}"


def coverage_sentence(row: dict) -> str:
    return (f"{_pct(row['share'])} of the coverage mismatch is on object {_quoted(row['object'])} (seen by "
            f"POV-Ray only on {row.get('povray_only', 0):,} pixels, by Cycles only on {row.get('blender_only', 0):,})")


def causes(row: dict) -> list[str]:
    """The row's facts, or :data:`NO_CAUSE` (the (other) and background rows have none to tell)."""
    return list(row.get("facts") or []) or [NO_CAUSE]


def record_lines(rec: dict, top: int = 3, min_share: float = 0.01, coverage: bool = True) -> list[str]:
    """Lines for one record: its biggest rows of the shading split (up to ``top``, those with at
    least ``min_share``), each with its causes; then the coverage split's the same way (when it
    has mismatched pixels). Empty when the record has no split (no id pass)."""
    out = []
    parts = [("by_object", shading_sentence)]
    if coverage:
        parts.append(("coverage_by_object", coverage_sentence))
    for key, sentence in parts:
        rows = [r for r in (rec.get(key) or []) if r.get("share", 0) >= min_share][:top]
        for r in rows:
            out.append(sentence(r))
            if r.get("object_id"):  # a real object: what is known of it
                out.extend(f"    {c}" for c in causes(r))
    return out


def failing_records(results: dict) -> list[dict]:
    """The exact records of the scenes and passes that fail the baseline, in its order."""
    recs = {(r["scene"], r["pass"]): r for r in results.get("records", []) if r.get("method") == "exact"}
    return [recs[(b["scene"], b["pass"])] for b in results.get("baseline", {}).get("rows", [])
            if not b["ok"] and (b["scene"], b["pass"]) in recs]
