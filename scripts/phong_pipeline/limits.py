"""Every limit of `phong-approx run`, once: its option, default, unit, scope and what it guards.

:data:`LIMITS` is the one table. The client's options and their ``--help`` are made from it
(:func:`add_arguments`), their values checked by it (:func:`parse`: a message naming the option),
the docs' table is made from it (:func:`markdown_table`, ``docs/pipeline/limits.md``, which a unit
test compares), and every message of a scene, a task or a worker over a limit names the option
from it (:func:`message`, :data:`RAISE_WITH`). Adding a limit is one row here and the check where
it is measured.

A limit's **scope** says where its value goes and who checks it:

* ``task``: sent with each task as plain data (``RunConfig.budget``, a task's ``limits`` argument);
  the stage that measures it fails that scene alone when it is over (a failed task; the batch goes on).
* ``worker``: set in every worker process before its first task (the executor's worker plugin,
  :mod:`phong_pipeline.stages.worker_limits`): what the bpy host and POV-Ray are started with.
* ``client``: checked by the client before anything is sent (reading a user's .blend).

The defaults fit a 2-core, 24 GB machine running ``--jobs 2``. A gate (``--fail-*``,
``--thresholds``) is no limit: it is a threshold on a comparison's figures
(:mod:`phong_pipeline.client.gates`). This module imports nothing of the pipeline, so any layer may
import it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from phong_approx.core.povray_run import DEFAULT_MEMORY_BYTES
from phong_approx.core.scene_desc import MAX_PIXELS, MAX_SIDE

TASK, WORKER, CLIENT = "task", "worker", "client"
GIB = 1 << 30
UNITS = {"s": "seconds", "GB": "GiB (2³⁰ bytes)", "triangles": "triangles", "pixels": "pixels", "": ""}


@dataclass(frozen=True)
class Limit:
    key: str  # the value's name: RunConfig's (budget's, for the task scope), a task's, a worker's
    option: str  # the command-line option (a user's scripts use it: never renamed)
    default: float | bool  # in the option's unit
    unit: str  # the option's unit: a key of UNITS ("": a switch, or a plain count)
    scope: str  # TASK, WORKER or CLIENT (module doc)
    guards: str  # what it guards against: the docs' table
    help: str  # --help, before the default that add_arguments appends
    what: str = ""  # what is measured, as the message of a scene over the limit names it
    kind: str = "float"  # "float", "int" or "switch" (a flag that lifts a guard)
    low: float = 0.0  # the least value allowed (excluded when low_open)
    low_open: bool = True
    high: float | None = None  # the largest value allowed, if any
    scale: int = 1  # the code's value = the option's × scale (GB → bytes)

    @property
    def dest(self) -> str:
        """The option's argparse ``dest``."""
        return self.option.lstrip("-").replace("-", "_")

    @property
    def code_default(self):
        """The default as the code uses it (in bytes for GB)."""
        return self.default if self.kind == "switch" else self.convert(self.default)

    def convert(self, v):
        v = v * self.scale
        return int(v) if self.kind == "int" or self.scale != 1 else float(v)

    def shown(self, v=None) -> str:
        """A value in the option's unit, as help, messages and docs print it: 20,000,000; 600 s; 8 GB."""
        v = self.default if v is None else v
        if self.kind == "switch":
            return "on" if v else "off"
        num = f"{int(v):,}" if self.kind == "int" else f"{v:g}"
        return f"{num} {self.unit}" if self.unit in ("s", "GB") else num


LIMITS = {lim.key: lim for lim in (
    # POV-Ray holds ~150 bytes per triangle of a mesh2 with normals, Cycles about as much: 20 M
    # triangles is ~3 GB per renderer and worker, and minutes of render on 2 cores
    Limit("max_triangles", "--max-triangles", 20_000_000, "triangles", TASK,
          "a scene too big to render in memory and time: it fails alone before any render",
          "a scene with more triangles after instancing fails alone", "triangles after instancing", kind="int"),
    # opening and gathering a file: well above what a file of 100,000 instances takes
    Limit("read_timeout", "--read-timeout", 300.0, "s", TASK,
          "a file that makes Blender hang while it is opened, evaluated and gathered",
          "time limit of Blender opening and reading one file, in seconds: a file that makes Blender hang "
          "fails alone", "Blender's reading of the file (open, evaluate, gather)"),
    Limit("timeout", "--timeout", 600.0, "s", TASK,
          "a render that never ends: each POV-Ray pass (its CPU time: this × the cores) and each Blender render",
          "time limit of one POV-Ray render, and of one Blender render, in seconds", "a render"),
    Limit("max_pixels", "--max-pixels", MAX_PIXELS, "pixels", TASK,
          f"a frame too big for the workers' memory (each side is at most {MAX_SIDE} whatever the limit)",
          f"refuse a frame of more than N pixels, each side at most {MAX_SIDE} whatever N",
          "pixels of the frame", kind="int", low=1, low_open=False, high=MAX_SIDE * MAX_SIDE),
    Limit("memory_bytes", "--memory-limit", DEFAULT_MEMORY_BYTES / GIB, "GB", WORKER,
          "a file or render that takes the machine's memory: POV-Ray's and the bpy host's address space",
          "address space of each POV-Ray render and of each worker's Blender", "address space",
          low=0.25, low_open=False, high=1 << 20, scale=GIB),
    Limit("allow_unconfined", "--allow-unconfined", False, "", WORKER,
          "POV-Ray or Blender reading or writing outside its job: without it, POV-Ray and the bpy host run only "
          "in bubblewrap's sandbox",
          "run POV-Ray and the bpy host without bubblewrap's sandbox where it is missing (a warning; the run is "
          "marked unconfined)",
          kind="switch"),
    Limit("allow_external_paths", "--allow-external-paths", False, "", WORKER,
          "a .blend reading files outside its folder: without it, each such image, font or library is a "
          "warning and is not read",
          "let a .blend's images, fonts and libraries outside its folder be read (default: each is a warning "
          "and is not read)", kind="switch"),
    Limit("max_blend_bytes", "--max-blend-size", 4, "GB", CLIENT,
          "a compressed .blend that decompresses to terabytes (a zstd bomb) taking the client's memory",
          "refuse a compressed --blend file that decompresses to more than GB GiB", "decompressed size",
          scale=GIB),
)}

