"""The built-in scene suite, built by script with bpy and cached as .blend files.

* :data:`SCENES`: ordered dict name → :class:`Scene` (``.name``, ``.description``, ``.build`` — a
  function that fills the current, empty bpy file — and ``.version``).
* :func:`scene_key` ``(name)`` → hex digest of what the .blend depends on: the builder's source, the
  shared helpers' sources, its version, the Blender helper's material/node code and Blender's version.
* :func:`ensure_scene_blend` ``(name, cache_dir)`` → ``cache_dir/<name>-<key>.blend``, built only when
  no file with the current key exists (older keys of the same scene are removed). It builds in this
  process' bpy (``read_factory_settings(use_empty=True)`` first: the current bpy file is replaced).
* :func:`build_scene` ``(name)``: build it in the current bpy, without saving.
* The ``scenes`` command: ``phong-approx scenes [--json]``, one line per scene (no bpy needed).

Every material is a Phong Approx material made with ``phong_approx.blender.materials.build_material``
(method ``exact``; the render stage switches methods). Values are chosen so that every pass stays
below 1 (no rescaling of POV-Ray's 16-bit output needed): light intensities sum to ≤ 1 per scene
and ambient + diffuse·pigment + phong ≤ 1 for each material. ``backlit`` puts the light behind the
objects: the rims where R·L > 0 but N·L ≤ 0 check that the node groups follow POV-Ray's rule of
dropping a light behind the surface, highlight included (see povray/README.md).
"""

from __future__ import annotations

import hashlib
import inspect
import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

DEFAULT_RESOLUTION = (640, 360)  # 16:9; runs pick their own width and keep the shape


@dataclass(frozen=True)
class Scene:
    name: str
    description: str
    build: Callable[[], None]
    version: int = 1


# --- helpers shared by the builders (their source is part of every scene's key) ---------------

def _reset(resolution=DEFAULT_RESOLUTION):
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    world = bpy.data.worlds.new("Black")
    world.color = (0.0, 0.0, 0.0)
    scene.world = world
    return scene


def _link(obj):
    import bpy

    bpy.context.scene.collection.objects.link(obj)
    return obj


def _camera(location, target, lens=50.0, sensor_fit="AUTO", shift=(0.0, 0.0), ortho_scale=None):
    import bpy
    from mathutils import Vector

    cam = bpy.data.cameras.new("Camera")
    cam.lens = lens
    cam.sensor_fit = sensor_fit
    cam.shift_x, cam.shift_y = shift
    cam.clip_start, cam.clip_end = 0.01, 1000.0
    if ortho_scale is not None:
        cam.type = "ORTHO"
        cam.ortho_scale = ortho_scale
    obj = _link(bpy.data.objects.new("Camera", cam))
    obj.location = location
    obj.rotation_mode = "QUATERNION"
    obj.rotation_quaternion = (Vector(target) - Vector(location)).to_track_quat("-Z", "Y")
    bpy.context.scene.camera = obj
    return obj


def _light(name, kind, energy, color=(1.0, 1.0, 1.0), location=(0, 0, 0), target=None):
    import bpy
    from mathutils import Vector

    light = bpy.data.lights.new(name, kind)
    light.energy = energy
    light.color = color
    obj = _link(bpy.data.objects.new(name, light))
    obj.location = location
    if target is not None:  # a sun shines along its local −Z
        obj.rotation_mode = "QUATERNION"
        obj.rotation_quaternion = (Vector(target) - Vector(location)).to_track_quat("-Z", "Y")
    return obj


def _mesh_object(name, make, location=(0, 0, 0), rotation=(0, 0, 0), scale=(1, 1, 1), smooth=True):
    """A mesh object from a bmesh builder ``make(bm)``; a builder used before in this scene (one
    sphere five times) gives a copy of that mesh: bmesh's 96×48 UV sphere takes 0.1 s here, and
    two of its builds are no more alike than a copy (the same vertices, their faces' loops in
    another order: bmesh's own)."""
    import bmesh
    import bpy

    done = bpy.data.meshes.get(getattr(make, "mesh_name", ""))
    if done is not None:
        me = done.copy()
        me.name = name
        me.materials.clear()  # the copy's own follow (_material)
    else:
        me = bpy.data.meshes.new(name)
        bm = bmesh.new()
        make(bm)
        bm.to_mesh(me)
        bm.free()
        make.mesh_name = me.name
    me.polygons.foreach_set("use_smooth", [smooth] * len(me.polygons))
    obj = _link(bpy.data.objects.new(name, me))
    obj.location, obj.rotation_euler, obj.scale = location, rotation, scale
    return obj


