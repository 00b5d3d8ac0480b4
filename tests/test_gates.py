"""CI gates: --fail-p99, --thresholds FILE (per scene, per method), run --json; exit codes as before.

The rules on records (gates.check) are checked on hand-made records; one real run (spheres, exact and
schlick, 48×32) then shows each gate deciding the exit status from its measured values, re-using
that run's cache (gates are not in any cache key, so nothing is rendered twice).
"""

from __future__ import annotations

import json

import pytest
from phong_approx.core import models
from phong_pipeline.cli import UsageError
from phong_pipeline.client import gates, results

from tests.run.cli import results as read_results
from tests.run.cli import run

METHODS = list(models.METHODS)


def rec(scene, method, pass_name, **values):
    return results.record(scene, method, pass_name, **values)


RECORDS = [
    rec("spheres", "exact", "beauty", mean_abs=1e-6, p99_abs=1e-5, max_abs=1e-5, flip_mean=1e-4),
    rec("spheres", "schlick", "beauty", mean_abs=0.01, p99_abs=0.2, max_abs=0.3, flip_mean=0.05),
    rec("spheres", "schlick", "specular", mean_abs=0.02, p99_abs=0.25, max_abs=0.35),
    rec("torus", "schlick", "specular", mean_abs=0.03, p99_abs=0.1, max_abs=0.2),
    rec("torus", "refit-3", "specular", mean_abs=1e-4, p99_abs=3e-3, max_abs=5e-3),
    rec("torus", "refit-3", "beauty", status="error", message="POV-Ray failed"),
]


def spec_of(tmp_path, text):
    f = tmp_path / "gates.toml"
    f.write_text(text)
    return gates.load(str(f), METHODS)


def failed(verdicts):
    return {(v["scene"], v["method"], v["pass"], v["metric"]) for v in verdicts if not v["ok"]}


def test_fail_p99_alone():
    cli = dict.fromkeys(gates.METRICS) | {"p99_abs": 0.15}
    v = gates.check(RECORDS, cli)
    assert failed(v) == {("spheres", "schlick", "beauty", "p99_abs"), ("spheres", "schlick", "specular", "p99_abs")}
    # every ok record with a value got a verdict, the failed record none; the option gates exact too (as before)
    assert len(v) == 5 and all(x["by"] == "--fail-p99" for x in v)
    assert gates.exceeded(v)[0] == "schlick on spheres (beauty): p99 abs 0.2 > 0.15 (--fail-p99)"


def test_file_precedence_and_exact_left_out(tmp_path):
    spec = spec_of(tmp_path, """
mean_abs = 0.015
[methods.schlick]
mean_abs = 0.025
[scenes.torus]
mean_abs = 1e-5
p99_abs = 0.05
[scenes.torus.methods.schlick]
mean_abs = 0.05
""")
    v = gates.check(RECORDS, dict.fromkeys(gates.METRICS), spec)
    by = {(x["scene"], x["method"], x["pass"], x["metric"]): x for x in v}
    # scene+method beats method beats scene beats the top level, metric by metric
    assert by[("torus", "schlick", "specular", "mean_abs")]["limit"] == 0.05
    assert by[("torus", "schlick", "specular", "p99_abs")]["limit"] == 0.05
    assert by[("spheres", "schlick", "specular", "mean_abs")]["limit"] == 0.025
    assert by[("torus", "refit-3", "specular", "mean_abs")]["limit"] == 1e-5
    assert "gates.toml [scenes.torus.methods.schlick]" in by[("torus", "schlick", "specular", "mean_abs")]["by"]
    assert failed(v) == {("torus", "schlick", "specular", "p99_abs"), ("torus", "refit-3", "specular", "mean_abs")}
    # exact is not gated by the top level or a scene's table...
    assert not any(x["method"] == "exact" for x in v)
    # ...only where named (the positive control: the same record is gated once named)
    spec = spec_of(tmp_path, "mean_abs = 0.05\n[methods.exact]\nmean_abs = 1e-7\n")
    assert failed(gates.check(RECORDS, dict.fromkeys(gates.METRICS), spec)) == {
        ("spheres", "exact", "beauty", "mean_abs")}


def test_flip_is_a_beauty_gate(tmp_path):
    spec = spec_of(tmp_path, "flip_mean = 0.01\n")
    v = gates.check(RECORDS, dict.fromkeys(gates.METRICS), spec)
    assert [(x["scene"], x["method"], x["pass"]) for x in v] == [("spheres", "schlick", "beauty")]


def test_cli_and_file_both_apply(tmp_path):
    spec = spec_of(tmp_path, "[methods.refit-3]\nmax_abs = 1e-3\n")
    cli = dict.fromkeys(gates.METRICS) | {"max_abs": 0.32}
    assert failed(gates.check(RECORDS, cli, spec)) == {
        ("spheres", "schlick", "specular", "max_abs"), ("torus", "refit-3", "specular", "max_abs")}


