"""Choose Methods for This Scene: for every Phong Approx material of the file, the cheapest method whose
predicted worst error at the material's n is within a budget, on a target of the shipped cost table.

The budget (max error, target) lives in ``scene.phong_approx_advice`` and is set in a sub-panel of
Material Properties' Phong Approx panel (and of the Shader Editor's sidebar tab; the operator is also
in Object → Phong Approx); the table is ``core.advice.material_rows`` (no bpy). The
operator shows the table in its dialog, then switches each material's method as "Set Method" does
(``materials.set_method``), all in one undo step, and keeps the table it applied in the scene
(``scene.phong_approx_advice.rows``), which the sub-panel lists.

With Measured on, each material's errors are measured in the camera's view instead of predicted
(:mod:`advise_measure`: Cycles renders of a copy of the file, one per method, split by material;
``core.advice_measured.measured_rows``), and the summed cost weighs each material by its pixels.
"""

from __future__ import annotations

import functools

import bpy

from ..core import advice, advice_measured
from . import advise_measure, materials

PANEL_PARENT = "MATERIAL_PT_phong_approx"


def _target_items() -> list[tuple[str, str, str]]:
    """The targets of the shipped cost table, with their units (read once, when the add-on loads)."""
    try:
        table = advice.load_table()
        targets = advice.table_targets(table)
    except advice.AdviceError:
        return [("c", "C", "The cost table shipped with the add-on cannot be read")]
    out = []
    for t in targets:
        unit = advice.FILE_TARGETS[t][1] if t in advice.FILE_TARGETS else advice.GPU_UNIT
        out.append((t, t, f"Costs on {t}: {unit}"))
    return out


TARGET_ITEMS = _target_items()


@functools.cache
def _table():
    return advice.load_table()


@functools.cache
def plan(materials_key: tuple, target: str, max_error: float) -> tuple[list[dict], str, dict]:
    """(rows, unit, total) for [(name, n, method)]: ``core.advice.material_rows`` and its
    ``advice.saving`` (each material weighing 1; cached: the dialog redraws)."""
    cost, unit = advice.table_costs(_table(), target)
    rows = advice.material_rows(list(materials_key), cost, max_error)
    return rows, unit, advice.saving([{"pixels": 1, "chosen": r["after"]} for r in rows], cost)


def measured_plan(scene, key: tuple, target: str, max_error: float, fresh: bool) -> tuple[list[dict], str, dict, dict]:
    """(rows, unit, total, measurement) by the errors measured in ``scene``'s view
    (``advise_measure.cached``: rendered when ``fresh`` or for another key); the total weighs
    each material by its pixels."""
    cost, unit = advice.table_costs(_table(), target)
    methods = advise_measure.methods_for(cost, [m for _name, _n, m in key])
    size = advise_measure.measure_size(scene)
    got = advise_measure.cached((key, scene.name, tuple(methods), size), scene, methods, fresh)
    rows = advice_measured.measured_rows(list(key), cost, max_error, got["split"])
    return rows, unit, advice.saving([{"pixels": r["pixels"], "chosen": r["after"]} for r in rows], cost), got


def scene_materials() -> list:
    """The Phong Approx materials of the file that can be edited (not linked from a library), by name."""
    return sorted((m for m in bpy.data.materials if materials.is_phong_material(m) and m.library is None),
                  key=lambda m: m.name)


def materials_key(mats) -> tuple:
    return tuple((m.name, float(materials.material_params(m)["phong_size"]), materials.material_method(m))
                 for m in mats)


def row_text(r: dict) -> str:
    """One line of the table: material, n, method before → after, error, cost on the target (and, measured,
    the material's pixels in the view)."""
    px = f"  {r['pixels']} px" if r.get("pixels") is not None else ""
    if r["after"] is None:
        return f"{r['material']}  n={r['n']:g}: keeps {r['before']} ({r['reason']}){px}"
    same = " (unchanged)" if r["after"] == r["before"] else ""
    return (f"{r['material']}  n={r['n']:g}: {r['before']} → {r['after']}{same}  "
            f"error {r['error']:.2g}  cost {r['cost']:g}{px}")


class PHONG_APPROX_AdviceRow(bpy.types.PropertyGroup):
    material: bpy.props.StringProperty(name="Material")
    n: bpy.props.FloatProperty(name="n")
    before: bpy.props.StringProperty(name="Before")
    after: bpy.props.StringProperty(name="After", description="Empty when the material kept its method")
    error: bpy.props.FloatProperty(name="Error", description="Abs error of the method after: predicted worst, or "
                                   "measured in the view (Measured)")
    pixels: bpy.props.IntProperty(name="Pixels", default=-1, description="The material's pixels in the view; -1: not measured")
    cost_before: bpy.props.FloatProperty(name="Cost Before", description="-1 when the table has no figure")
    cost: bpy.props.FloatProperty(name="Cost")
    reason: bpy.props.StringProperty(name="Reason")


