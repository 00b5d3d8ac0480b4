"""Run a POV-Ray job written by :mod:`phong_approx.core.export_pov`, confined to its folder. No bpy.

Shared by the comparison pipeline (``phong_pipeline.workers.povray``) and the extension's Compare
with POV-Ray. :func:`render` ``(job_dir_or_ini, timeout_s=120, pass_name="beauty", exe=None)`` →
``dict(ok, image, seconds, cpu_s, message, log, confined)``; :class:`PovrayJob` is the same run started in
the background (``poll()`` / ``kill()`` / ``result()``), for a caller that must stay responsive or
that runs several jobs at once.

Most of a small job's wall time is POV-Ray 3.7 waiting, not working: its front end and back end
hand messages to each other through queues polled every 50 ms, so even a 64×64 sphere takes
~0.6 s of which ~0.01 s is CPU (``strace -f`` shows a dozen 50 ms timed waits that
expire, in every run, confined or not). That idle cannot be removed from outside, so callers
overlap jobs instead (the pipeline's POV-Ray stage runs many at once). ``cpu_s`` is the process'
own CPU time (``wait4``): a confined job's POV-Ray runs in a PID namespace of its own whose CPU
never reaches us, and there it is only bubblewrap's.

The job runs ``povray <pass>.ini`` in the job folder with ``HOME`` set to that folder, so POV-Ray reads
the folder's ``.povray/3.7/povray.conf`` (asking for file I/O in the folder only, no shell-outs); all
its messages go to ``<pass>.log``. A parse error, a crash, a missing image or the time limit → ``ok``
False and ``message`` carrying POV-Ray's own error lines and the scene's name; it never raises for a
failing job. Caveat, checked: Debian's POV-Ray 3.7.0.10 misreads the ``[File I/O Security]`` level of
any povray.conf (its parser compares the wrong way), which leaves I/O restrictions *off* whatever the
conf says. So the job is confined from outside: where bubblewrap (``bwrap``) can make a namespace,
POV-Ray runs in one that sees only the read-only system (/usr, /etc), a private /tmp of at most
:data:`TMP_BYTES` (bubblewrap 0.8 on) and the job folder, the only writable place (:func:`sandbox_prefix`;
``res["confined"]``), with no capabilities (``--cap-drop ALL``: as root, bwrap keeps them
otherwise) and an environment of its own (``--clearenv``, then :data:`SANDBOX_ENV` and HOME). Without bubblewrap it runs unconfined
(:data:`UNCONFINED_WARNING`) unless ``unconfined_ok=False``, which refuses the job instead. Every run
has a memory limit (``memory_bytes``, default 8 GB of address space) and a CPU-time limit (the time
limit × the cores, or ``cpu_s``), set by ``prlimit`` before the sandbox starts (:func:`job_command`);
a job that hits one fails with a message naming the limit and, from ``raise_with``, what raises it.

Portability: every POSIX-only call sits behind :data:`POSIX` or :data:`LINUX` with a portable path
beside it (tests/test_portability.py lists them): the run's own process group (``setsid``, killed
with ``killpg``/SIGKILL so that bubblewrap's inner process goes too) is, elsewhere, a new process
group killed with ``Popen.kill``; bubblewrap (Linux only) is, elsewhere, no confinement
(``confined`` False), and so are the limits (``prlimit`` is util-linux's). :func:`find_povray` also looks where POV-Ray is installed on macOS (Homebrew)
and Windows (POV-Ray for Windows' ``pvengine64.exe``, run as ``pvengine64.exe /EXIT /RENDER
<pass>.ini``: :func:`povray_command`). Tested on Linux only.
"""

from __future__ import annotations

import json
import ntpath
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from functools import lru_cache
from pathlib import Path

from .untrusted import display_name

POSIX = os.name == "posix"  # process groups and signals
LINUX = sys.platform.startswith("linux")  # bubblewrap


class PovrayMissing(Exception):
    """No povray executable (the message says what to install or set)."""


INSTALL_HINT = {
    "linux": "install POV-Ray 3.7: `apt-get install povray`",
    "darwin": "install POV-Ray 3.7: `brew install povray`",
    "win32": "install POV-Ray for Windows 3.7 (povray.org) or set the POV-Ray path to its pvengine64.exe",
}


