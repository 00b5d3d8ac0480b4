"""`phong-approx run`'s options: parsed and validated once into a frozen :class:`RunConfig`.

Nothing after :func:`from_args` reads ``args``. Every check that needs no renderer happens here, so a
typo costs no render: unknown scene or method, a bad size or number, an ``--out`` or ``--cache``
that cannot be created or written (each a UsageError: exit 2, naming the option and the value at
fault). A ``--blend`` file that is missing, empty or not a .blend costs only itself: it is kept in
:attr:`RunConfig.bad_blends` with its message and becomes that file's error in the results; only
when no input at all is usable is it a UsageError.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from phong_approx.core import lights
from phong_approx.core.scene_desc import MAX_PIXELS, MAX_SIDE

from ..cli import CommaList, UsageError
from ..stages import limits as limits_mod
from . import gates, side_files, transport

DEFAULT_RESOLUTION = "320"
DEFAULT_TIMEOUT = 600.0
DEFAULT_MEMORY_GB = 8.0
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
    p.add_argument("--memory-limit", type=float, default=DEFAULT_MEMORY_GB, metavar="GB",
                   help=f"address space of each POV-Ray render and of each worker's Blender (default "
                        f"{DEFAULT_MEMORY_GB:g})")
    p.add_argument("--max-pixels", type=int, default=MAX_PIXELS, metavar="N",
                   help=f"refuse a frame of more than N pixels (default {MAX_PIXELS:,}; each side is at most "
                        f"{MAX_SIDE} whatever N)")
    p.add_argument(side_files.OPTION, type=float, default=side_files.DEFAULT_LIMIT_GB, metavar="GB",
                   dest="max_blend_size",
                   help=f"refuse a compressed --blend file that decompresses to more than GB GiB (default "
                        f"{side_files.DEFAULT_LIMIT_GB})")
    p.add_argument("--allow-external-paths", action="store_true",
                   help="let a .blend's images, fonts and libraries outside its folder be read (default: each is "
                        "a warning and is not read)")
    p.add_argument("--allow-unconfined", action="store_true",
                   help="run POV-Ray and the bpy host without bubblewrap's sandbox where it is missing (a "
                        "warning; the run is marked unconfined)")
    p.add_argument(transport.OPTION, action="store_true",
                   help="allow a plain tcp:// --scheduler on another machine (refused otherwise: anyone who "
                        "can reach it can run code, and the files cross the network unencrypted)")
    p.add_argument("--dashboard", action="store_true",
                   help="the embedded cluster's Dask dashboard, on 127.0.0.1 (default: none)")
    p.add_argument("--quiet", action="store_true", help="no progress display; summary and errors only")
    p.add_argument("--verbose", action="store_true", help="show Dask's own log messages")
    p.add_argument("--blender", metavar="PATH", help="a Blender 4.2+ binary (run with -b) instead of the bpy module")
    p.add_argument("--antialias", action="store_true",
                   help="anti-aliased renders, for viewing (the registered comparison samples pixel centres)")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, metavar="S",
                   help=f"time limit of one POV-Ray render, and of one Blender render, in seconds "
                        f"(default {DEFAULT_TIMEOUT:g})")
    p.add_argument("--cache", metavar="DIR", help="cache folder (default: DIR/cache under --out)")
    p.add_argument("--no-report", action="store_true", help="skip the HTML report")
    p.add_argument("--flip", default="hdr,ldr", metavar="PASSES",
                   help="FLIP on the beauty pass: hdr,ldr (default), ldr or off (docs: Benchmarks, for its cost)")
    p.add_argument("--no-auto-camera", action="store_true",
                   help="a file without a camera is a failed scene (default: framed automatically)")
    for lim in limits_mod.LIMITS.values():  # the scene budget (limits.py): one option per limit
        p.add_argument(lim.option, dest=f"limit_{lim.key}", type=float, default=lim.default,
                       metavar="N" if lim.integer else "S" if lim.unit == "s" else "X", help=lim.help)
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
    limits: dict  # gates.cli_limits: record key → --fail-* limit or None
    quiet: bool
    verbose: bool
    report: bool
    auto_camera: bool = True
    flip: str = "hdr,ldr"
    gate_file: dict | None = None  # gates.load of --thresholds
    json: bool = False
    budget: dict = field(default_factory=limits_mod.default_limits)  # the scene budget: stages.limits {key: value}
    scene_name: str | None = None  # --scene: the scene of each --blend file to compare (default: its active one)
    area_grid: int = lights.DEFAULT_AREA_GRID  # --area-grid: sub-lights per side of an area light (core.lights)
    dashboard: bool = False
    memory_bytes: int = int(DEFAULT_MEMORY_GB * 2**30)
    allow_unconfined: bool = False
    max_pixels: int = MAX_PIXELS
    max_blend_bytes: int = side_files.DEFAULT_LIMIT  # --max-blend-size, in bytes (client.side_files)
    allow_external_paths: bool = False
    insecure_transport: bool = False  # --insecure-transport: a plain tcp:// scheduler off this machine
    tls_ca_file: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None
    bad_blends: tuple = ()  # (path, message) of each --blend file that cannot be read as a .blend
    povray_scale: str = "image"  # --povray-scale: POV-Ray's scale from the image or the lights' bound
    light_batches: bool = True  # --no-light-batches turns off rendering the lights in batches

    def thresholds(self) -> dict:
        """The gates as results.json's settings record them."""
        out = {f"fail_{m.option}": self.limits.get(k) for k, m in gates.METRICS.items()}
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