def _uv_sphere(radius=1.0, u=64, v=32):
    import bmesh

    return lambda bm: bmesh.ops.create_uvsphere(bm, u_segments=u, v_segments=v, radius=radius)


def _torus_mesh(name, major=1.0, minor=0.35, nu=96, nv=48, **kw):
    import bpy

    verts, faces = [], []
    for i in range(nu):
        a = 2 * math.pi * i / nu
        for j in range(nv):
            b = 2 * math.pi * j / nv
            r = major + minor * math.cos(b)
            verts.append((r * math.cos(a), r * math.sin(a), minor * math.sin(b)))
    for i in range(nu):
        for j in range(nv):
            i1, j1 = (i + 1) % nu, (j + 1) % nv
            faces.append((i * nv + j, i1 * nv + j, i1 * nv + j1, i * nv + j1))
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    me.update()
    for p in me.polygons:
        p.use_smooth = True
    obj = _link(bpy.data.objects.new(name, me))
    obj.location = kw.get("location", (0, 0, 0))
    obj.rotation_euler = kw.get("rotation", (0, 0, 0))
    return obj


def _material(obj, name, pigment, ambient, diffuse, phong, phong_size, lights):
    from phong_approx.blender import materials

    mat = materials.build_material(name, "exact", pigment, ambient, diffuse, phong, phong_size, lights)
    obj.data.materials.append(mat)
    return mat


HELPERS = (_reset, _link, _camera, _light, _mesh_object, _uv_sphere, _torus_mesh, _material)


# --- the scenes ------------------------------------------------------------------------------

SPHERE_EXPONENTS = (1, 10, 50, 200, 1000)


def build_spheres():
    _reset()
    _camera((0.0, -12.0, 1.2), (0.0, 0.0, 0.0), lens=32.0)
    key = _light("Key", "POINT", 900.0, location=(-2.0, -8.0, 5.0))
    sphere = _uv_sphere(0.95, 96, 48)  # one mesh, copied (_mesh_object)
    for k, n in enumerate(SPHERE_EXPONENTS):
        x = (k - (len(SPHERE_EXPONENTS) - 1) / 2) * 2.1
        s = _mesh_object(f"Sphere n={n}", sphere, location=(x, 0.0, 0.0))
        hue = k / len(SPHERE_EXPONENTS)
        pig = (0.35 + 0.3 * math.cos(2 * math.pi * hue), 0.35 + 0.3 * math.cos(2 * math.pi * (hue - 1 / 3)),
               0.35 + 0.3 * math.cos(2 * math.pi * (hue - 2 / 3)))
        _material(s, f"Sphere n={n}", pig, 0.1, 0.5, 0.35, float(n), [key])


def build_torus():
    _reset()
    _camera((0.0, -4.2, 2.6), (0.0, 0.0, 0.0), lens=45.0)
    key = _light("Key", "POINT", 800.0, location=(1.5, -3.0, 3.0))
    t = _torus_mesh("Torus", rotation=(0.35, 0.0, 0.2))
    _material(t, "Torus", (0.7, 0.35, 0.15), 0.1, 0.5, 0.4, 80.0, [key])


def build_suzanne():
    import bmesh

    _reset()
    _camera((0.0, -5.5, 0.8), (0.0, 0.0, 0.0), lens=50.0)
    key = _light("Key", "POINT", 850.0, location=(-1.5, -4.5, 2.5))
    s = _mesh_object("Suzanne", lambda bm: bmesh.ops.create_monkey(bm), rotation=(0.0, 0.0, 0.0))
    mod = s.modifiers.new("Subdivision", "SUBSURF")
    mod.levels, mod.render_levels = 1, 2
    _material(s, "Suzanne", (0.25, 0.45, 0.7), 0.1, 0.5, 0.4, 30.0, [key])