class PHONG_APPROX_AdviceSettings(bpy.types.PropertyGroup):
    max_error: bpy.props.FloatProperty(
        name="Max Error", default=0.01, soft_min=0.0, soft_max=0.2, precision=4, step=0.1,
        description="The budget: the largest abs error of the highlight (cos^n) a material may get, at any angle",
    )
    target: bpy.props.EnumProperty(name="Target", items=TARGET_ITEMS,
                                   description="Where the costs of the shipped cost table are taken")
    measured: bpy.props.BoolProperty(
        name="Measured", default=False,
        description="Measure each material's error in the camera's view (Cycles renders of a copy of the file, "
                    "one per method, at most 160 px wide, the specular pass) instead of the model's worst "
                    "over every angle. Exact is not checked against POV-Ray here (Compare with POV-Ray does that)",
    )
    # the last table applied
    rows: bpy.props.CollectionProperty(type=PHONG_APPROX_AdviceRow)
    done_target: bpy.props.StringProperty()
    done_unit: bpy.props.StringProperty()
    done_max_error: bpy.props.FloatProperty()
    done_before: bpy.props.FloatProperty()
    done_after: bpy.props.FloatProperty()
    done_measured: bpy.props.StringProperty(description="Empty: by the model; else the measured renders' size")


def _store(settings, rows, unit, total, target, max_error, measured=""):
    settings.rows.clear()
    for r in rows:
        item = settings.rows.add()
        item.material, item.n, item.before = r["material"], r["n"], r["before"]
        item.after, item.reason = r["after"] or "", r["reason"] or ""
        item.error = r["error"] if r["error"] is not None else -1.0
        item.cost = r["cost"] if r["cost"] is not None else -1.0
        item.cost_before = r["cost_before"] if r["cost_before"] is not None else -1.0
        item.pixels = r["pixels"] if r.get("pixels") is not None else -1
    settings.done_measured = measured
    settings.done_target, settings.done_unit, settings.done_max_error = target, unit, max_error
    settings.done_before, settings.done_after = total["before"], total["after"]


def stored_total(settings) -> dict:
    b, a = settings.done_before, settings.done_after
    return {"before": b, "after": a, "ratio": a / b if b else 1.0}


def stored_rows(settings) -> list[dict]:
    """The last table applied, as ``material_rows`` gives it."""
    return [{"material": r.material, "n": r.n, "before": r.before, "after": r.after or None,
             "error": r.error if r.after else None, "cost": r.cost if r.after else None,
             "cost_before": r.cost_before if r.cost_before >= 0 else None, "reason": r.reason or None,
             **({"pixels": r.pixels} if r.pixels >= 0 else {})}
            for r in settings.rows]


def scene_plan(scene, fresh: bool = False) -> tuple[list[dict], str, dict, str, float, str]:
    """(rows, unit, total, target, max error, measured) for the file's Phong Approx materials and
    ``scene``'s budget (``measured``: "" by the model, else the size of the renders measured, e.g.
    "160×120", rendered when ``fresh`` or not yet for this file state); ``advice.AdviceError`` names a bad budget or
    target, RuntimeError a measurement that failed."""
    s = scene.phong_approx_advice
    max_error = advice.check_budget(s.max_error)
    key = materials_key(scene_materials())
    if not s.measured:
        rows, unit, total = plan(key, s.target, max_error)
        return rows, unit, total, s.target, max_error, ""
    rows, unit, total, got = measured_plan(scene, key, s.target, max_error, fresh)
    return rows, unit, total, s.target, max_error, f"{got['width']}×{got['height']}"


def total_text(total: dict, count: int, measured: str = "") -> str:
    """The materials' summed cost (``advice.saving``: each material counted once, or by its pixels when measured)."""
    what = "Pixel-weighted over" if measured else "Summed over"
    return (f"{what} {count} material(s): all exact {total['before']:g} → chosen {total['after']:g} "
            f"({total['ratio']:.0%})")


def draw_rows(layout, rows, unit, total, target, max_error, measured="") -> None:
    """The table (the dialog's, and the sub-panel's last one applied)."""
    layout.label(text=f"Max error {max_error:g}; costs on {target}: {unit}")
    if measured:
        layout.label(text=f"Measured in the camera's view ({measured} px, specular pass, |method − exact| in Cycles); "
                          "exact not checked against POV-Ray here")
    for r in rows:
        layout.label(text=row_text(r), icon="MATERIAL" if r["after"] else "ERROR")
    layout.label(text=total_text(total, len(rows), measured))


