"""A budget for every scene: the limits of `phong-approx run`, their options and their messages.

One table, :data:`LIMITS`: each limit has its option, a default that fits a 2-core, 24 GB machine
running ``--jobs 2``, and what it measures. :mod:`.config` turns the table into options (checked
once, into ``RunConfig.budget``: ``{key: value}``); the stages get that dict as plain data and
call :func:`message` when a scene is over a limit, so every such failure names the limit, the
measured size and the option, and costs that scene alone (a failed task; the batch goes on).
Adding a limit is one row here and the check where it is measured.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Limit:
    key: str  # RunConfig.budget key, and the stages' argument
    option: str
    default: float
    what: str  # what is measured, as the message names it
    unit: str = ""  # "s": seconds
    integer: bool = False
    help: str = ""


LIMITS = {lim.key: lim for lim in (
    # POV-Ray holds ~150 bytes per triangle of a mesh2 with normals, Cycles about as much: 20 M
    # triangles is ~3 GB per renderer and worker, and minutes of render on 2 cores
    Limit("max_triangles", "--max-triangles", 20_000_000, "triangles after instancing", integer=True,
          help="a scene with more triangles after instancing fails alone (default 20000000)"),
    # opening and gathering a file: the 100,000-instance test file takes ~5 s here
    Limit("read_timeout", "--read-timeout", 300.0, "Blender's reading of the file (open, evaluate, gather)", "s",
          help="time limit of Blender opening and reading one file, in seconds (default 300): a file that "
               "makes Blender hang fails alone"),
)}


def default_limits() -> dict:
    return {k: lim.default for k, lim in LIMITS.items()}


def value(limits: dict | None, key: str) -> float:
    """The run's value of a limit (its default when the run gave none)."""
    return (limits or {}).get(key, LIMITS[key].default)


def _amount(lim: Limit, v: float) -> str:
    if lim.unit == "s":
        return f"{v:g} s"
    return f"{int(v):,}" if lim.integer else f"{v:g}"


def message(key: str, measured: float, limit: float, scene: str) -> str:
    """``scene``: {what} {measured} over the limit of {limit} ({option}) — one line."""
    lim = LIMITS[key]
    got = f"{_amount(lim, measured)}" if lim.unit != "s" else f"more than {_amount(lim, measured)}"
    return (f"{scene}: {lim.what}: {got}, over the limit of {_amount(lim, limit)} ({lim.option}; raise it to "
            "render this scene)")


def over(key: str, measured: float, limits: dict | None, scene: str) -> str | None:
    """The message when ``measured`` exceeds the run's limit ``key``, else None."""
    limit = value(limits, key)
    return message(key, measured, limit, scene) if measured > limit else None