def build_grazing_plane():
    import bmesh

    _reset()
    _camera((0.0, -6.0, 1.6), (0.0, 0.0, 0.0), lens=35.0)
    # the light skims the plane from the far side: N·L ≈ 0.1, the mirror direction of the eye rays
    key = _light("Grazing", "POINT", 950.0, location=(0.5, 14.0, 1.4))
    p = _mesh_object("Plane", lambda bm: bmesh.ops.create_grid(bm, x_segments=8, y_segments=8, size=5.0),
                     smooth=False)
    _material(p, "Plane", (0.55, 0.55, 0.5), 0.1, 0.5, 0.4, 20.0, [key])


def build_two_lights():
    import bmesh

    _reset()
    _camera((0.0, -7.0, 2.5), (0.0, 0.0, 0.2), lens=45.0)
    point = _light("Warm point", "POINT", 550.0, color=(1.0, 0.55, 0.35), location=(-3.0, -4.0, 3.0))
    sun = _light("Cool sun", "SUN", 0.45, color=(0.4, 0.6, 1.0), location=(4.0, -5.0, 5.0), target=(0, 0, 0))
    s = _mesh_object("Sphere", _uv_sphere(1.0, 96, 48), location=(-1.2, 0.0, 0.0))
    c = _mesh_object("Cube", lambda bm: bmesh.ops.create_cube(bm, size=1.5), location=(1.4, 0.3, -0.1),
                     rotation=(0.3, 0.2, 0.6), smooth=False)
    _material(s, "Sphere", (0.8, 0.8, 0.8), 0.05, 0.45, 0.5, 40.0, [point, sun])
    _material(c, "Cube", (0.6, 0.7, 0.5), 0.05, 0.45, 0.5, 15.0, [point, sun])


def build_closeup():
    _reset()
    _camera((0.0, -2.3, 0.3), (0.0, 0.0, 0.0), lens=32.0)
    key = _light("Key", "POINT", 900.0, location=(0.6, -4.0, 1.8))
    s = _mesh_object("Sphere", _uv_sphere(1.0, 128, 64))
    _material(s, "Sphere n=800", (0.6, 0.15, 0.1), 0.1, 0.45, 0.45, 800.0, [key])


def build_multi_object():
    import bmesh

    _reset()
    _camera((1.0, -9.0, 4.0), (0.0, 0.0, 0.0), lens=40.0)
    key = _light("Key", "POINT", 600.0, location=(-3.0, -6.0, 5.0))
    sun = _light("Sun", "SUN", 0.3, color=(1.0, 0.95, 0.85), location=(2.0, -3.0, 6.0), target=(0, 0, 0))
    lights = [key, sun]
    floor = _mesh_object("Floor", lambda bm: bmesh.ops.create_grid(bm, x_segments=2, y_segments=2, size=6.0),
                         location=(0.0, 0.0, -1.0), smooth=False)
    _material(floor, "Floor", (0.4, 0.4, 0.45), 0.1, 0.4, 0.2, 10.0, lights)
    sph = _mesh_object("Sphere", _uv_sphere(0.9, 64, 32), location=(-2.2, 0.5, -0.1))
    _material(sph, "Sphere", (0.7, 0.2, 0.2), 0.1, 0.4, 0.45, 120.0, lights)
    cyl = _mesh_object("Cylinder", lambda bm: bmesh.ops.create_cone(
        bm, cap_ends=True, segments=48, radius1=0.7, radius2=0.7, depth=1.8), location=(0.2, 1.2, -0.1))
    _material(cyl, "Cylinder", (0.2, 0.6, 0.3), 0.1, 0.4, 0.45, 40.0, lights)
    cube = _mesh_object("Cube", lambda bm: bmesh.ops.create_cube(bm, size=1.2), location=(2.3, 0.0, -0.4),
                        rotation=(0.0, 0.0, 0.5), smooth=False)
    bev = cube.modifiers.new("Bevel", "BEVEL")
    bev.width, bev.segments = 0.12, 3
    _material(cube, "Cube", (0.25, 0.35, 0.75), 0.1, 0.4, 0.45, 300.0, lights)
    cone = _mesh_object("Cone", lambda bm: bmesh.ops.create_cone(
        bm, cap_ends=True, segments=48, radius1=0.6, radius2=0.0, depth=1.4), location=(0.0, -1.6, -0.3))
    _material(cone, "Cone", (0.8, 0.7, 0.2), 0.1, 0.4, 0.45, 8.0, lights)