def povray_candidates(platform: str = sys.platform, environ=None) -> tuple[list[str], list[str]]:
    """(names, folders) where POV-Ray is looked for beyond PATH: a Blender started from the macOS
    Dock or the Windows Start menu does not see a shell's PATH."""
    environ = os.environ if environ is None else environ
    if platform == "darwin":  # Homebrew on Apple silicon, then on Intel
        return ["povray"], ["/opt/homebrew/bin", "/usr/local/bin"]
    if platform == "win32":
        roots = [environ.get(k) for k in ("ProgramFiles", "ProgramW6432", "ProgramFiles(x86)")]
        return (["pvengine64.exe", "pvengine.exe", "povray.exe"],
                [str(Path(r) / "POV-Ray" / "v3.7" / "bin") for r in roots if r])
    return ["povray"], []


def find_povray(path: str = "", platform: str = sys.platform, environ=None) -> str:
    """The POV-Ray executable: ``path`` if given (a file or a name on PATH), else the platform's
    names on PATH, then in its usual folders (:func:`povray_candidates`)."""
    if path:
        exe = shutil.which(os.path.expanduser(path))
        if not exe:
            raise PovrayMissing(f"POV-Ray: {path!r} is not an executable")
        return exe
    names, folders = povray_candidates(platform, environ)
    for where in (None, *([os.pathsep.join(folders)] if folders else [])):  # PATH first
        for name in names:
            if exe := shutil.which(name, path=where):
                return exe
    hint = INSTALL_HINT.get(platform, INSTALL_HINT["linux"])
    raise PovrayMissing(f"{names[0]} not found on PATH{' or in ' + ', '.join(folders) if folders else ''} ({hint})")


def povray_command(exe: str, ini_name: str) -> list[str]:
    """The command rendering ``ini_name``: POV-Ray for Windows' GUI engine needs /EXIT /RENDER to
    render a file and quit (its console use); POV-Ray for Unix and macOS takes the INI file."""
    if ntpath.basename(exe).lower().startswith("pvengine"):  # ntpath: splits at \\ and / alike
        return [exe, "/EXIT", "/RENDER", ini_name]
    return [exe, ini_name]


def group_kwargs() -> dict:
    """Popen arguments that start the run in a process group of its own."""
    if POSIX:
        return {"start_new_session": True}  # setsid: killpg reaches bubblewrap's inner process too
    return {"creationflags": getattr(subprocess, "CREATE_NEW_PROCESS_GROUP", 0)}


def kill_group(proc: subprocess.Popen) -> None:
    """Kill ``proc`` and its process group (started with :func:`group_kwargs`) and reap it."""
    if POSIX:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:  # already gone
            pass
    else:  # no bubblewrap there: POV-Ray is the only process (TerminateProcess)
        proc.kill()
    proc.wait()


def job_paths(job_dir_or_ini, pass_name: str) -> tuple[Path, Path]:
    p = Path(job_dir_or_ini)
    if p.suffix == ".ini":
        return p.resolve().parent, p.resolve()
    return p.resolve(), (p / f"{pass_name}.ini").resolve()


def job_images(ini: Path) -> list[Path]:
    """The images a job writes: its ``Output_File_Name`` (default ``<ini stem>.png``), or with
    ``Final_Frame`` n (frames 1…n, :func:`phong_approx.core.export_pov.write_passes`) one per frame,
    ``<stem><i>.png`` with i padded to n's digits, as POV-Ray 3.7 names them."""
    name = _ini_value(ini, "Output_File_Name") or ini.with_suffix(".png").name
    last = _ini_value(ini, "Final_Frame")
    if not last:
        return [ini.parent / name]
    n = int(last)
    stem, suffix = os.path.splitext(name)
    return [ini.parent / f"{stem}{i:0{len(str(n))}d}{suffix}" for i in range(int(_ini_value(ini, "Initial_Frame") or 1), n + 1)]


def _ini_value(ini: Path, key: str) -> str | None:
    for line in ini.read_text().splitlines():
        k, _, v = line.partition("=")
        if k.strip().lower() == key.lower():
            return v.strip()
    return None


def error_lines(log: str) -> str:
    """POV-Ray's own error message from its console output (the parse/render error block)."""
    lines = log.splitlines()
    keep = []
    for i, line in enumerate(lines):
        if re.search(r"(Parse Error|Fatal error|Error:|error:|Render failed|Segmentation|terminated)", line) \
                and "Possible Parse Error" not in line:
            keep.extend(lines[max(0, i - 1):i + 3])
    if not keep:  # the last lines are the best we have
        keep = [ln for ln in lines if ln.strip()][-6:]
    out, seen = [], set()
    for ln in keep:
        if ln not in seen:
            seen.add(ln)
            out.append(ln.rstrip())
    return "\n".join(out)


