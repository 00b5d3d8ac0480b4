"""The comparison of two runs' records (tests/run/records.py) allows Cycles' noise and nothing more."""

from tests.run.records import differences


def _rec(share_a, share_b, mean=2.55e-7, fact="mean abs 2.55e-07 is within 2× of the floor (1.36e-07)"):
    rows = [{"object": "A", "material": "M", "share": share_a, "mean_abs": mean, "pixels": 10, "facts": [fact]},
            {"object": "B", "material": "N", "share": share_b, "mean_abs": 1e-23, "pixels": 5, "facts": []}]
    return {("s", "exact", "beauty"): {"mean_abs": 1e-6, "status": "ok", "by_object": rows}}


def test_noise_is_the_same_run():
    a = _rec(0.0629, 1.85e-17)
    b = _rec(0.0627, 0.0, mean=2.54e-7, fact="mean abs 2.54e-07 is within 2× of the floor (1.36e-07)")
    b[("s", "exact", "beauty")]["by_object"].reverse()  # near-equal shares swap places
    assert differences(a, b) == []


def test_a_real_change_is_a_difference():
    # the positive controls: a share moved by 5 points, a count, a fact's words, a row missing
    assert differences(_rec(0.10, 0.0), _rec(0.15, 0.0))
    b = _rec(0.10, 0.0)
    b[("s", "exact", "beauty")]["by_object"][0]["pixels"] = 11
    assert differences(_rec(0.10, 0.0), b)
    assert differences(_rec(0.10, 0.0), _rec(0.10, 0.0, fact="mean abs 2.55e-07 is far from the floor (1.36e-07)"))
    assert differences(_rec(0.10, 0.0), _rec(0.10, 0.0, fact="mean abs 3.55e-07 is within 2× of the floor (1.36e-07)"))
    b = _rec(0.10, 0.0)
    b[("s", "exact", "beauty")]["by_object"].pop()
    assert differences(_rec(0.10, 0.0), b)


def test_a_tiny_figure_in_a_fact_moves_with_the_noise():
    fact = "92 % of the shading difference is on object 'floor' (mean abs {})"
    a = _rec(0.10, 0.0, fact=fact.format("1.09e-06"))
    assert not differences(a, _rec(0.10, 0.0, fact=fact.format("1.13e-06")))  # 4e-8 apart: noise
    assert differences(a, _rec(0.10, 0.0, fact=fact.format("1.29e-06")))  # 2e-7 apart: a change