def parse_budget(args) -> dict:
    """Every limit of :data:`stages.limits.LIMITS` from its option: a finite number > 0 (integers whole)."""
    out = {}
    for key, lim in limits_mod.LIMITS.items():
        v = getattr(args, f"limit_{key}", lim.default)
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0) or (lim.integer and v != int(v)):
            raise UsageError(f"{lim.option} must be a {'whole ' if lim.integer else ''}number > 0, got {v!r}")
        out[key] = int(v) if lim.integer else float(v)
    return out


def from_args(args) -> RunConfig:
    """Validate the arguments (module doc); folders are created and checked last."""
    from phong_approx.core import models

    from ..workers import scenes as scenes_mod

    width, height = parse_resolution(args.resolution)
    memory = getattr(args, "memory_limit", DEFAULT_MEMORY_GB)
    if not (math.isfinite(memory) and 0.25 <= memory <= 1 << 20):
        raise UsageError(f"--memory-limit must be a number of GB ≥ 0.25, got {memory:g}")
    max_pixels = getattr(args, "max_pixels", MAX_PIXELS)
    if not 1 <= max_pixels <= MAX_SIDE * MAX_SIDE:
        raise UsageError(f"--max-pixels must be 1..{MAX_SIDE * MAX_SIDE}, got {max_pixels}")
    if height and width * height > max_pixels:
        raise UsageError(f"--resolution {width}x{height} is {width * height:,} pixels, beyond the limit of "
                         f"{max_pixels:,} (--max-pixels raises it)")
    max_blend = getattr(args, "max_blend_size", side_files.DEFAULT_LIMIT_GB)
    if not (math.isfinite(max_blend) and max_blend > 0):
        raise UsageError(f"{side_files.OPTION} must be a number of GB > 0, got {max_blend:g}")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be ≥ 1, got {args.jobs}")
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise UsageError(f"--timeout must be a number of seconds > 0, got {args.timeout:g}")
    limits = gates.cli_limits(args)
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
    budget = parse_budget(args)
    out = check_folder(Path(args.out), "--out")
    cache = check_folder(Path(args.cache) if args.cache else out / "cache", "--cache")
    return RunConfig(tuple(names), tuple(blends), tuple(methods), out, cache, width, height, args.jobs, scheduler,
                     bool(args.antialias), float(args.timeout), args.blender, limits, bool(args.quiet),
                     bool(args.verbose), not args.no_report, not args.no_auto_camera, flip, gate_file, bool(args.json),
                     budget, args.scene, area_grid, dashboard=bool(getattr(args, "dashboard", False)), memory_bytes=int(memory * 2**30),
                     allow_unconfined=bool(getattr(args, "allow_unconfined", False)), max_pixels=max_pixels,
                     max_blend_bytes=int(max_blend * 2**30), insecure_transport=insecure,
                     allow_external_paths=bool(getattr(args, "allow_external_paths", False)),
                     povray_scale=getattr(args, "povray_scale", "image"),
                     light_batches=not getattr(args, "no_light_batches", False), **tls,
                     bad_blends=tuple(bad_blends))
