"""Compare with POV-Ray (operator, sidebar panels, Render menu: F3 finds it) and File → Export → POV-Ray for Phong Approx (.pov).

The work is :mod:`compare` (bpy at the edge, the rest in the core); this module is the UI: a modal
operator with a UI (progress in the status bar, Esc cancels), synchronous in background mode.
"""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy_extras.io_utils import ExportHelper

from ..core import compare_metrics, models
from . import compare, prefs

# the panel's figures: the metrics the extension shows (core.compare_metrics.METRICS), in its order
FIGURES = tuple(m for m in compare_metrics.METRICS if m.extension)


def _method_ok(op, method):
    if method and method not in models.METHODS:
        op.report({"ERROR"}, f"Method {method!r} unknown (known: {', '.join(models.METHODS)})")
        return False
    return True


class PHONG_APPROX_OT_compare_povray(bpy.types.Operator):
    """Render the scene's camera view with POV-Ray's exact Phong and in Cycles with a method, and compare"""

    bl_idname = "phong_approx.compare_povray"
    bl_label = "Compare with POV-Ray"
    bl_options = {"REGISTER"}

    method: bpy.props.StringProperty(name="Method", default="",
                                     description="Method id (empty: the preferences' default method)")

    _run = None
    _timer = None

    @classmethod
    def poll(cls, context):
        if context.scene is None or context.scene.camera is None:
            cls.poll_message_set("The scene needs a camera")
            return False
        return True

    def _report_warnings(self, run):
        for w in run.warnings:
            self.report({"WARNING"}, w)

    def execute(self, context):
        """Synchronous: the whole comparison, then the images and figures (background, scripts)."""
        if not _method_ok(self, self.method):
            return {"CANCELLED"}
        run = compare.CompareRun(context, self.method)
        try:
            run.run()
        except RuntimeError as e:
            self._report_warnings(run)
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self._report_warnings(run)
        self.report({"INFO"}, run.message)
        return {"FINISHED"}

    def invoke(self, context, _event):
        if bpy.app.background or context.window_manager is None or context.window is None:
            return self.execute(context)
        if not _method_ok(self, self.method):
            return {"CANCELLED"}
        self._run = compare.CompareRun(context, self.method)
        try:
            self._run.start()
        except RuntimeError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.modal_handler_add(self)
        context.workspace.status_text_set(self._run.progress() + "  (Esc cancels)")
        return {"RUNNING_MODAL"}

    def _end(self, context):
        context.window_manager.event_timer_remove(self._timer)
        context.workspace.status_text_set(None)

    def modal(self, context, event):
        run = self._run
        if event.type == "ESC":
            run.cancel()
            self._end(context)
            self.report({"WARNING"}, run.message)
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            over = run.step()
        except Exception as e:  # never leave a modal handler behind
            run.cancel()
            self._end(context)
            self.report({"ERROR"}, f"Compare with POV-Ray: {type(e).__name__}: {e}")
            return {"CANCELLED"}
        if not over:
            context.workspace.status_text_set(run.progress() + "  (Esc cancels)")
            return {"PASS_THROUGH"}
        self._end(context)
        self._report_warnings(run)
        if run.state != "done":
            self.report({"ERROR"}, run.message)
            return {"CANCELLED"}
        self.report({"INFO"}, run.message)
        show_images(context)
        for area in context.screen.areas:
            area.tag_redraw()
        return {"FINISHED"}


def show_images(context):
    """Show the error heatmap in an Image Editor: one already open, else a new window holding one
    (the user's own areas keep their editors). The other two images are in its image menu."""
    img = bpy.data.images.get(compare.IMAGE_ERROR)
    wm = context.window_manager
    for win in wm.windows:
        for area in win.screen.areas:
            if area.type == "IMAGE_EDITOR":
                area.spaces.active.image = img
                return
    area = next((a for a in context.window.screen.areas if a.type == "VIEW_3D"), None) or context.window.screen.areas[0]
    before = set(wm.windows[:])
    try:
        with context.temp_override(window=context.window, area=area):
            bpy.ops.wm.window_new()
    except RuntimeError:
        return  # no new window possible here: the images are still in every Image Editor's menu
    new = [w for w in wm.windows if w not in before]
    if new:
        area = new[0].screen.areas[0]
        area.type = "IMAGE_EDITOR"
        area.spaces.active.image = img