class PHONG_APPROX_OT_choose_methods(bpy.types.Operator):
    """For every Phong Approx material, the cheapest method whose error is within the budget (Max Error,
    Target of the Phong Approx panel): the predicted worst at its n, or with Measured the error in the
    camera's view; applied in one undo step"""

    bl_idname = "phong_approx.choose_methods"
    bl_label = "Choose Methods for This Scene"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if context.scene is None or not scene_materials():
            cls.poll_message_set("No Phong Approx material in the file")
            return False
        return True

    def _plan(self, context, fresh: bool = False):
        try:
            return scene_plan(context.scene, fresh)
        except (advice.AdviceError, ValueError) as e:
            self.report({"ERROR"}, f"Choose Methods: {e} (Phong Approx panel, Max Error / Target); nothing changed")
        except RuntimeError as e:
            self.report({"ERROR"}, f"Choose Methods (Measured): {e}; nothing changed")
        return None

    def invoke(self, context, _event):
        # measured: render now, once; the dialog redraws and OK apply this measurement
        if self._plan(context, fresh=True) is None:
            return {"CANCELLED"}
        return context.window_manager.invoke_props_dialog(self, width=560)

    def draw(self, context):
        got = self._plan(context)
        if got is not None:
            draw_rows(self.layout.column(), *got)

    def execute(self, context):
        got = self._plan(context)
        if got is None:
            return {"CANCELLED"}
        rows, unit, total, target, max_error, measured = got
        advise_measure.forget()  # the next run measures the file as it is then
        by_name = {m.name: m for m in scene_materials()}  # the file's own, never a library's namesake
        changed = 0
        for r in rows:
            if r["after"] is not None and r["after"] != r["before"]:
                materials.set_method(by_name[r["material"]], r["after"])
                changed += 1
        _store(context.scene.phong_approx_advice, *got)
        kept = [r["material"] for r in rows if r["after"] is None]
        how = ", measured" if measured else ""
        msg = f"Choose Methods: {changed} of {len(rows)} material(s) switched (max error {max_error:g}, {target}{how})"
        if kept:
            self.report({"WARNING"}, msg + f"; kept their method: {', '.join(kept)}")
        else:
            self.report({"INFO"}, msg)
        return {"FINISHED"}


def draw_advice(layout, context) -> None:
    """The sub-panel: the budget, the button, and the last table applied."""
    s = context.scene.phong_approx_advice
    col = layout.column()
    col.prop(s, "max_error")
    col.prop(s, "target")
    col.prop(s, "measured")
    col.operator(PHONG_APPROX_OT_choose_methods.bl_idname, icon="CHECKMARK")
    if len(s.rows):
        box = layout.box()
        draw_rows(box, stored_rows(s), s.done_unit, stored_total(s), s.done_target, s.done_max_error, s.done_measured)


class MATERIAL_PT_phong_approx_advice(bpy.types.Panel):
    bl_idname = "MATERIAL_PT_phong_approx_advice"
    bl_label = "Choose Methods for This Scene"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "material"
    bl_parent_id = PANEL_PARENT
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.scene is not None

    def draw(self, context):
        draw_advice(self.layout, context)


class NODE_PT_phong_approx_advice(bpy.types.Panel):
    """The same sub-panel in the Shader Editor's sidebar tab (``ui.NODE_PT_phong_approx``)."""

    bl_idname = "NODE_PT_phong_approx_advice"
    bl_label = "Choose Methods for This Scene"
    bl_space_type = "NODE_EDITOR"
    bl_region_type = "UI"
    bl_category = "Phong Approx"
    bl_parent_id = "NODE_PT_phong_approx"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        space = context.space_data
        return (space is not None and getattr(space, "tree_type", None) == "ShaderNodeTree"
                and context.object is not None and context.scene is not None)

    def draw(self, context):
        draw_advice(self.layout, context)


classes = (PHONG_APPROX_AdviceRow, PHONG_APPROX_AdviceSettings, PHONG_APPROX_OT_choose_methods,
           MATERIAL_PT_phong_approx_advice, NODE_PT_phong_approx_advice)

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.types.Scene.phong_approx_advice = bpy.props.PointerProperty(type=PHONG_APPROX_AdviceSettings)


def unregister():
    if hasattr(bpy.types.Scene, "phong_approx_advice"):
        del bpy.types.Scene.phong_approx_advice
    _unregister_classes()
