"""The extension on Windows and macOS: every POSIX-only call in addon/ is listed here and sits behind a
platform guard with a portable path beside it; the node groups, materials, previews and the export
use none. Windows and macOS themselves are not available here: the portable paths are run on Linux
with the guards switched off (a real POV-Ray job, rendered and killed).
"""

from __future__ import annotations

import ast
import stat
import time
from pathlib import Path

import pytest
from phong_approx.core import export_pov, povray_run

from tests.pipeline import synthetic

ADDON = Path(__file__).resolve().parent.parent / "addon"

POSIX_ATTRS = {
    "os": {"killpg", "setsid", "setpgid", "getpgid", "setpgrp", "getpgrp", "fork", "forkpty", "getuid", "geteuid",
           "getgid", "getegid", "nice", "wait3", "wait4", "sched_setaffinity", "sched_getaffinity", "pipe2",
           "mkfifo", "chown", "lchown", "fchown", "sync", "statvfs", "getloadavg", "WNOHANG"},
    "signal": {"SIGKILL", "SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGALRM", "SIGCHLD", "SIGSTOP", "SIGCONT",
               "SIGPIPE", "alarm", "setitimer", "pthread_kill", "pthread_sigmask", "siginterrupt"},
}
POSIX_KEYWORDS = {"start_new_session", "preexec_fn", "pass_fds", "process_group", "user", "group", "extra_groups",
                  "umask"}
POSIX_MODULES = {"fcntl", "resource", "pwd", "grp", "termios", "tty", "pty", "posix"}
POSIX_STRINGS = {"bwrap"}  # bubblewrap: Linux namespaces
GUARDS = {"POSIX", "LINUX"}  # module constants from os.name / sys.platform


def _is_guard(test: ast.AST) -> bool:
    """An if-test naming the platform (not negated: the guarded code is the if's body)."""
    if isinstance(test, ast.UnaryOp) and isinstance(test.op, ast.Not):
        return False
    for n in ast.walk(test):
        if isinstance(n, ast.Name) and n.id in GUARDS:
            return True
        if isinstance(n, ast.Attribute) and (n.attr, getattr(n.value, "id", None)) in {("name", "os"),
                                                                                        ("platform", "sys")}:
            return True
    return False


def posix_uses(source: str) -> list[tuple[str, int, str]]:
    """[(what, line, function)] of every POSIX-only use in a module's source."""
    tree = ast.parse(source)
    docstrings = {id(n.body[0].value) for n in ast.walk(tree)
                  if isinstance(n, ast.Module | ast.FunctionDef | ast.ClassDef) and n.body
                  and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}
    out = []

    def visit(node, func):
        for child in ast.iter_child_nodes(node):
            f = child.name if isinstance(child, ast.FunctionDef) else func
            what = None
            if isinstance(child, ast.Attribute) and isinstance(child.value, ast.Name) \
                    and child.attr in POSIX_ATTRS.get(child.value.id, ()):
                what = f"{child.value.id}.{child.attr}"
            elif isinstance(child, ast.keyword) and child.arg in POSIX_KEYWORDS:
                what = f"{child.arg}="
            elif isinstance(child, ast.Import | ast.ImportFrom):
                mods = [a.name for a in child.names] if isinstance(child, ast.Import) else [child.module or ""]
                what = next((f"import {m}" for m in mods if m.split(".")[0] in POSIX_MODULES), None)
            elif isinstance(child, ast.Dict):  # Popen arguments passed as **{"start_new_session": …}
                what = next((f"{k.value}=" for k in child.keys if isinstance(k, ast.Constant)
                             and k.value in POSIX_KEYWORDS), None)
            elif isinstance(child, ast.Constant) and isinstance(child.value, str) and id(child) not in docstrings \
                    and any(s in child.value for s in POSIX_STRINGS):
                what = repr(child.value)
            if what:
                out.append((what, child.lineno, f))
            visit(child, f)

    visit(tree, None)
    return out


