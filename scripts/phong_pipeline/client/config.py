"""`phong-approx run`'s options: parsed and validated once into a frozen :class:`RunConfig`.

Nothing after :func:`from_args` reads ``args``. Every check that needs no renderer happens here, so a
typo costs no render: unknown scene or method, a bad size or number, an ``--out`` or ``--cache``
that cannot be created or written (each a UsageError: exit 2, naming the option and the value at
fault). A ``--blend`` file that is missing, empty or not a .blend costs only itself: it is kept in
:attr:`RunConfig.bad_blends` with its message and becomes that file's error in the results; only
when no input at all is usable is it a UsageError.
"""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from phong_approx.core import lights
from phong_approx.core.scene_desc import MAX_SIDE

from .. import limits as limits_mod
from ..cli import CommaList, UsageError
from . import gates, transport

DEFAULT_RESOLUTION = "320"
MEMORY_BUDGET_OPTION = "--memory-budget"
NO_BOUNDS_OPTION = "--no-bounds"
DEFAULT_BUDGET_SHARE = 0.75  # of MemAvailable when the run starts: the machine is shared
MIN_BUDGET = 64 << 20  # below this nothing at all would run
SIZE_UNITS = {"": 2**30, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}  # --memory-budget: a bare number is GB
SCHEDULER_ENV = "PHONG_APPROX_SCHEDULER"
BLEND_MAGIC = (b"BLENDER", b"\x28\xb5\x2f\xfd", b"\x1f\x8b")  # plain, zstd, gzip (.blend compression)


def add_arguments(p):
    p.add_argument("--scenes", action=CommaList, metavar="NAME",
                   help="built-in scenes by name (spaces or commas), or 'all' "
                        "(default: all, or none when --blend is given)")
    p.add_argument("--methods", action=CommaList, metavar="ID", default=["all"],
                   help="method ids (spaces or commas), or 'all' (default); "
                        "'exact' is always included for the baseline")
    p.add_argument("--blend", nargs="+", metavar="FILE", default=[], action="extend",
                   help="your own .blend files, rendered like the built-in scenes")
    p.add_argument("--out", default="out", metavar="DIR", help="output folder (default: out)")
    p.add_argument("--resolution", default=DEFAULT_RESOLUTION, metavar="WxH",
                   help=f"render size WxH, or W alone to keep each scene's frame shape (default {DEFAULT_RESOLUTION})")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="N",
                   help="worker processes of the embedded Dask cluster (default: number of cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=os.environ.get(SCHEDULER_ENV),
                   help=f"run on this Dask cluster, e.g. tcp://host:8786 (default: ${SCHEDULER_ENV}, "
                        "else an embedded cluster of --jobs workers)")
    gates.add_arguments(p)
    p.add_argument("--json", action="store_true",
                   help="print the verdicts and the ranking as JSON on stdout (the summary goes to stderr)")
    p.add_argument("--tls-ca-file", metavar="FILE", help="with a tls:// --scheduler: the CA certificate to trust "
                   "(default: Dask's config, distributed.comm.tls.ca-file)")
    p.add_argument("--tls-cert", metavar="FILE", help="with a tls:// --scheduler: this client's certificate")
    p.add_argument("--tls-key", metavar="FILE", help="with a tls:// --scheduler: this client's private key")
    p.add_argument(MEMORY_BUDGET_OPTION, metavar="SIZE", default=None,
                   help="memory the run's POV-Ray processes and Blender (bpy hosts) may hold at once, e.g. 12G or "
                        f"800M (a bare number is GB; default {int(DEFAULT_BUDGET_SHARE * 100)} %% of the memory "
                        "available when the run starts; none on a --scheduler cluster): a process waits for room, a scene "
                        "that alone needs more fails")
    p.add_argument(NO_BOUNDS_OPTION, action="store_true",
                   help="the old scheduling, for comparing: up to 12 POV-Ray processes per worker started in "
                        "waves, no memory budget (default: at most --jobs POV-Ray processes and --jobs Blender "
                        "requests at once, within --memory-budget)")
    p.add_argument(transport.OPTION, action="store_true",
                   help="allow a plain tcp:// --scheduler on another machine (refused otherwise: anyone who "
                        "can reach it can run code, and the files cross the network unencrypted)")
    p.add_argument("--dashboard", action="store_true",
                   help="the embedded cluster's Dask dashboard, on 127.0.0.1 (default: none)")
    p.add_argument("--timeline", action="store_true",
                   help="write OUT/timeline.json: each task's stage, worker and compute span, and each stage's "
                        "busy time (Dask's task stream of the run)")
    p.add_argument("--quiet", action="store_true", help="no progress display; summary and errors only")
    p.add_argument("--verbose", action="store_true", help="show Dask's own log messages")
    p.add_argument("--blender", metavar="PATH", help="a Blender 4.2+ binary (run with -b) instead of the bpy module")
    p.add_argument("--antialias", action="store_true",
                   help="anti-aliased renders, for viewing (the registered comparison samples pixel centres)")
    p.add_argument("--cache", metavar="DIR", help="cache folder (default: DIR/cache under --out)")
    p.add_argument("--no-report", action="store_true", help="skip the HTML report")
    p.add_argument("--flip", default="hdr,ldr", metavar="PASSES",
                   help="FLIP on the beauty pass: hdr,ldr (default), ldr or off (docs: Benchmarks, for its cost)")
    p.add_argument("--no-auto-camera", action="store_true",
                   help="a file without a camera is a failed scene (default: framed automatically)")
    p.add_argument("--scene", metavar="NAME",
                   help="the scene of each --blend file to compare (default: the file's active scene)")
    p.add_argument("--povray-scale", choices=("image", "bound"), default="image",
                   help="where POV-Ray's 16-bit scale comes from: image (default: a second render at the "
                        "image's own maximum, bracketed exposures where it is bright) or bound (one render at "
                        "the lights' worst case, coarser steps)")
    p.add_argument("--no-light-batches", action="store_true",
                   help="fail a scene whose sub-lights Cycles' shader stack cannot hold in one render (default: "
                        "render them in batches and sum, a render per batch)")
    p.add_argument("--area-grid", type=int, default=lights.DEFAULT_AREA_GRID, metavar="K",
                   help=f"an area light is K×K point sub-lights in both renderers (1 to {lights.MAX_AREA_GRID}, "
                        f"default {lights.DEFAULT_AREA_GRID})")
    limits_mod.add_arguments(p)  # every limit, from its table (phong_pipeline.limits)


