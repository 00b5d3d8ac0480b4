"""The files of a several-method Blender render (no bpy): splitting its EXR, reading them back.

A several-method job (``render_blender``: ``{"blend", "methods": [...], ...}``) renders ONE
multilayer EXR with the AOVs of ``phong_approx.core.passes`` (``beauty_<method>``, ``x_<i>``, …:
Blender allows no dot in an AOV name); :func:`split_comparison_exr`
turns it into (all float32 OpenEXR, lossless, written atomically)::

    out_dir/<method>/beauty.exr     R, G, B   the method's colour (the "beauty.<method>" AOV, or
                                              with one light base_0 + specular_<method>)
    out_dir/<method>/specular.exr   R, G, B   its highlight alone ("specular.<method>")
    out_dir/x.exr                   x.0 … x.<L-1>   xᵢ = n·log2(max(cos γᵢ, 2^-100)), eq. (2)
    out_dir/t.exr                   t.0 … t.<L-1>   tᵢ = cos γᵢ = R·Lᵢ
    out_dir/K.exr                   K.0.R, K.0.G, K.0.B, … K.<L-1>.B   Kᵢ = lightᵢ·(phong·litᵢ)
    out_dir/n.exr                   n         the material's phong_size
    out_dir/objid.exr               ID        the object each pixel shows (phong_approx.blender.object_id)
    out_dir/matid.exr               ID        the id of the material it shows there (the same module's "matid")
    out_dir/geometry.exr            N.X … P.Z the hit's normal and position (Cycles' Normal and Position
                                              passes), turned into nl.exr by the Blender stage

Light i is the i-th light of the pixel's material (all materials have the scene's sub-lights,
``core.lights``; a Phong Approx material of the file keeps its own order). x, t, K and n do not depend on
the methods rendered (they come from the light-terms and exact groups), so any render of the
scene gives them bit for bit. With no supported light (L = 0) x.exr and t.exr hold one channel
``none`` and K.exr ``none.R/G/B``, all 0: no highlight anywhere.
OpenEXR stores channels sorted by name, so :func:`read_channels` returns them by name.
"""

from __future__ import annotations

from pathlib import Path

from ..files import replacing

BEAUTY, SPECULAR, X, T, K, N = "beauty.exr", "specular.exr", "x.exr", "t.exr", "K.exr", "n.exr"
OBJID, OBJID_AOV = "objid.exr", "objid"  # phong_approx.blender.object_id's pass: which object each pixel shows
MATID, MATID_AOV = "matid.exr", "matid"  # and which material (core.breakdown.material_id)
GEOMETRY = "geometry.exr"  # the hit's normal N.X/Y/Z and position P.X/Y/Z (Cycles' passes), read by the stage
NL = "nl.exr"  # min over the sub-lights of |N·L| per pixel (phong_approx.core.grazing), from GEOMETRY
SHARED_FILES = (X, T, K, N)
METHOD_FILES = (BEAUTY, SPECULAR)


def single_threaded_oiio():
    """OpenImageIO, held to one thread. The pipeline's tasks run one process per core, so
    OpenImageIO's and OpenEXR's thread pools only cost CPU there (about ten times the CPU to read a
    many-part EXR), and a comparison's CPU time is then
    its thread's (stages.compare)."""
    import OpenImageIO as oiio

    oiio.attribute("exr_threads", 1)
    oiio.attribute("threads", 1)
    return oiio


def read_multilayer(exr_path: Path) -> tuple[dict, str]:
    """{channel name: (H, W) float32} of a Blender multilayer EXR, and its view layer prefix."""
    import numpy as np

    oiio = single_threaded_oiio()

    inp = oiio.ImageInput.open(str(exr_path))
    if inp is None:
        raise OSError(f"cannot read {exr_path}: {oiio.geterror()}")
    chans: dict = {}
    try:
        sub = 0
        while inp.seek_subimage(sub, 0):
            spec = inp.spec()
            px = np.asarray(inp.read_image(sub, 0, 0, spec.nchannels, "float"), dtype=np.float32)
            px = px.reshape(spec.height, spec.width, spec.nchannels)
            for c, name in enumerate(spec.channelnames):
                chans[name] = px[:, :, c]
            sub += 1
    finally:
        inp.close()
    combined = [n for n in chans if n.endswith(".Combined.R")]
    if len(combined) != 1:
        raise OSError(f"{exr_path}: expected one Combined pass, found {len(combined)} "
                      f"(channels: {sorted(chans)[:12]})")
    return chans, combined[0][: -len("Combined.R")]