@pytest.mark.parametrize("text, message", [
    ("mean_ab = 1\n", "unknown key 'mean_ab' in the top level"),
    ("[methods.refit-9]\nmean_abs = 1\n", "unknown method 'refit-9' in [methods.refit-9]"),
    ("[scenes.spheres.methods.shlick]\np99_abs = 1\n", "unknown method 'shlick' in [scenes.spheres.methods.shlick]"),
    ("[scenes.spheres]\np99_abs = -1\n", "[scenes.spheres].p99_abs must be a finite number ≥ 0, got -1"),
    ("max_abs = nan\n", "max_abs must be a finite number ≥ 0"),
    ("max_abs = '0.1'\n", "max_abs must be a finite number ≥ 0, got '0.1'"),
    ("methods = 3\n", "methods must hold tables"),
    ("mean_abs = [\n", "not a TOML file"),
])
def test_bad_files_are_named_messages(tmp_path, text, message):
    with pytest.raises(UsageError) as e:
        spec_of(tmp_path, text)
    assert message in str(e.value) and "gates.toml" in str(e.value)


def test_unused_names_are_listed(tmp_path):
    spec = spec_of(tmp_path, "[scenes.nowhere]\nmean_abs = 1\n[methods.lyon]\nmean_abs = 1\n")
    assert gates.unused(spec, ["spheres"], ["exact", "schlick"]) == ["scene 'nowhere'", "method 'lyon'"]
    assert gates.unused(spec, ["spheres", "nowhere"], ["exact", "lyon"]) == []


# --- a real run ---------------------------------------------------------------------------------

ARGS = ["--scenes", "spheres", "--methods", "exact,schlick", "--resolution", "48x32", "--quiet"]


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gates")
    p = run([*ARGS, "--out", str(tmp / "base"), "--cache", str(tmp / "cache")])
    assert p.returncode == 0, p.stderr[-2000:]
    return {"tmp": tmp, "cache": tmp / "cache", "results": read_results(tmp / "base")}


def again(base, name, *extra):
    p = run([*ARGS, "--cache", str(base["cache"]), "--out", str(base["tmp"] / name), *extra])
    return p, read_results(base["tmp"] / name) if (base["tmp"] / name / "results.json").exists() else None


def value(res, method, pass_name, key):
    return next(r[key] for r in res["records"] if r["method"] == method and r["pass"] == pass_name)


def test_fail_p99_on_a_run(base):
    worst = max(r["p99_abs"] for r in base["results"]["records"])
    p, res = again(base, "p1", "--fail-p99", f"{worst * 1.001:.9g}")
    assert p.returncode == 0, p.stderr[-2000:]
    assert res["provenance"]["counts"]["blender"]["rendered"] == 0  # the gate re-used the cache
    p, res = again(base, "p2", "--fail-p99", f"{worst * 0.999:.9g}")
    assert p.returncode == 1 and "p99 abs" in p.stderr and "--fail-p99" in p.stderr
    assert res["thresholds_exceeded"] and res["settings"]["thresholds"]["fail_p99"] == pytest.approx(worst * 0.999)


def test_thresholds_file_and_json_on_a_run(base):
    schlick = {r["pass"]: r["p99_abs"] for r in base["results"]["records"] if r["method"] == "schlick"}
    f = base["tmp"] / "ci.toml"
    # per scene and method: schlick's p99 just above its values passes, exact is not gated
    f.write_text(f"mean_abs = 1e-12  # would fail exact if it were gated\n"
                 f"[scenes.spheres.methods.schlick]\nmean_abs = 1\np99_abs = {max(schlick.values()) * 1.001:.9g}\n")
    p, res = again(base, "t1", "--thresholds", str(f), "--json")
    assert p.returncode == 0, p.stderr[-2000:]
    printed = json.loads(p.stdout)  # stdout is the JSON alone; the summary went to stderr
    assert "Baseline" in p.stderr and "results:" in p.stderr
    assert printed["ok"] and printed["thresholds_exceeded"] == []
    assert printed["ranking"] == res["ranking"] and printed["gates"] == res["gates"]
    assert {g["method"] for g in printed["gates"]} == {"schlick"} and len(printed["gates"]) == 4
    assert res["settings"]["thresholds"]["file"] == str(f)
    assert res["settings"]["thresholds"]["file_limits"]["scenes"]["spheres"]["methods"]["schlick"]["mean_abs"] == 1
    assert printed["version"] == res["provenance"]["phong_approx"]["version"]
    # just below the larger pass's: exit 1, named in the JSON and on stderr
    limit = float(f"{max(schlick.values()) * 0.999:.9g}")
    f.write_text(f"[scenes.spheres.methods.schlick]\np99_abs = {limit!r}\n")
    p, _ = again(base, "t2", "--thresholds", str(f), "--json")
    assert p.returncode == 1
    printed = json.loads(p.stdout)
    assert not printed["ok"] and printed["baseline_ok"]
    assert printed["thresholds_exceeded"] == [
        f"schlick on spheres ({ps}): p99 abs {v:.3g} > {limit:g} ({f} [scenes.spheres.methods.schlick])"
        for ps, v in schlick.items() if v > limit]
    assert printed["thresholds_exceeded"]
    assert "threshold exceeded" in p.stderr


def test_bad_thresholds_file_is_exit_2_before_work(base):
    f = base["tmp"] / "bad.toml"
    f.write_text("[methods.shlick]\nmean_abs = 1\n")
    p, res = again(base, "bad", "--thresholds", str(f))
    assert p.returncode == 2 and "unknown method 'shlick'" in p.stderr and str(f) in p.stderr
    assert res is None


def test_names_not_in_the_run_are_a_note(base):
    f = base["tmp"] / "other.toml"
    f.write_text("[scenes.torus]\nmean_abs = 1e-12\n")
    p, _ = again(base, "note", "--thresholds", str(f))
    assert p.returncode == 0
    assert "names scene 'torus', which this run does not compare" in p.stderr