@dataclass(frozen=True)
class RunConfig:
    scenes: tuple[str, ...]
    blends: tuple[Path, ...]
    methods: tuple[str, ...]
    out: Path
    cache: Path
    width: int
    height: int | None
    jobs: int
    scheduler: str | None
    antialias: bool
    timeout: float
    blender: str | None
    gates: dict  # gates.cli_thresholds: record key → --fail-* threshold or None
    quiet: bool
    verbose: bool
    report: bool
    auto_camera: bool = True
    flip: str = "hdr,ldr"
    gate_file: dict | None = None  # gates.load of --thresholds
    json: bool = False
    # the limits (phong_pipeline.limits): the task-scope ones sent with each task, the others one field each
    budget: dict = field(default_factory=lambda: limits_mod.defaults(limits_mod.TASK))
    scene_name: str | None = None  # --scene: the scene of each --blend file to compare (default: its active one)
    area_grid: int = lights.DEFAULT_AREA_GRID  # --area-grid: sub-lights per side of an area light (core.lights)
    dashboard: bool = False
    timeline: bool = False  # --timeline: OUT/timeline.json (client.executor.timeline)
    memory_bytes: int = limits_mod.LIMITS["memory_bytes"].code_default
    allow_unconfined: bool = False
    max_pixels: int = limits_mod.LIMITS["max_pixels"].code_default
    max_blend_bytes: int = limits_mod.LIMITS["max_blend_bytes"].code_default  # reading a --blend (client.side_files)
    allow_external_paths: bool = False
    insecure_transport: bool = False  # --insecure-transport: a plain tcp:// scheduler off this machine
    tls_ca_file: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None
    bad_blends: tuple = ()  # (path, message) of each --blend file that cannot be read as a .blend
    povray_scale: str = "image"  # --povray-scale: POV-Ray's scale from the image or the lights' bound
    light_batches: bool = True  # --no-light-batches turns off rendering the lights in batches
    memory_budget: int | None = None  # --memory-budget in bytes (stages.bounds); None: no budget (--no-bounds)
    bounds: bool = True  # --no-bounds: the old scheduling (waves, 12 POV-Rays per worker, no budget)

    def thresholds(self) -> dict:
        """The gates as results.json's settings record them."""
        out = {f"fail_{m.gate}": self.gates.get(k) for k, m in gates.METRICS.items()}
        return {**out, "file": self.gate_file["file"] if self.gate_file else None, "file_limits": self.gate_file}