# A method's two images, 20 files per 10-method render: RLE in full-width tiles of 32 rows writes
# in about half the CPU time of zip scanlines (most of that is OpenEXR's per-scanline cost, not the
# compression), for files 1.6× larger. Lossless both.
METHOD_CODEC = ("rle", 32)
SHARED_CODEC = ("zip", None)


def write_channels(path, names: list, planes: list, codec=SHARED_CODEC) -> Path:
    """float32 EXR with the given channel names (one (H, W) plane each), atomically; ``codec``:
    (OpenEXR compression, rows per full-width tile or None for scanlines)."""
    import numpy as np

    oiio = single_threaded_oiio()

    path = Path(path)
    img = np.ascontiguousarray(np.stack(planes, axis=-1), dtype=np.float32)
    spec = oiio.ImageSpec(img.shape[1], img.shape[0], img.shape[2], "float")
    spec.channelnames = list(names)
    spec.attribute("compression", codec[0])
    if codec[1]:
        spec.tile_width, spec.tile_height = img.shape[1], min(int(codec[1]), img.shape[0])
    with replacing(path) as tmp:
        o = oiio.ImageOutput.create(str(tmp))
        if o is None or not o.open(str(tmp), spec) or not o.write_image(img) or not o.close():
            raise OSError(f"cannot write {path}: {oiio.geterror()}")
    return path


def split_comparison_exr(exr_path, out_dir, method_ids, n_lights: int) -> None:
    """render.exr of a several-method job → the files of the module doc."""
    import numpy as np
    from phong_approx.core import passes

    exr_path, out_dir = Path(exr_path), Path(out_dir)
    chans, layer = read_multilayer(exr_path)

    def plane(pass_name, chan):
        got = chans.get(f"{layer}{pass_name}.{chan}")
        if got is None:
            raise OSError(f"{exr_path}: no {pass_name!r} pass (channel {layer}{pass_name}.{chan} missing)")
        return got

    derived = passes.beauty_is_derived(n_lights)
    for m in method_ids:
        spec = [plane(passes.specular(m), c) for c in "RGB"]
        if derived:  # the shader's Base + S·K for its one light: the same float32 sum, the same bits
            beauty = [np.add(plane(passes.base(0), c), s, dtype=np.float32) for c, s in zip("RGB", spec, strict=True)]
        else:
            beauty = [plane(passes.beauty(m), c) for c in "RGB"]
        write_channels(out_dir / m / BEAUTY, ["R", "G", "B"], beauty, METHOD_CODEC)
        write_channels(out_dir / m / SPECULAR, ["R", "G", "B"], spec, METHOD_CODEC)
    if n_lights:
        for fname, prefix, aov in ((X, "x", passes.x), (T, "t", passes.t)):
            write_channels(out_dir / fname, [f"{prefix}.{i}" for i in range(n_lights)],
                           [plane(aov(i), "X") for i in range(n_lights)])
        write_channels(out_dir / K, [f"K.{i}.{c}" for i in range(n_lights) for c in "RGB"],
                       [plane(passes.k(i), c) for i in range(n_lights) for c in "RGB"])
    else:
        zero = np.zeros_like(chans[f"{layer}Combined.R"])
        write_channels(out_dir / X, ["none"], [zero])
        write_channels(out_dir / T, ["none"], [zero])
        write_channels(out_dir / K, ["none.R", "none.G", "none.B"], [zero] * 3)
    write_channels(out_dir / N, [passes.N], [plane(passes.N, "X")])
    ids = chans.get(f"{layer}{OBJID_AOV}.X")  # the coverage pass (phong_approx.blender.object_id), when rendered
    if ids is not None:
        write_channels(out_dir / OBJID, ["ID"], [ids])
    mats = chans.get(f"{layer}{MATID_AOV}.X")
    if mats is not None:
        write_channels(out_dir / MATID, ["ID"], [mats])
    geo = [chans.get(f"{layer}{p}.{c}") for p in ("Normal", "Position") for c in "XYZ"]
    if all(g is not None for g in geo):  # Cycles' own passes: the stage turns them into NL (core.grazing)
        write_channels(out_dir / GEOMETRY, [f"{p}.{c}" for p in "NP" for c in "XYZ"], geo)


