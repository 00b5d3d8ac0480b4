"""Files without a camera or without a usable light, framed as an asset preview would frame them.

Asset files (food, props, plates) often have no camera and no light. Right after a file is opened,
BOTH the extraction (:func:`phong_approx.blender.scene_data.extract`) and the Blender stage
(:func:`phong_pipeline.workers.blender.render_job_bpy`) call :func:`prepare_file`, so the two
renderers see the same camera and the same light (the function is deterministic: same file, same
``aspect``, same objects):

* no scene camera: the first perspective/orthographic camera object of the scene (by name) if
  there is one, else a new perspective camera (50 mm on a 36 mm sensor, sensor fit AUTO) looking at
  the bounding box of the renderable objects from a fixed three-quarter direction
  (:data:`VIEW_DIRECTION`: front right, above), at the distance where every corner of that box is
  inside :data:`MARGIN` of the frame of aspect ``aspect`` (:func:`fit_camera`);
* no usable light (no POINT or SUN light visible for render with a non-zero colour): a sun
  "key light" of strength 1 from :data:`KEY_DIRECTION` (upper left, in front).

* a scene camera the export cannot match (:func:`unmatched_camera`: a custom camera, a panorama type
  it does not know or an empty range; Cycles' other panoramas are POV-Ray's mesh camera,
  :mod:`phong_approx.core.mesh_camera`): the automatic camera above in its place, in both
  renderers, with a warning naming the file's camera
  (the comparison is of the shading, which does not depend on the projection).

Each is reported as a warning ("camera: automatic …", "light: automatic key light …"). With
``auto=False`` a file without a camera raises :class:`~phong_approx.core.scene_desc.SceneDataError`
instead (the run's ``--no-auto-camera``), an unmatched camera is kept (the extraction then says
which camera it cannot compare), and no light is added. A file without a camera and with
nothing to frame raises :class:`~phong_approx.core.scene_desc.NothingToRender` (skipped, not failed).

:func:`fit_camera` is pure numpy (tested without Blender); the rest needs ``bpy``.
"""

from __future__ import annotations

import numpy as np

from ..core.scene_desc import SceneDataError
from ..core.untrusted import display_name
from .visible import MESH_TYPES, render_visible_objects, supported_lights

VIEW_DIRECTION = (1.0, -1.25, 0.8)   # from the target towards the camera (Blender's front is −Y)
KEY_DIRECTION = (-0.45, -0.8, 1.0)   # towards the key light (a sun's +Z axis)
LENS_MM, SENSOR_MM = 50.0, 36.0
MARGIN = 0.9                          # the box's corners stay within 90 % of the half-frame
CAMERA_NAME = "Phong Approx automatic camera"
LIGHT_NAME = "Phong Approx key light"


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def camera_axes(direction=VIEW_DIRECTION) -> np.ndarray:
    """3×3 world matrix (columns: camera +X right, +Y up, +Z back = ``direction``), world up +Z."""
    back = _unit(direction)
    right = _unit(np.cross((0.0, 0.0, 1.0), back))
    up = np.cross(back, right)
    return np.column_stack([right, up, back])


def half_frame(aspect: float, lens=LENS_MM, sensor=SENSOR_MM) -> tuple[float, float]:
    """(half width, half height) of the view plane at distance 1, sensor fit AUTO (Cycles' rule:
    the sensor spans the longer side)."""
    f = sensor / lens
    if aspect > 1.0:
        return f / 2, f / (2 * aspect)
    return f * aspect / 2, f / 2


def fit_camera(corners, aspect: float, direction=VIEW_DIRECTION, lens=LENS_MM, sensor=SENSOR_MM,
               margin=MARGIN) -> dict:
    """The camera looking at the box of ``corners`` (N, 3) along −``direction``, as close as it can
    be with every corner inside ``margin`` of the half-frame.

    For a corner at q from the box centre (q·right, q·up, q·back) and the camera at distance D
    along ``back``, its depth is D − q·back, and it is inside iff |q·right| ≤ m·hw·(D − q·back)
    (same for up): D = max over corners of q·back + |q·right|/(m·hw), q·back + |q·up|/(m·hh).
    Returns ``matrix`` (4×4 world, Blender camera convention), ``distance``, ``clip_start`` and
    ``clip_end`` (the box lies well inside the clip range: Blender clips, POV-Ray does not).
    """
    p = np.asarray(corners, dtype=np.float64).reshape(-1, 3)
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = (lo + hi) / 2
    size = float(np.linalg.norm(hi - lo))
    if size < 1e-9:  # a point: frame a unit box around it
        p = centre + np.array([[x, y, z] for x in (-.5, .5) for y in (-.5, .5) for z in (-.5, .5)])
        size = float(np.sqrt(3.0))
    axes = camera_axes(direction)
    q = (p - centre) @ axes  # columns: right, up, back
    hw, hh = half_frame(aspect, lens, sensor)
    need = np.maximum(q[:, 2] + np.abs(q[:, 0]) / (margin * hw), q[:, 2] + np.abs(q[:, 1]) / (margin * hh))
    dist = float(max(need.max(), q[:, 2].max() + 1e-3 * size))
    depth = dist - q[:, 2]
    m = np.eye(4)
    m[:3, :3] = axes
    m[:3, 3] = centre + dist * axes[:, 2]
    return {"matrix": m, "distance": dist, "clip_start": float(max(1e-4, min(0.1, 0.5 * depth.min()))),
            "clip_end": float(2.0 * depth.max() + size)}


# --- bpy -------------------------------------------------------------------------------------