def parse_resolution(text: str) -> tuple[int, int | None]:
    """``WxH`` → (W, H); ``W`` → (W, None): the height then follows each scene's frame shape."""
    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX×]\s*(\d+)\s*)?", text or "")
    ok = m and 1 <= int(m.group(1)) <= MAX_SIDE and (m.group(2) is None or 1 <= int(m.group(2)) <= MAX_SIDE)
    if not ok:
        raise UsageError(f"--resolution must be WxH (or W) with sizes 1..{MAX_SIDE}, e.g. 320x240; got {text!r}")
    return int(m.group(1)), (int(m.group(2)) if m.group(2) else None)


def select_scenes(requested, known, have_blends: bool) -> list[str]:
    if requested is None:
        return [] if have_blends else list(known)
    if any(r == "all" for r in requested):
        return list(known)
    unknown = [r for r in requested if r not in known]
    if unknown:
        raise UsageError(f"unknown scene {', '.join(repr(u) for u in unknown)} for --scenes; "
                         f"known: {', '.join(known)} (or 'all')")
    return list(dict.fromkeys(requested))


def select_methods(requested, known) -> list[str]:
    if not requested or any(r == "all" for r in requested):
        chosen = list(known)
    else:
        unknown = [r for r in requested if r not in known]
        if unknown:
            raise UsageError(f"unknown method {', '.join(repr(u) for u in unknown)} for --methods; "
                             f"known: {', '.join(known)} (or 'all')")
        chosen = list(dict.fromkeys(requested))
    if "exact" not in chosen:
        chosen.insert(0, "exact")  # the baseline needs it
    return chosen


def check_blend(path_text: str) -> Path:
    """The file's absolute path, or a UsageError naming it: missing or unreadable, empty, a folder,
    or without a Blender header."""
    p = Path(path_text)
    if p.is_dir():
        raise UsageError(f"{path_text!r} (--blend) is a folder, not a .blend file")
    try:
        with open(p, "rb") as f:
            head = f.read(8)
    except OSError as e:
        raise UsageError(f"cannot read .blend file {path_text!r} (--blend): {e.strerror or e}") from None
    if not head:
        raise UsageError(f"{path_text!r} (--blend) is an empty file, not a .blend file")
    if not head.startswith(BLEND_MAGIC):
        raise UsageError(f"{path_text!r} (--blend) is not a .blend file (no Blender header)")
    return p.resolve()


def check_blends(paths) -> tuple[list[Path], list[tuple[Path, str]]]:
    """The usable .blend files, and (path, message) of each one that is not (:func:`check_blend`)."""
    good, bad = [], []
    for b in paths:
        try:
            good.append(check_blend(b))
        except UsageError as e:
            bad.append((Path(b).absolute(), str(e)))
    return good, bad


def check_folder(path: Path, option: str) -> Path:
    """Create ``path`` and prove it writable (a file made and removed), or a UsageError naming it."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-test-"):
            pass
    except OSError as e:
        raise UsageError(f"{option} {str(path)!r} cannot be created or written: {e.strerror or e}") from None
    return path


def parse_size(text: str, option: str) -> int:
    """``12G``, ``800M``, ``1.5g``, ``512MB``, ``2GiB`` or a bare number of GB → bytes; a UsageError naming
    ``option`` otherwise."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([kmgt]?)(?:i?b)?\s*", str(text or ""), re.I)
    if not m:
        raise UsageError(f"{option} must be a size such as 12G or 800M (a bare number is GB), got {text!r}")
    return int(float(m.group(1)) * SIZE_UNITS[m.group(2).lower()])


def mem_available() -> int | None:
    """This machine's MemAvailable (``/proc/meminfo``), bytes; None where it cannot be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def parse_memory_budget(args) -> int | None:
    """``--memory-budget`` in bytes (at least :data:`MIN_BUDGET`), else :data:`DEFAULT_BUDGET_SHARE` of the
    memory available now; None with ``--no-bounds``, on a ``--scheduler`` cluster without the option (its
    workers' memory is not this machine's) or where the machine's memory cannot be read."""
    text = getattr(args, "memory_budget", None)
    if getattr(args, "no_bounds", False):
        if text is not None:
            raise UsageError(f"{MEMORY_BUDGET_OPTION} and {NO_BOUNDS_OPTION} go against each other: give one")
        return None
    if text is None:
        if (getattr(args, "scheduler", None) or "").strip():  # the workers' machines are not this one
            return None
        avail = mem_available()
        return max(MIN_BUDGET, int(DEFAULT_BUDGET_SHARE * avail)) if avail else None
    n = parse_size(text, MEMORY_BUDGET_OPTION)
    if n < MIN_BUDGET:
        raise UsageError(f"{MEMORY_BUDGET_OPTION} must be at least {MIN_BUDGET >> 20}M, got {text!r}")
    return n