def combine_batches(out_dir, method_ids, ranges) -> None:
    """The files of one render from those of batches of its sub-lights (``workers.blender.render_batches``:
    ``out_dir/batch<k>/render.exr`` rendered sub-lights ``ranges[k]`` = [a, b)): each split, then
    beauty and specular summed over the batches (float32, in batch order), x, t and K renumbered
    to the scene's sub-lights, n, objid, matid and geometry from the first batch (the same in all)."""
    import os
    import shutil

    import numpy as np

    out_dir = Path(out_dir)
    dirs = [out_dir / f"batch{k}" for k in range(len(ranges))]
    for d, (a, b) in zip(dirs, ranges, strict=True):
        split_comparison_exr(d / "render.exr", d, method_ids, b - a)
    for m in method_ids:
        for fname in (BEAUTY, SPECULAR):
            planes = None
            for d in dirs:
                ch = read_channels(d / m / fname)
                got = [ch[c] for c in "RGB"]
                planes = got if planes is None else [np.add(p, g, dtype=np.float32) for p, g in zip(planes, got, strict=True)]
            write_channels(out_dir / m / fname, ["R", "G", "B"], planes, METHOD_CODEC)
    for fname, prefix, chans in ((X, "x", ("",)), (T, "t", ("",)), (K, "K", (".R", ".G", ".B"))):
        names, planes = [], []
        for d, (a, b) in zip(dirs, ranges, strict=True):
            ch = read_channels(d / fname)
            for i in range(b - a):
                for c in chans:
                    names.append(f"{prefix}.{a + i}{c}")
                    planes.append(ch[f"{prefix}.{i}{c}"])
        write_channels(out_dir / fname, names, planes)
    for fname in (N, OBJID, MATID, GEOMETRY):
        if (dirs[0] / fname).is_file():
            os.replace(dirs[0] / fname, out_dir / fname)
    for d in dirs:
        shutil.rmtree(d, ignore_errors=True)


def read_channels(path) -> dict:
    """{channel name: (H, W) float32} of an EXR (any channel order); OSError naming the file."""
    import numpy as np

    oiio = single_threaded_oiio()

    buf = oiio.ImageBuf(str(path))
    px = None if buf.has_error else buf.get_pixels(oiio.FLOAT)
    if px is None or buf.has_error:
        raise OSError(f"cannot read image {path}: {buf.geterror()}")
    px = np.asarray(px, dtype=np.float32)
    if px.ndim == 2:
        px = px[:, :, None]
    return {name: px[:, :, c] for c, name in enumerate(buf.spec().channelnames)}


def read_light_aovs(shared_dir) -> dict:
    """x.exr, t.exr, K.exr, n.exr of a comparison render as ``{"x": (L, H, W), "t": (L, H, W),
    "K": (L, H, W, 3), "n": (H, W)}`` (float32; L = 0 when the scene has no supported light)."""
    import numpy as np

    shared_dir = Path(shared_dir)
    xs, ts, ks, ns = (read_channels(shared_dir / f) for f in (X, T, K, N))
    n = ns.get("n")
    if n is None:
        raise OSError(f"{shared_dir / N}: no channel 'n' (channels: {sorted(ns)})")
    idx = sorted(int(name[2:]) for name in xs if name.startswith("x.") and name[2:].isdigit())
    if idx != list(range(len(idx))):
        raise OSError(f"{shared_dir / X}: lights are not numbered 0…L-1 (channels: {sorted(xs)})")
    try:
        x = np.stack([xs[f"x.{i}"] for i in idx]) if idx else np.zeros((0, *n.shape), np.float32)
        t = np.stack([ts[f"t.{i}"] for i in idx]) if idx else np.zeros((0, *n.shape), np.float32)
        k = (np.stack([np.stack([ks[f"K.{i}.{c}"] for c in "RGB"], axis=-1) for i in idx]) if idx
             else np.zeros((0, *n.shape, 3), np.float32))
    except KeyError as e:
        raise OSError(f"{shared_dir}: x.exr, t.exr and K.exr do not match (missing {e.args[0]})") from None
    return {"x": x, "t": t, "K": k, "n": n}
