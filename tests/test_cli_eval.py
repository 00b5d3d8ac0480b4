"""The `eval`, `fit` and `models` commands through the installed entry point: output and error paths."""

import json
import math
import subprocess
from pathlib import Path

import pytest
from phong_approx.core import models

REPO = Path(__file__).resolve().parents[1]
EXE = REPO / ".venv" / "bin" / "phong-approx"


def run(*args):
    return subprocess.run([str(EXE), *args], capture_output=True, text=True, cwd=REPO, timeout=300)


def test_eval_exact_values():
    p = run("eval", "--method", "exact", "--n", "10", "--cos", "1", "0.5", "0", "-0.5")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["method"] == "exact" and d["n"] == 10.0 and d["cos"] == [1.0, 0.5, 0.0, -0.5]
    assert d["values"] == [1.0, 0.5**10, 0.0, 0.0]


def test_eval_every_method_matches_the_library():
    cos = ["0.999", "0.9", "0.5"]
    for mid in models.METHODS:
        p = run("eval", "--method", mid, "--n", "20", "--cos", *cos)
        assert p.returncode == 0, (mid, p.stderr)
        vals = json.loads(p.stdout)["values"]
        want = models.evaluate(mid, [float(c) for c in cos], 20.0)
        assert vals == pytest.approx(list(want), abs=1e-15), mid
    # a known value through the CLI: Schlick at t = 0.5, n = 4 is 0.5 / (4 − 2 + 0.5) = 0.2
    p = run("eval", "--method", "schlick", "--n", "4", "--cos", "0.5")
    assert json.loads(p.stdout)["values"] == [pytest.approx(0.2, abs=1e-15)]


@pytest.mark.parametrize("args, option", [
    (["--method", "nope", "--n", "10", "--cos", "0.5"], "--method"),
    (["--method", "exact", "--n", "0", "--cos", "0.5"], "--n"),
    (["--method", "exact", "--n", "-3", "--cos", "0.5"], "--n"),
    (["--method", "exact", "--n", "nan", "--cos", "0.5"], "--n"),
    (["--method", "exact", "--n", "inf", "--cos", "0.5"], "--n"),
    (["--method", "exact", "--n", "10", "--cos", "0.5", "1.5"], "--cos"),
    (["--method", "exact", "--n", "10", "--cos", "-1.01"], "--cos"),
])
def test_eval_bad_input_exit_2(args, option):
    p = run("eval", *args)
    assert p.returncode == 2
    assert option in p.stderr and "error" in p.stderr
    assert p.stdout == ""


def test_eval_unknown_method_lists_known():
    p = run("eval", "--method", "phong2", "--n", "10", "--cos", "0.5")
    assert p.returncode == 2 and "'phong2'" in p.stderr and "refit-3" in p.stderr


def test_eval_missing_and_malformed_arguments():
    p = run("eval", "--method", "exact", "--cos", "0.5")
    assert p.returncode == 2 and "--n" in p.stderr
    p = run("eval", "--method", "exact", "--n", "ten", "--cos", "0.5")
    assert p.returncode == 2 and "--n" in p.stderr


def test_help():
    for args in (["--help"], ["eval", "--help"], ["fit", "--help"], ["models", "--help"]):
        p = run(*args)
        assert p.returncode == 0 and "usage" in p.stdout.lower(), args
    assert "--segments" in run("fit", "--help").stdout
    assert "--plots" in run("models", "--help").stdout


@pytest.mark.parametrize("args, option", [
    (["--segments", "0"], "--segments"),
    (["--segments", "99"], "--segments"),
    (["--segments", "3", "--degree", "3"], "--degree"),
    (["--segments", "3", "--degree", "0"], "--degree"),
    (["--segments", "3", "--cutoff", "1"], "--cutoff"),
    (["--segments", "3", "--cutoff", "nan"], "--cutoff"),
    (["--segments", "3", "--cutoff", "-1000"], "--cutoff"),
])
def test_fit_bad_input_exit_2(args, option):
    p = run("fit", *args)
    assert p.returncode == 2
    assert option in p.stderr and p.stdout == ""


def test_fit_json():
    p = run("fit", "--segments", "2", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    f = d["fit"]
    assert f["segments"] == 2 and f["degree"] == 2 and len(f["pieces"]) == 2
    shipped = models.REFIT_PIECES[2]
    for got, (lo, hi, c) in zip(f["pieces"], shipped, strict=True):
        assert got["lo"] == pytest.approx(lo, abs=1e-4) and got["hi"] == pytest.approx(hi, abs=1e-4)
        assert got["coeffs"] == pytest.approx(list(c), abs=1e-4)
    assert f["cutoff"] == f["pieces"][-1]["lo"]
    assert f["max_abs_error"] >= 2.0 ** f["cutoff"]
    assert [r["name"] for r in d["paper_chebyshev"]] == ["f1", "f2"]


def test_fit_human_and_fixed_cutoff():
    p = run("fit", "--segments", "2", "--cutoff", "-6")
    assert p.returncode == 0, p.stderr
    assert "cut-off x = -6" in p.stdout and "Chebyshev" in p.stdout and "REFIT_PIECES" in p.stdout


def test_models_bad_plots_dir(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    p = run("models", "--plots", str(f))
    assert p.returncode == 2 and "--plots" in p.stderr and str(f) in p.stderr
    assert f.read_text() == "x"


def test_models_json_and_plots(tmp_path):
    out = tmp_path / "figs"
    p = run("models", "--json", "--plots", str(out))
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert set(d) == {"claims", "methods"}
    for c in d["claims"]:
        assert set(c) == {"id", "paper", "recomputed", "tolerance", "relation", "holds", "note"} \
            and isinstance(c["holds"], bool)
    assert [m["id"] for m in d["methods"]] == list(models.METHODS)
    for m in d["methods"]:
        assert set(m) == {"id", "max_abs_error", "max_rel_error_epicentre", "ops", "division", "angle"}
        assert math.isfinite(m["max_abs_error"]) and set(m["ops"]) == set(models.COST_KINDS)
    byid = {c["id"]: c for c in d["claims"]}
    assert byid["f2-blooming"]["holds"] is False and byid["omega-max-abs"]["holds"] is True
    assert sorted(x.name for x in out.iterdir()) == [
        "errors_n10.png", "errors_n100.png", "fig1_paper_n10.png", "fig2_f1_error_n10.png"]


def test_models_human():
    p = run("models")
    assert p.returncode == 0, p.stderr
    for cid in ("omega-max-abs", "adherent-point", "chebyshev-f2"):
        assert cid in p.stdout
    for mid in models.METHODS:
        assert mid in p.stdout