def from_args(args) -> RunConfig:
    """Validate the arguments (module doc); folders are created and checked last."""
    from phong_approx.core import models

    from ..workers import scenes as scenes_mod

    width, height = parse_resolution(args.resolution)
    try:
        limits = limits_mod.parse(args)  # every limit, checked, in the code's units
    except ValueError as e:
        raise UsageError(str(e)) from None
    max_pixels = limits["max_pixels"]
    if height and width * height > max_pixels:
        raise UsageError(f"--resolution {width}x{height} is {width * height:,} pixels, beyond the limit of "
                         f"{max_pixels:,} ({limits_mod.option('max_pixels')} raises it)")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be ≥ 1, got {args.jobs}")
    thresholds = gates.cli_thresholds(args)
    blends, bad_blends = check_blends(args.blend)
    names = select_scenes(args.scenes, list(scenes_mod.SCENES), bool(args.blend))
    methods = select_methods(args.methods, list(models.METHODS))
    gate_file = gates.load(args.thresholds, list(models.METHODS)) if args.thresholds else None
    if not names and not blends:
        if bad_blends:  # every input given is unusable: nothing would run
            raise UsageError("no usable input: " + "; ".join(m for _p, m in bad_blends))
        raise UsageError("nothing to render: give --scenes and/or --blend")
    if args.blender and not (Path(args.blender).is_file() and os.access(args.blender, os.X_OK)):
        raise UsageError(f"--blender {args.blender!r} is not an executable file")
    scheduler = (args.scheduler or "").strip() or None
    area_grid = int(args.area_grid)
    if not 1 <= area_grid <= lights.MAX_AREA_GRID:
        raise UsageError(f"--area-grid must be 1 to {lights.MAX_AREA_GRID}, got {area_grid}")
    if args.scene is not None and not args.blend:
        raise UsageError("--scene picks a scene of the --blend files: give --blend")
    insecure = bool(getattr(args, "insecure_transport", False))
    why = transport.refusal(scheduler, insecure) if scheduler else None
    if why:
        raise UsageError(why)
    tls = {k: getattr(args, k, None) for k in ("tls_ca_file", "tls_cert", "tls_key")}
    for k, v in tls.items():
        if v and not scheduler:
            raise UsageError(f"--{k.replace('_', '-')} needs a tls:// --scheduler (the embedded cluster makes its own)")
        if v and not os.access(v, os.R_OK):
            raise UsageError(f"--{k.replace('_', '-')} {v!r} is not a readable file")
    if any(tls.values()) and not scheduler.lower().startswith("tls://"):
        raise UsageError(f"--tls-ca-file/--tls-cert/--tls-key need a tls:// --scheduler address, got {scheduler!r}")
    if scheduler and scheduler.lower().startswith("tls://") and bool(tls["tls_cert"]) != bool(tls["tls_key"]):
        raise UsageError("--tls-cert and --tls-key go together")
    from ..compare import flip as flip_eval

    try:
        flip = ",".join(flip_eval.parse_choice(args.flip)) or "off"
    except ValueError as e:
        raise UsageError(str(e)) from None
    memory_budget = parse_memory_budget(args)
    out = check_folder(Path(args.out), "--out")
    cache = check_folder(Path(args.cache) if args.cache else out / "cache", "--cache")
    return RunConfig(tuple(names), tuple(blends), tuple(methods), out, cache, width, height, args.jobs, scheduler,
                     bool(args.antialias), limits["timeout"], args.blender, thresholds, bool(args.quiet),
                     bool(args.verbose), not args.no_report, not args.no_auto_camera, flip, gate_file, bool(args.json),
                     {lim.key: limits[lim.key] for lim in limits_mod.of_scope(limits_mod.TASK)}, args.scene, area_grid,
                     dashboard=bool(getattr(args, "dashboard", False)), timeline=bool(getattr(args, "timeline", False)),
                     memory_bytes=limits["memory_bytes"],
                     allow_unconfined=limits["allow_unconfined"], max_pixels=max_pixels,
                     max_blend_bytes=limits["max_blend_bytes"], insecure_transport=insecure,
                     allow_external_paths=limits["allow_external_paths"],
                     povray_scale=getattr(args, "povray_scale", "image"),
                     light_batches=not getattr(args, "no_light_batches", False), **tls,
                     memory_budget=memory_budget, bounds=not getattr(args, "no_bounds", False),
                     bad_blends=tuple(bad_blends))