def renderable_corners(scene, view_layer) -> np.ndarray:
    """World-space bounding-box corners (N, 3) of the mesh-like objects a render shows."""
    import bpy

    visible = render_visible_objects(view_layer)
    dg = bpy.context.evaluated_depsgraph_get()
    out = []
    for inst in dg.object_instances:
        ob = inst.object
        if ob.type not in MESH_TYPES or not getattr(ob, "visible_camera", True) or not inst.show_self:
            continue
        owner = inst.parent if inst.is_instance and inst.parent is not None else ob
        if owner.original.name not in visible:
            continue
        m = np.array(inst.matrix_world, dtype=np.float64)
        bb = np.array([tuple(c) for c in ob.bound_box], dtype=np.float64)
        out.append(bb @ m[:3, :3].T + m[:3, 3])
    return np.concatenate(out) if out else np.zeros((0, 3))


def scene_aspect(scene) -> float:
    r = scene.render
    return (r.resolution_x * r.pixel_aspect_x) / max(1e-9, r.resolution_y * r.pixel_aspect_y)


def _add_camera(scene, view_layer, aspect: float) -> str:
    import bpy
    from mathutils import Matrix

    corners = renderable_corners(scene, view_layer)
    if len(corners) == 0:
        from .scene_warnings import missing_libraries
        from .visible import nothing_to_render

        missing = missing_libraries()
        if missing:  # it would show something: an error naming what is missing, not a skip
            raise SceneDataError(f"scene {scene.name!r} has no camera and nothing to frame (no mesh, curve or "
                                 f"text object visible for render); linked librar{'y' if len(missing) == 1 else 'ies'}"
                                 " not found: " + ", ".join(display_name(p) for p in missing))
        raise nothing_to_render(scene, view_layer)
    fit = fit_camera(corners, aspect)
    cam = bpy.data.cameras.new(CAMERA_NAME)
    cam.type, cam.lens, cam.sensor_width, cam.sensor_fit = "PERSP", LENS_MM, SENSOR_MM, "AUTO"
    cam.shift_x = cam.shift_y = 0.0
    cam.clip_start, cam.clip_end = fit["clip_start"], fit["clip_end"]
    ob = bpy.data.objects.new(CAMERA_NAME, cam)
    scene.collection.objects.link(ob)
    ob.matrix_world = Matrix(fit["matrix"].tolist())
    scene.camera = ob
    return (f"camera: automatic (the file has no camera; framed on the bounding box of the renderable "
            f"objects from a three-quarter view, fitted to a {aspect:.4g}:1 frame)")


def _add_key_light(scene) -> str:
    import bpy
    from mathutils import Vector

    light = bpy.data.lights.new(LIGHT_NAME, "SUN")
    light.energy, light.color = 1.0, (1.0, 1.0, 1.0)
    ob = bpy.data.objects.new(LIGHT_NAME, light)
    scene.collection.objects.link(ob)
    ob.rotation_mode = "QUATERNION"
    ob.rotation_quaternion = Vector(KEY_DIRECTION).normalized().to_track_quat("Z", "Y")
    return "light: automatic key light (the file has no light; a sun of strength 1 added)"


CAMERA_TYPES = {"PERSP", "ORTHO", "PANO"}  # what the export draws (PANO: the types core.panorama knows)


def unmatched_camera(cam_obj) -> str | None:
    """Why the export cannot draw the camera ``cam_obj`` as Cycles does ("a custom camera", …), or None
    (perspective, orthographic, a panorama it matches: :func:`phong_approx.core.panorama.check`)."""
    from ..core import panorama

    cam = cam_obj.data
    if cam.type == "PANO":  # Cycles' panorama settings (Camera.*, since Blender 4.0)
        pano = {"panorama_type": str(cam.panorama_type), **{k: float(getattr(cam, k)) for k in panorama.KEYS}}
        return panorama.check({"type": "PANO", "shift_x": cam.shift_x, "shift_y": cam.shift_y, **pano})
    if cam.type not in CAMERA_TYPES:
        return f"a {display_name(cam.type)} camera"
    return None


def prepare_file(auto: bool = True, aspect: float | None = None) -> list[str]:
    """Give the open file's scene a camera and a light if it lacks them (module doc); warnings."""
    import bpy

    scene, vl = bpy.context.scene, bpy.context.view_layer
    warnings: list[str] = []
    why = unmatched_camera(scene.camera) if scene.camera is not None and auto else None
    if why is not None:  # POV-Ray cannot draw it: both renderers use the automatic camera
        name = scene.camera.name
        warnings.append(_add_camera(scene, vl, float(aspect) if aspect else scene_aspect(scene)).replace(
            "(the file has no camera;", f"(camera {display_name(name)} is {why}, which POV-Ray 3.7 cannot draw "
            "as Cycles does;", 1))
    elif scene.camera is None:
        cams = sorted((o for o in scene.objects if o.type == "CAMERA" and o.data.type in ("PERSP", "ORTHO")),
                      key=lambda o: o.name)
        if not auto:
            raise SceneDataError(f"scene {scene.name!r} has no camera (the automatic camera is "
                                            "off: --no-auto-camera)")
        if cams:
            scene.camera = cams[0]
            warnings.append(f"camera: {cams[0].name!r} (the scene has no active camera; its first camera used)")
        else:
            warnings.append(_add_camera(scene, vl, float(aspect) if aspect else scene_aspect(scene)))
    if auto:
        lights = supported_lights(scene, None, vl)
        if not any(max(tuple(o.data.color)) * o.data.energy > 0 for o in lights):
            warnings.append(_add_key_light(scene))
    bpy.context.view_layer.update()
    return warnings