def unguarded(source: str) -> list[tuple[str, int, str]]:
    """The uses of :func:`posix_uses` not behind a guard: a use is guarded when it is in the body of
    an ``if`` on the platform, or in a function every caller of which (in the module) calls it there."""
    tree = ast.parse(source)
    guarded_lines: set[int] = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.If) and _is_guard(n.test):
            for b in n.body:
                guarded_lines.update(range(b.lineno, b.end_lineno + 1))
    funcs = {n.name: n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    calls: dict[str, list[tuple[int, str | None]]] = {name: [] for name in funcs}

    def visit(node, func):
        for child in ast.iter_child_nodes(node):
            f = child.name if isinstance(child, ast.FunctionDef) else func
            if isinstance(child, ast.Call) and isinstance(child.func, ast.Name) and child.func.id in calls:
                calls[child.func.id].append((child.lineno, func))
            visit(child, f)

    visit(tree, None)
    safe: set[str] = set()
    changed = True
    while changed:  # a function is safe when every call of it is guarded or in a safe function
        changed = False
        for name, sites in calls.items():
            if name not in safe and sites and all(ln in guarded_lines or f in safe for ln, f in sites):
                safe.add(name)
                changed = True
    return [u for u in posix_uses(source) if u[1] not in guarded_lines and u[2] not in safe]


def _inventory():
    return {str(p.relative_to(ADDON)): posix_uses(p.read_text()) for p in sorted(ADDON.rglob("*.py"))}


def test_every_posix_only_call_in_the_addon_is_listed_and_guarded():
    inv = {f: uses for f, uses in _inventory().items() if uses}
    # the list: the POV-Ray runner of Compare with POV-Ray (and of the pipeline), the children's
    # memory limits (Linux's prlimit) and the owner checks of our private folders (user ids)
    assert {f: sorted({w for w, _ln, _f in uses}) for f, uses in inv.items()} == {
        "core/povray_run.py": ["'bwrap'", "os.WNOHANG", "os.killpg", "os.wait4", "signal.SIGKILL", "start_new_session="],
        "core/child_proc.py": ["import resource"], "core/private.py": ["os.geteuid"]}
    for f in inv:
        assert unguarded((ADDON / f).read_text()) == [], f


def test_node_groups_materials_previews_and_export_use_none():
    inv = _inventory()
    for f in ("blender/nodes.py", "blender/materials.py", "blender/props.py", "blender/ui.py", "blender/panels.py",
              "blender/operators.py", "core/models.py", "core/palette.py", "core/export_pov.py",
              "blender/scene_data.py", "blender/compare.py", "blender/compare_job.py", "blender/pov_ops.py"):
        assert inv[f] == [], f


def test_positive_control_the_scanner_sees_unguarded_calls():
    """The runner as it was before the guards (setsid, killpg, bwrap unconditionally) is flagged;
    guarded in a negated test or only by a comment, too."""
    before = '''
import os, signal, subprocess, shutil
def start(cmd):
    return subprocess.Popen(cmd, start_new_session=True)
def kill(p):
    os.killpg(p.pid, signal.SIGKILL)
def sandbox():
    return shutil.which("bwrap")
def negated(p):
    if not POSIX:
        os.killpg(p.pid, signal.SIGKILL)
'''
    assert [w for w, _ln, _f in unguarded(before)] == ["start_new_session=", "os.killpg", "signal.SIGKILL", "'bwrap'",
                                                      "os.killpg", "signal.SIGKILL"]
    after = '''
import os, signal, shutil
def helper():
    return shutil.which("bwrap")
def kill(p):
    if POSIX:
        os.killpg(p.pid, signal.SIGKILL)
    else:
        p.kill()
def sandbox():
    if LINUX:
        return helper()
    return None
def unguarded_caller():
    return helper()
'''
    assert [w for w, _ln, _f in unguarded(after)] == ["'bwrap'"]  # helper has one unguarded caller
    assert unguarded(after.replace("def unguarded_caller():\n    return helper()\n", "")) == []


def _job(tmp_path, w=12, h=8):
    """A real POV-Ray job of the extension's exporter (a lit quad); its .ini."""
    return export_pov.write_pov(synthetic.quad_scene(), tmp_path, "beauty", w, h)["ini"]


@pytest.fixture
def portable(monkeypatch):
    """The guards off: what runs on Windows (no process groups, signals or bubblewrap)."""
    monkeypatch.setattr(povray_run, "POSIX", False)
    monkeypatch.setattr(povray_run, "LINUX", False)
    povray_run.sandbox_available.cache_clear()
    yield
    povray_run.sandbox_available.cache_clear()


@pytest.mark.povray
def test_the_portable_path_renders_and_kills_a_job(portable, tmp_path):
    assert povray_run.group_kwargs() == {"creationflags": 0}  # CREATE_NEW_PROCESS_GROUP on Windows
    assert povray_run.sandbox_prefix(tmp_path, "/usr/bin/povray") == [] and not povray_run.sandbox_available()
    job = _job(tmp_path / "a")
    res = povray_run.render(job, timeout_s=60)
    assert res["ok"] and not res["confined"] and Path(res["image"]).stat().st_size > 0, res["message"]
    slow = _job(tmp_path / "b", 1600, 1200)
    run = povray_run.PovrayJob(slow, timeout_s=60)
    time.sleep(0.05)
    run.kill()  # Popen.kill, no killpg
    assert run.proc.returncode is not None and run.res["message"].endswith("POV-Ray cancelled")


def test_povray_is_found_where_macos_and_windows_install_it(tmp_path, monkeypatch):
    names, folders = povray_run.povray_candidates("darwin")
    assert names == ["povray"] and folders == ["/opt/homebrew/bin", "/usr/local/bin"]  # Homebrew
    names, folders = povray_run.povray_candidates("win32", {"ProgramFiles": r"C:\Program Files"})
    assert names[0] == "pvengine64.exe" and folders == [str(Path(r"C:\Program Files") / "POV-Ray" / "v3.7" / "bin")]
    # found in a platform's folder when PATH does not have it (a Blender started from the Dock)
    exe = tmp_path / "bin" / "povray"
    exe.parent.mkdir()
    exe.write_text("#!/bin/sh\n")
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.setattr(povray_run, "povray_candidates", lambda platform, environ=None: (["povray"], [str(exe.parent)]))
    assert povray_run.find_povray(platform="darwin") == str(exe)
    monkeypatch.setattr(povray_run, "povray_candidates", lambda platform, environ=None: (["povray"], []))
    with pytest.raises(povray_run.PovrayMissing, match="brew install povray"):
        povray_run.find_povray(platform="darwin")


def test_windows_engine_gets_its_console_arguments():
    assert povray_run.povray_command(r"C:\POV-Ray\v3.7\bin\pvengine64.exe", "beauty.ini")[1:] == \
        ["/EXIT", "/RENDER", "beauty.ini"]
    assert povray_run.povray_command("/usr/bin/povray", "beauty.ini") == ["/usr/bin/povray", "beauty.ini"]