def _scene_name(job: Path, ini: Path) -> str:
    meta = ini.with_suffix(".json")
    try:
        d = json.loads(meta.read_text())
        return display_name(d.get("scene") or d.get("source") or job.name)
    except (OSError, ValueError):
        return display_name(job.name)


# the whole environment inside the sandbox (--clearenv, then these): nothing of the worker's (its
# credentials, proxies, Dask's settings) reaches a scene; HOME is the job's folder (POV-Ray reads
# ~/.povray there), the C locale as POV-Ray's own
SANDBOX_ENV = {"PATH": "/usr/bin:/bin", "LC_ALL": "C"}
TMP_BYTES = 64 << 20  # the sandbox's /tmp, a tmpfs in memory: POV-Ray itself writes nothing there


@lru_cache(maxsize=1)
def bwrap_has_size() -> bool:
    """Whether this bubblewrap knows ``--size`` (0.8 on; 0.6 and 0.7, e.g. Ubuntu 22.04's, do not):
    without it the sandbox's /tmp is uncapped rather than the sandbox unavailable."""
    try:
        p = subprocess.run([shutil.which("bwrap") or "bwrap", "--help"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return False
    return "--size" in p.stdout + p.stderr


def _bwrap_args(job: Path, exe: str) -> list[str]:
    exe_dir = str(Path(exe).resolve().parent)
    args = [shutil.which("bwrap") or "bwrap", "--ro-bind", "/usr", "/usr", "--ro-bind", "/etc", "/etc"]
    for d in ("/bin", "/lib", "/lib64", "/sbin"):  # symlinks into /usr on merged-/usr systems
        args += ["--ro-bind-try", d, d]
    if not exe_dir.startswith("/usr/"):
        args += ["--ro-bind", exe_dir, exe_dir]
    # --cap-drop ALL: root inside the sandbox has no capabilities (as root, bwrap would keep them,
    # and a read-only bind could then be remounted read-write from inside)
    env = ["--clearenv"]
    for k, v in {**SANDBOX_ENV, "HOME": str(job)}.items():
        env += ["--setenv", k, v]
    size = ["--size", str(TMP_BYTES)] if bwrap_has_size() else []
    return args + ["--dev", "/dev", "--proc", "/proc", *size, "--tmpfs", "/tmp",
                   "--bind", str(job), str(job), "--chdir", str(job), *env,
                   "--unshare-all", "--die-with-parent", "--cap-drop", "ALL"]


DEFAULT_MEMORY_BYTES = 8 << 30
CPU_SIGNALS = (signal.SIGXCPU,)
MEMORY_SIGNS = r"out of memory|bad_alloc|cannot allocate|thread_resource_error|Unknown error code"


def limits_prefix(memory_bytes: int | None = None, cpu_s: float | None = None) -> list[str]:
    """``prlimit`` (util-linux) setting POV-Ray's address space and CPU time before it (and its
    sandbox) starts: a hostile scene cannot take the machine's memory, or run on after the time
    limit in CPU the wall clock does not see. [] when neither is set."""
    if not (memory_bytes or cpu_s):
        return []
    exe = shutil.which("prlimit") or next((p for p in ("/usr/bin/prlimit", "/bin/prlimit") if os.access(p, os.X_OK)),
                                          None)
    if not exe:
        raise PovrayMissing("prlimit (util-linux) is not on PATH: POV-Ray's memory and CPU limits cannot be set")
    args = [exe]
    if memory_bytes:
        args.append(f"--as={int(memory_bytes)}")
    if cpu_s:  # soft: SIGXCPU; hard a little later: SIGKILL
        soft = max(1, int(cpu_s + 0.999))
        args.append(f"--cpu={soft}:{soft + 5}")
    return [*args, "--"]


def job_command(job: Path, exe: str, ini_name: str, memory_bytes=None, cpu_s=None, confined: bool = True) -> list[str]:
    """The whole command line of one POV-Ray run: limits, sandbox (where ``confined``), POV-Ray."""
    sandbox = []
    if LINUX and confined:  # bubblewrap is Linux's
        sandbox = _bwrap_args(job, exe)
    return [*run_limits(memory_bytes, cpu_s), *sandbox, *povray_command(exe, ini_name)]


def run_limits(memory_bytes=None, cpu_s=None) -> list[str]:
    """:func:`limits_prefix` on Linux (prlimit is util-linux's), else []."""
    return limits_prefix(memory_bytes, cpu_s) if LINUX else []


def _holds(cmd: list, part: list) -> bool:
    """True if ``part`` occurs in ``cmd`` as a run of consecutive items."""
    return any(cmd[i:i + len(part)] == part for i in range(len(cmd) - len(part) + 1))


UNCONFINED_WARNING = ("POV-Ray runs unconfined: bubblewrap is missing or may not create namespaces "
                      "here, so a scene could read and write any file this user can")


@lru_cache(maxsize=1)
def sandbox_available() -> bool:
    """True if bubblewrap is installed and may create namespaces here (some containers forbid it);
    False off Linux (bubblewrap is Linux's)."""
    if LINUX:
        if not shutil.which("bwrap"):
            return False
        with tempfile.TemporaryDirectory() as tmp:
            try:
                p = subprocess.run([*_bwrap_args(Path(tmp), "/usr/bin/true"), "/usr/bin/true"],
                                   capture_output=True, timeout=30)
            except (OSError, subprocess.TimeoutExpired):
                return False
            return p.returncode == 0
    return False


def sandbox_prefix(job: Path, exe: str) -> list[str]:
    """The bubblewrap command that confines a POV-Ray job to its folder, or [] where there is none."""
    if LINUX and sandbox_available():
        return _bwrap_args(job, exe)
    return []


class PovrayJob:
    """One POV-Ray run in the background: ``poll()`` → result dict or None while running; ``kill()``."""

    def __init__(self, job_dir_or_ini, timeout_s: float = 120.0, pass_name: str = "beauty", exe=None,
                 memory_bytes: int | None = DEFAULT_MEMORY_BYTES, unconfined_ok: bool = True, raise_with=None,
                 cpu_s: float | None = None):
        exe = exe or find_povray()
        # the options (or preferences) that raise each limit, named in its message
        self.raise_with = {"time": "the time limit", "memory": "the memory limit",
                           "sandbox": "allowing an unconfined POV-Ray", **(raise_with or {})}
        self.memory_bytes = memory_bytes
        # every thread may be busy all along: a backstop behind the wall-clock limit
        self.cpu_s = float(cpu_s or float(timeout_s) * (os.cpu_count() or 1))
        self.job, self.ini = job_paths(job_dir_or_ini, pass_name)
        self.timeout_s = float(timeout_s)
        self.res = {"ok": False, "image": None, "seconds": 0.0, "cpu_s": 0.0, "message": "",
                    "log": self.ini.with_suffix(".log"), "confined": False}
        self.scene = _scene_name(self.job, self.ini)
        self.proc = None
        self.done = False
        if not self.ini.is_file():
            self._finish(f"scene {self.scene}: POV-Ray job {self.ini} does not exist")
            return
        self.images = job_images(self.ini)
        self.image = self.images[0]
        for im in self.images:
            if im.exists():
                im.unlink()  # a stale image must not pass for a new one
        env = dict(os.environ, HOME=str(self.job))
        env.pop("POVINI", None)
        sandbox = sandbox_prefix(self.job, exe)
        if not sandbox and not unconfined_ok:
            self._finish(f"scene {self.scene}: {UNCONFINED_WARNING}; not run (install bubblewrap, or "
                         f"{self.raise_with['sandbox']})")
            return
        cmd = self.command(sandbox, exe)
        self.res["confined"] = bool(sandbox) and _holds(cmd, sandbox)
        self._log = open(self.res["log"], "w+b")
        self.t0 = time.perf_counter()
        # its own process group: a kill must reach bubblewrap's inner process and POV-Ray too (killed
        # early, the outer bwrap alone left the inner one blocked, orphaned, for good)
        self.proc = subprocess.Popen(cmd, cwd=self.job, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, **group_kwargs())
        self._pidfd = None
        if LINUX:  # a descriptor that becomes readable when the process ends: wait for that, not in steps
            try:
                self._pidfd = os.pidfd_open(self.proc.pid)
            except (AttributeError, OSError):  # Python built without it, or a kernel before 5.3
                pass

    def command(self, sandbox: list, exe: str) -> list:
        """The command line: the limits (:func:`limits_prefix`), the sandbox's prefix
        (:func:`sandbox_prefix`), POV-Ray and its job."""
        return [*run_limits(self.memory_bytes, self.cpu_s), *sandbox, *povray_command(exe, self.ini.name)]

    def _finish(self, message: str, ok: bool = False) -> dict:
        self.res.update(ok=ok, message=message, image=self.image if ok else None,
                        images=list(self.images) if ok else [])
        self.done = True
        if getattr(self, "_pidfd", None) is not None:
            os.close(self._pidfd)
            self._pidfd = None
        return self.res

    def _reap(self) -> int | None:
        """The exit status once the process has ended, else None; on POSIX reaped with ``wait4``, for
        its CPU time (``cpu_s`` stays 0 elsewhere)."""
        if POSIX and self.proc.returncode is None:
            try:
                pid, status, usage = os.wait4(self.proc.pid, os.WNOHANG)
            except ChildProcessError:  # already reaped
                return self.proc.poll()
            if pid == 0:
                return None
            self.proc.returncode = os.waitstatus_to_exitcode(status)
            self.res["cpu_s"] = usage.ru_utime + usage.ru_stime
        return self.proc.poll()

    def _output(self) -> str:
        self._log.flush()
        self._log.seek(0)
        out = self._log.read().decode(errors="replace")
        self._log.close()
        return out

    def _kill_group(self) -> None:
        kill_group(self.proc)

    def kill(self) -> None:
        """Stop POV-Ray (and its sandbox) now; the job fails and its image, if any, is removed."""
        if self.proc is not None and not self.done:
            self._kill_group()
            self._output()
            for im in self.images:
                if im.exists():
                    im.unlink()
            self._finish(f"scene {self.scene}: POV-Ray cancelled")

    def poll(self) -> dict | None:
        if self.done:
            return self.res
        rc = self._reap()
        self.res["seconds"] = time.perf_counter() - self.t0
        if rc is None:
            if self.res["seconds"] <= self.timeout_s:
                return None
            self._kill_group()
            self._output()
            frames = len(self.images)
            per = f"{self.timeout_s / frames:g} s per pass × {frames} passes, " if frames > 1 else ""
            return self._finish(f"scene {self.scene}: POV-Ray exceeded the time limit of {self.timeout_s:g} s "
                                f"({per}{self.ini}; raise it with {self.raise_with['time']})")
        out = self._output()
        if rc != 0:
            return self._finish(f"scene {self.scene}: POV-Ray failed (exit {rc}) on {self.ini}"
                                f"{self._limit_hit(rc, out)}:\n{error_lines(out)}")
        if missing := [im for im in self.images if not im.is_file()]:
            return self._finish(f"scene {self.scene}: POV-Ray wrote no image {missing[0]}:\n{error_lines(out)}")
        return self._finish("ok", ok=True)

    def _limit_hit(self, rc: int, out: str) -> str:
        """``: <the limit it hit> (raise it with …)`` when the exit says POV-Ray hit one of its limits."""
        sig = -rc if rc < 0 else rc - 128  # bubblewrap exits 128 + the signal that ended its child
        if sig in CPU_SIGNALS:
            return (f": it exceeded its CPU-time limit of {self.cpu_s:g} s (time limit × cores; raise it "
                    f"with {self.raise_with['time']})")
        # beyond its address space POV-Ray ends in one of several ways: a crash, a failed thread or
        # allocation, or 3.7's "Unknown error code" (exit 1); none names memory, so say it may be that
        crash = sig in (signal.SIGSEGV, signal.SIGABRT, signal.SIGBUS)
        if self.memory_bytes and (crash or re.search(MEMORY_SIGNS, out, re.I)):
            return (f": it may have run out of its memory limit of {self.memory_bytes / 2**30:g} GB (raise it "
                    f"with {self.raise_with['memory']})")
        return ""

    def result(self, interval: float = 0.01) -> dict:
        """Wait for the end (or the time limit) and return the result dict."""
        while (res := self.poll()) is None:
            wait = max(interval, min(0.5, self.timeout_s - self.res["seconds"]))
            if self._pidfd is not None:
                select.select([self._pidfd], [], [], wait)
            else:
                time.sleep(interval)
        return res


def render(job_dir_or_ini, timeout_s: float = 120.0, pass_name: str = "beauty", exe=None, **limits) -> dict:
    """Run one POV-Ray job to its end; see the module doc. Raises only :class:`PovrayMissing`.
    ``limits``: :class:`PovrayJob`'s ``memory_bytes``, ``unconfined_ok`` and ``raise_with``."""
    return PovrayJob(job_dir_or_ini, timeout_s, pass_name, exe, **limits).result()
