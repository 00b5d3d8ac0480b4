"""Markers from what each test uses (tests/tiers.py), and the unit tier's guard.

``-m unit`` (``make test-fast``) selects the tests that need no Blender, POV-Ray, cluster, browser,
install or toolchain, and turns the guard on for them.
"""

from __future__ import annotations

import os

import pytest

from tests import tiers


def pytest_configure(config):
    config.addinivalue_line("markers", f"{tiers.UNIT}: needs none of the tiers below (make test-fast)")
    for name, what in tiers.KNOWN.items():
        config.addinivalue_line("markers", f"{name}: {what}")
    if _unit_only(config):
        tiers.Guard.install()


def _unit_only(config) -> bool:
    return (config.getoption("markexpr", "") or "").strip() == tiers.UNIT


def item_tiers(item) -> set[str]:
    found = {m.name for m in item.iter_markers() if m.name in tiers.KNOWN}
    fn = getattr(item, "function", None)
    if fn is not None:
        found |= tiers.tiers_of(fn)
    info = getattr(item, "_fixtureinfo", None)
    for name in getattr(item, "fixturenames", ()):
        for fdef in (info.name2fixturedefs.get(name, ()) if info else ()):
            found |= tiers.tiers_of(fdef.func)
    params = getattr(getattr(item, "callspec", None), "params", {})
    # the add-on tests' Blender line, by version or by interpreter
    if str(params.get("version")) in ("4.2", "4.5") or ".venv-bpy4" in str(params.get("venv")):
        found.add("lts")
    return found


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist's loadgroup reads the xdist_group marks
def pytest_collection_modifyitems(config, items):
    for item in items:
        found = item_tiers(item)
        shares = sorted(t[len(tiers.SHARE):] for t in found if t.startswith(tiers.SHARE))
        found = {t for t in found if not t.startswith(tiers.SHARE)}
        for name in sorted(found - {m.name for m in item.iter_markers()}):
            item.add_marker(name)
        if not found:
            item.add_marker(tiers.UNIT)
        # under `-n N --dist loadgroup`: a module's tests in one process (its module fixtures made once),
        # the modules that share a result (the baseline suite's run) in one process too
        item.add_marker(pytest.mark.xdist_group(shares[0] if shares else item.module.__name__))


# on from before the test's first fixture (module-scoped ones included) to after its last teardown
@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item):
    tiers.Guard.active = tiers.Guard.installed and item.get_closest_marker(tiers.UNIT) is not None
    return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item, nextitem):
    try:
        return (yield)
    finally:
        tiers.Guard.active = False


@pytest.fixture(autouse=True)
def _environment_kept():
    """What a test's in-process code sets in ``os.environ`` is undone after it: the command line run in
    this process sets ``PYTHONSAFEPATH=1`` (``child_proc.guard_imports``), and a Dask cluster started here
    applies its nannies' pre-spawn environment (glibc's ``MALLOC_*`` thresholds) to this process; neither
    may reach a later test's children (a bpy script imports its siblings from its folder; a client whose
    glibc keeps freed memory measures more than it holds)."""
    before = dict(os.environ)
    yield
    for k in set(os.environ) - set(before):
        del os.environ[k]
    for k, v in before.items():
        if os.environ.get(k) != v:
            os.environ[k] = v
