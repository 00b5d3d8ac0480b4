"""CI gates: thresholds on a run's records, from ``--fail-*`` and from a ``--thresholds`` TOML file.

A gate is a threshold on a comparison's figure, not a limit of the run's resources (those are
:mod:`phong_pipeline.limits`). Every gated metric is one of ``core.compare_metrics.METRICS``
with a ``gate``; :data:`METRICS` holds them by record key, and the options, the file's keys and
the checks all iterate it. A check is a verdict of its own
(:func:`check`), so ``run --json`` can list what passed as well as what did not.

The file (``--thresholds FILE``), every key optional::

    mean_abs = 2e-3                      # every method but exact, every scene
    [methods.schlick]                    # one method, every scene
    max_abs = 0.3
    [scenes.spheres]                     # every method but exact, one scene
    p99_abs = 0.01
    [scenes.spheres.methods.refit-3]     # one method on one scene
    p99_abs = 2e-3

The most specific table wins, metric by metric (scene+method, method, scene, top level). `exact`
is gated only where a ``methods.exact`` table names it: its error is the baseline's business.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from phong_approx.core import compare_metrics

from ..cli import UsageError

# record key → its metric, for those with a gate (``--fail-<gate>``; FLIP's apply to the beauty pass alone)
METRICS = {m.name: m for m in compare_metrics.METRICS if m.gate}
BASELINE_METHOD = "exact"


def add_arguments(p) -> None:
    """``--fail-mean X`` … one per metric, and ``--thresholds FILE``."""
    for key, m in METRICS.items():
        where = f" ({', '.join(m.passes)} pass)" if m.passes else ""
        p.add_argument(f"--fail-{m.gate}", type=float, metavar="X", dest=f"fail_{m.gate}",
                       help=f"exit 1 if any record's {m.label}{where} > X ({key} in results.json)")
    p.add_argument("--thresholds", metavar="FILE",
                   help="exit 1 if a threshold of this TOML file is exceeded: per scene, per method, or both "
                        "(docs: Pipeline → CI gates)")


def cli_thresholds(args) -> dict[str, float | None]:
    """``{record key: threshold or None}`` from the ``--fail-*`` options, each a finite number ≥ 0."""
    out = {}
    for key, m in METRICS.items():
        v = getattr(args, f"fail_{m.gate}", None)
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise UsageError(f"--fail-{m.gate} must be a finite number ≥ 0, got {v:g}")
        out[key] = None if v is None else float(v)
    return out


def _thresholds(table: dict, where: str, path: str) -> dict[str, float]:
    out = {}
    for k, v in table.items():
        if k not in METRICS:
            raise UsageError(f"--thresholds {path}: unknown key {k!r} in {where}; the metrics are "
                             f"{', '.join(METRICS)}, the tables [methods.ID], [scenes.NAME], "
                             "[scenes.NAME.methods.ID]")
        if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v >= 0):
            raise UsageError(f"--thresholds {path}: {where}{'.' if where != 'the top level' else ' '}{k} "
                             f"must be a finite number ≥ 0, got {v!r}")
        out[k] = float(v)
    return out


def _tables(d, key: str, where: str, path: str) -> dict:
    v = d.get(key, {})
    if not isinstance(v, dict) or not all(isinstance(t, dict) for t in v.values()):
        raise UsageError(f"--thresholds {path}: {where}{key} must hold tables, e.g. [{key}.NAME]")
    return v


def load(path_text: str, known_methods) -> dict:
    """The file as ``{"file", "default", "methods", "scenes": {name: {"limits", "methods"}}}`` (each table
    ``{metric: threshold}``; the keys as results.json's ``settings.thresholds.file_limits`` records them).

    Unreadable, not TOML, an unknown key or method, a value not a finite number ≥ 0: a UsageError
    naming the file and the key (exit 2, before any work).
    """
    try:
        doc = tomllib.loads(Path(path_text).read_text(encoding="utf-8"))
    except OSError as e:
        raise UsageError(f"--thresholds {path_text}: cannot read it: {e.strerror or e}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise UsageError(f"--thresholds {path_text}: not a TOML file: {e}") from None
    top = {k: v for k, v in doc.items() if k not in ("methods", "scenes")}

    def methods(d, where):
        out = {}
        for mid, t in _tables(d, "methods", where, path_text).items():
            if mid not in known_methods:
                raise UsageError(f"--thresholds {path_text}: unknown method {mid!r} in [{where}methods.{mid}]; "
                                 f"known: {', '.join(known_methods)}")
            out[mid] = _thresholds(t, f"[{where}methods.{mid}]", path_text)
        return out

    scenes = {}
    for name, t in _tables(doc, "scenes", "", path_text).items():
        where = f"scenes.{name}."
        scenes[name] = {"limits": _thresholds({k: v for k, v in t.items() if k != "methods"}, f"[scenes.{name}]",
                                          path_text),
                        "methods": methods(t, where)}
    return {"file": path_text, "default": _thresholds(top, "the top level", path_text),
            "methods": methods(doc, ""), "scenes": scenes}


def unused(spec: dict | None, scenes, methods) -> list[str]:
    """The file's scenes and methods this run does not have (their thresholds check nothing)."""
    if not spec:
        return []
    out = [f"scene {s!r}" for s in spec["scenes"] if s not in scenes]
    named = set(spec["methods"]) | {m for s in spec["scenes"].values() for m in s["methods"]}
    return out + [f"method {m!r}" for m in sorted(named) if m not in methods]


def file_thresholds(spec: dict, scene: str, method: str) -> dict[str, tuple[float, str]]:
    """``{metric: (threshold, table)}`` for one (scene, method): the most specific table wins."""
    sc = spec["scenes"].get(scene, {"limits": {}, "methods": {}})
    layers = [("scenes." + scene + ".methods." + method, sc["methods"].get(method)),
              ("methods." + method, spec["methods"].get(method))]
    if method != BASELINE_METHOD:
        layers += [("scenes." + scene, sc["limits"]), ("top level", spec["default"])]
    out: dict = {}
    for where, table in reversed(layers):
        for k, v in (table or {}).items():
            out[k] = (v, where)
    return out


def check(records: list[dict], cli: dict, spec: dict | None = None) -> list[dict]:
    """Every gate on every record it applies to: ``{scene, method, pass, metric, value, limit, by, ok}``.

    ``limit`` is the threshold, ``by`` is ``--fail-<gate>`` or ``FILE [table]``. Only records with
    status ok and a value are checked (a failed record already fails the run).
    """
    out = []
    for r in records:
        if r["status"] != "ok":
            continue
        per_file = file_thresholds(spec, r["scene"], r["method"]) if spec else {}
        for key, m in METRICS.items():
            if r.get(key) is None or (m.passes and r["pass"] not in m.passes):
                continue
            gates = []
            if cli.get(key) is not None:
                gates.append((cli[key], f"--fail-{m.gate}"))
            if key in per_file:
                threshold, where = per_file[key]
                gates.append((threshold, f"{spec['file']} [{where}]"))
            for threshold, by in gates:
                out.append({"scene": r["scene"], "method": r["method"], "pass": r["pass"], "metric": key,
                            "value": r[key], "limit": threshold, "by": by, "ok": r[key] <= threshold})
    return out


def exceeded(verdicts: list[dict]) -> list[str]:
    """The failed verdicts as lines: ``schlick on spheres (beauty): p99 abs 0.2 > 0.1 (--fail-p99)``."""
    return [f"{v['method']} on {v['scene']} ({v['pass']}): {METRICS[v['metric']].label} {v['value']:.3g} > "
            f"{v['limit']:g} ({v['by']})" for v in verdicts if not v["ok"]]