def build_backlit():
    _reset()
    _camera((0.0, -6.5, 0.6), (0.0, 0.0, 0.0), lens=45.0)
    back = _light("Back", "POINT", 900.0, location=(1.5, 4.0, 2.0))
    sphere = _uv_sphere(0.95, 96, 48)
    for k, n in enumerate((1.0, 25.0)):
        s = _mesh_object(f"Sphere n={n:g}", sphere, location=(-1.15 + 2.3 * k, 0.0, 0.0))
        _material(s, f"Sphere n={n:g}", (0.5, 0.55, 0.6), 0.1, 0.5, 0.4, n, [back])


SCENES: OrderedDict[str, Scene] = OrderedDict((s.name, s) for s in (
    Scene("spheres", "row of 5 smooth spheres, phong_size n = 1, 10, 50, 200, 1000, one point light",
          build_spheres),
    Scene("torus", "smooth torus (96×48 quads), n = 80, one point light", build_torus),
    Scene("suzanne", "Suzanne with a Subdivision Surface modifier (render level 2), n = 30", build_suzanne),
    Scene("grazing-plane", "flat-shaded plane under a point light skimming it (N·L ≈ 0.1), n = 20",
          build_grazing_plane),
    Scene("two-lights", "sphere and flat cube under a warm point light and a cool sun, n = 40 / 15",
          build_two_lights),
    Scene("closeup", "close-up of a sphere with a tight highlight, n = 800", build_closeup),
    Scene("multi-object", "floor, sphere, cylinder, bevelled cube, cone; point + sun, n = 8 … 300",
          build_multi_object),
    Scene("backlit", "two spheres (n = 1, 25) lit from behind: rims where R·L > 0 but N·L < 0",
          build_backlit),
))


def get(name: str) -> Scene:
    try:
        return SCENES[name]
    except KeyError:
        raise KeyError(f"unknown scene {name!r}; known: {', '.join(SCENES)}") from None


# --- cache -----------------------------------------------------------------------------------

def _addon_sources() -> str:
    """The Blender helper's material and node code: the saved materials depend on it."""
    import phong_approx

    root = Path(phong_approx.__file__).parent
    out = []
    for rel in ("blender/materials.py", "blender/nodes.py", "blender/mapping.py"):
        p = root / rel
        out.append(p.read_text() if p.is_file() else rel)
    return "\n".join(out)


def scene_key(name: str) -> str:
    """Digest of everything the scene's .blend depends on (see module doc), 16 hex digits."""
    sc = get(name)
    h = hashlib.sha256()
    h.update(f"{sc.name}\n{sc.version}\n".encode())
    h.update(inspect.getsource(sc.build).encode())
    for f in HELPERS:
        h.update(inspect.getsource(f).encode())
    h.update(repr((DEFAULT_RESOLUTION, SPHERE_EXPONENTS)).encode())
    h.update(_addon_sources().encode())
    h.update(_bpy_version().encode())
    return h.hexdigest()[:16]


def _bpy_version() -> str:
    """bpy's version without importing it (the key must not depend on whether bpy is loaded)."""
    import importlib.metadata
    import sys

    try:
        return importlib.metadata.version("bpy")
    except importlib.metadata.PackageNotFoundError:
        bpy = sys.modules.get("bpy")
        return bpy.app.version_string if bpy is not None else "bpy ?"


def build_scene(name: str) -> None:
    """Build ``name`` in the current bpy (replacing whatever file is loaded)."""
    import bpy  # noqa: F401  (bmesh, imported by the builders, needs bpy loaded first)

    get(name).build()


def ensure_scene_blend(name: str, cache_dir) -> Path:
    """The cached .blend of a built-in scene, built (in this process' bpy) if missing or outdated."""
    import bpy

    cache = Path(cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"{name}-{scene_key(name)}.blend"
    if path.is_file():
        return path
    from phong_approx.blender.scene_data import blender_quiet

    tmp = path.with_suffix(".blend.tmp")
    with blender_quiet():
        build_scene(name)
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp), check_existing=False, compress=False, copy=True)
    tmp.replace(path)
    for old in cache.glob(f"{name}-*.blend"):
        if old != path and old.stem.rsplit("-", 1)[0] == name:
            old.unlink()
    return path


# --- the command -----------------------------------------------------------------------------