# the options that raise each limit phong_approx.core.povray_run's messages name (its ``raise_with``)
RAISE_WITH = {"time": LIMITS["timeout"].option, "memory": LIMITS["memory_bytes"].option,
              "sandbox": LIMITS["allow_unconfined"].option, "pixels": LIMITS["max_pixels"].option,
              "budget": "--memory-budget"}  # the batch's memory budget (client.config, stages.bounds)


def of_scope(scope: str) -> list[Limit]:
    return [lim for lim in LIMITS.values() if lim.scope == scope]


def defaults(scope: str | None = None) -> dict:
    """``{key: default}`` of every limit (of one scope), as the code uses the values."""
    return {lim.key: lim.code_default for lim in LIMITS.values() if scope in (None, lim.scope)}


def option(key: str) -> str:
    return LIMITS[key].option


def help_text(lim: Limit) -> str:
    """The option's ``--help``: its text and its default (a switch's help says what it lifts)."""
    return lim.help if lim.kind == "switch" else f"{lim.help} (default {lim.shown()})"


def add_arguments(p) -> None:
    """One option per limit, in one group of ``--help``."""
    g = p.add_argument_group("limits", "what each scene, task and worker may use (docs: Pipeline → Limits)")
    for lim in LIMITS.values():
        if lim.kind == "switch":
            g.add_argument(lim.option, dest=lim.dest, action="store_true", help=help_text(lim))
            continue
        metavar = {"s": "S", "GB": "GB"}.get(lim.unit, "N")  # a whole number may be given as 2e7 too
        g.add_argument(lim.option, dest=lim.dest, type=float, default=lim.default, metavar=metavar,
                       help=help_text(lim))


def problem(lim: Limit, v) -> str | None:
    """Why ``v`` (in the option's unit) is no value of ``lim``, or None."""
    if lim.kind == "switch":
        return None
    ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    ok = ok and (v > lim.low if lim.low_open else v >= lim.low) and (lim.high is None or v <= lim.high)
    ok = ok and (lim.kind != "int" or v == int(v))
    if ok:
        return None
    unit = {"s": " of seconds", "GB": " of GB"}.get(lim.unit, "")
    bound = f"{'>' if lim.low_open else '≥'} {lim.low:g}" + (f" and ≤ {lim.high:,}" if lim.high is not None else "")
    got = f"{v:g}" if isinstance(v, float) and not isinstance(v, bool) else repr(v)
    return f"{lim.option} must be a {'whole ' if lim.kind == 'int' else ''}number{unit} {bound}, got {got}"


def parse(args) -> dict:
    """``{key: value}`` of every limit from its option (an attribute of ``args`` it lacks: the default),
    in the code's units; ``ValueError`` with the message naming the first option at fault."""
    out = {}
    for lim in LIMITS.values():
        v = getattr(args, lim.dest, lim.default)
        why = problem(lim, v)
        if why:
            raise ValueError(why)
        out[lim.key] = bool(v) if lim.kind == "switch" else lim.convert(v)
    return out


def value(limits: dict | None, key: str):
    """The run's value of a limit from a task's ``limits`` (the default where there is no run's)."""
    return (limits or {}).get(key, LIMITS[key].code_default)


def message(key: str, measured, limit, scene: str) -> str:
    """``scene``: {what} {measured} over the limit of {limit} ({option}) — one line (code's units)."""
    lim = LIMITS[key]
    m, lm = measured / lim.scale, limit / lim.scale
    got = f"more than {lim.shown(m)}" if lim.unit == "s" else lim.shown(m)
    return (f"{scene}: {lim.what}: {got}, over the limit of {lim.shown(lm)} ({lim.option}; raise it to "
            "render this scene)")


def over(key: str, measured, limits: dict | None, scene: str) -> str | None:
    """The message when ``measured`` exceeds the run's limit ``key``, else None."""
    limit = value(limits, key)
    return message(key, measured, limit, scene) if measured > limit else None


def markdown_table() -> str:
    """The docs' table of every limit (``docs/pipeline/limits.md`` holds it; a unit test compares)."""
    rows = ["| option | key | default | unit | scope | what it guards |", "|---|---|---|---|---|---|"]
    for lim in LIMITS.values():
        unit = "switch" if lim.kind == "switch" else UNITS[lim.unit]
        rows.append(f"| `{lim.option}` | `{lim.key}` | {lim.shown()} | {unit} | {lim.scope} | {lim.guards} |")
    return "\n".join(rows) + "\n"


if __name__ == "__main__":  # the docs' table: python -m phong_pipeline.limits
    print(markdown_table(), end="")