class PHONG_APPROX_OT_export_povray(bpy.types.Operator, ExportHelper):
    """Write the scene as a runnable POV-Ray job (beauty and specular passes, .ini, README) for Phong Approx"""

    bl_idname = "phong_approx.export_povray"
    bl_label = "Export POV-Ray for Phong Approx"
    bl_options = {"REGISTER"}

    filename_ext = ".pov"
    filter_glob: bpy.props.StringProperty(default="*.pov", options={"HIDDEN"})
    method: bpy.props.StringProperty(name="Method", default="",
                                     description="Method the job is the reference for (empty: the preferences' default)")

    @classmethod
    def poll(cls, context):
        return context.scene is not None and context.scene.camera is not None

    def execute(self, context):
        if not _method_ok(self, self.method):
            return {"CANCELLED"}
        p = Path(self.filepath)
        folder = p.with_suffix("") if p.suffix.lower() == ".pov" else p
        folder = folder.with_name(folder.name + "_povray")
        try:
            res = compare.export_job(context, folder, self.method)
        except (RuntimeError, OSError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        for w in res.get("warnings", []):
            self.report({"WARNING"}, w)
        self.report({"INFO"}, f"POV-Ray job written to {folder} (run `povray beauty.ini` there)")
        return {"FINISHED"}


def menu_render(self, _context):
    """Render → Compare with POV-Ray (a menu entry is what F3 search finds)."""
    self.layout.separator()
    self.layout.operator(PHONG_APPROX_OT_compare_povray.bl_idname, icon="RENDER_STILL").method = ""


def menu_export(self, _context):
    self.layout.operator(PHONG_APPROX_OT_export_povray.bl_idname, text="POV-Ray for Phong Approx (.pov)")


def draw_compare(layout, context):
    """The Compare button and the last figures (shared by the sidebar panels)."""
    p = prefs.get(context)
    layout.operator(PHONG_APPROX_OT_compare_povray.bl_idname, icon="RENDER_STILL").method = ""
    res = compare.last_result(context.scene)
    if not res:
        layout.label(text=f"Method: {p.default_method} (preferences)")
        return
    box = layout.box()
    box.label(text=f"{res['method']} vs POV-Ray, {res['width']}×{res['height']}")
    for m in FIGURES:
        v = res.get(m.name)
        if v is None:
            box.label(text=f"{m.title}: n/a (no flip_evaluator)")
        elif m.fmt == "percent":
            box.label(text=f"{m.title}: {100 * v:.2f} %")
        else:
            box.label(text=f"{m.title}: {v:.4g}")
    box.label(text=f"POV-Ray {res['povray_s']:.2f} s, Cycles {res['blender_s']:.2f} s")
    if res.get("legend"):  # the error image's scale (core.palette)
        box.label(text=f"Error image: {res['legend']}", icon="IMAGE_DATA")
    if not res.get("confined", True):
        box.label(text="POV-Ray ran unconfined (no bubblewrap sandbox)", icon="ERROR")
    for w in res.get("warnings", [])[:4]:
        box.label(text=w, icon="ERROR")


def draw_error_legend(layout, image) -> None:
    """The error image's scale, where the image is looked at (the Image Editor's sidebar)."""
    legend = image.get("phong_approx_legend") if image is not None else None
    layout.label(text="|Blender − POV-Ray|, max over RGB", icon="IMAGE_DATA")
    layout.label(text=legend or "scale unknown (made by an older Phong Approx)")


class IMAGE_PT_phong_approx_error(bpy.types.Panel):
    bl_idname = "IMAGE_PT_phong_approx_error"
    bl_label = "Phong Approx: Error Image"
    bl_space_type = "IMAGE_EDITOR"
    bl_region_type = "UI"
    bl_category = "Phong Approx"

    @classmethod
    def poll(cls, context):
        image = getattr(context.space_data, "image", None)
        return image is not None and image.name == compare.IMAGE_ERROR

    def draw(self, context):
        draw_error_legend(self.layout, context.space_data.image)


class VIEW3D_PT_phong_approx_compare(bpy.types.Panel):
    bl_idname = "VIEW3D_PT_phong_approx_compare"
    bl_label = "Phong Approx: Compare"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Phong Approx"

    def draw(self, context):
        draw_compare(self.layout, context)


class NODE_PT_phong_approx_compare(bpy.types.Panel):
    bl_idname = "NODE_PT_phong_approx_compare"
    bl_label = "Compare with POV-Ray"
    bl_space_type = "NODE_EDITOR"
    bl_region_type = "UI"
    bl_category = "Phong Approx"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        space = context.space_data
        return space is not None and space.tree_type == "ShaderNodeTree"

    def draw(self, context):
        draw_compare(self.layout, context)


classes = (PHONG_APPROX_OT_compare_povray, PHONG_APPROX_OT_export_povray, VIEW3D_PT_phong_approx_compare,
           NODE_PT_phong_approx_compare, IMAGE_PT_phong_approx_error)


_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.TOPBAR_MT_file_export.append(menu_export)
    bpy.types.TOPBAR_MT_render.append(menu_render)


def unregister():
    bpy.types.TOPBAR_MT_render.remove(menu_render)
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
    _unregister_classes()
