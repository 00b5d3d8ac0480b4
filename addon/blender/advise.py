"""Choose Methods for This Scene: for every Phong Approx material of the file, the cheapest method whose
predicted worst error at the material's n is within a budget, on a target of the shipped cost table.

The budget (max error, target) lives in ``scene.phong_approx_advice`` and is set in a sub-panel of
Material Properties' Phong Approx panel (and of the Shader Editor's sidebar tab; the operator is also
in Object → Phong Approx); the table is ``core.advice.material_rows`` (no bpy). The
operator shows the table in its dialog, then switches each material's method as "Set Method" does
(``materials.set_method``), all in one undo step, and keeps the table it applied in the scene
(``scene.phong_approx_advice.rows``), which the sub-panel lists.
"""

from __future__ import annotations

import functools

import bpy

from ..core import advice
from . import materials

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


def scene_materials() -> list:
    """The Phong Approx materials of the file that can be edited (not linked from a library), by name."""
    return sorted((m for m in bpy.data.materials if materials.is_phong_material(m) and m.library is None),
                  key=lambda m: m.name)


def materials_key(mats) -> tuple:
    return tuple((m.name, float(materials.material_params(m)["phong_size"]), materials.material_method(m))
                 for m in mats)


def row_text(r: dict) -> str:
    """One line of the table: material, n, method before → after, error, cost on the target."""
    if r["after"] is None:
        return f"{r['material']}  n={r['n']:g}: keeps {r['before']} ({r['reason']})"
    same = " (unchanged)" if r["after"] == r["before"] else ""
    return (f"{r['material']}  n={r['n']:g}: {r['before']} → {r['after']}{same}  "
            f"error {r['error']:.2g}  cost {r['cost']:g}")


class PHONG_APPROX_AdviceRow(bpy.types.PropertyGroup):
    material: bpy.props.StringProperty(name="Material")
    n: bpy.props.FloatProperty(name="n")
    before: bpy.props.StringProperty(name="Before")
    after: bpy.props.StringProperty(name="After", description="Empty when the material kept its method")
    error: bpy.props.FloatProperty(name="Error", description="Predicted worst abs error of the method after")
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
    # the last table applied
    rows: bpy.props.CollectionProperty(type=PHONG_APPROX_AdviceRow)
    done_target: bpy.props.StringProperty()
    done_unit: bpy.props.StringProperty()
    done_max_error: bpy.props.FloatProperty()
    done_before: bpy.props.FloatProperty()
    done_after: bpy.props.FloatProperty()


def _store(settings, rows, unit, total, target, max_error):
    settings.rows.clear()
    for r in rows:
        item = settings.rows.add()
        item.material, item.n, item.before = r["material"], r["n"], r["before"]
        item.after, item.reason = r["after"] or "", r["reason"] or ""
        item.error = r["error"] if r["error"] is not None else -1.0
        item.cost = r["cost"] if r["cost"] is not None else -1.0
        item.cost_before = r["cost_before"] if r["cost_before"] is not None else -1.0
    settings.done_target, settings.done_unit, settings.done_max_error = target, unit, max_error
    settings.done_before, settings.done_after = total["before"], total["after"]


def stored_total(settings) -> dict:
    b, a = settings.done_before, settings.done_after
    return {"before": b, "after": a, "ratio": a / b if b else 1.0}


def stored_rows(settings) -> list[dict]:
    """The last table applied, as ``material_rows`` gives it."""
    return [{"material": r.material, "n": r.n, "before": r.before, "after": r.after or None,
             "error": r.error if r.after else None, "cost": r.cost if r.after else None,
             "cost_before": r.cost_before if r.cost_before >= 0 else None, "reason": r.reason or None}
            for r in settings.rows]


def scene_plan(scene) -> tuple[list[dict], str, dict, str, float]:
    """(rows, unit, total, target, max error) for the file's Phong Approx materials and ``scene``'s budget;
    ``advice.AdviceError`` names a bad budget or target."""
    s = scene.phong_approx_advice
    max_error = advice.check_budget(s.max_error)
    rows, unit, total = plan(materials_key(scene_materials()), s.target, max_error)
    return rows, unit, total, s.target, max_error


def total_text(total: dict, count: int) -> str:
    """The materials' summed cost (``advice.saving``, each material counted once)."""
    return (f"Summed over {count} material(s): all exact {total['before']:g} → chosen {total['after']:g} "
            f"({total['ratio']:.0%})")


def draw_rows(layout, rows, unit, total, target, max_error) -> None:
    """The table (the dialog's, and the sub-panel's last one applied)."""
    layout.label(text=f"Max error {max_error:g}; costs on {target}: {unit}")
    for r in rows:
        layout.label(text=row_text(r), icon="MATERIAL" if r["after"] else "ERROR")
    layout.label(text=total_text(total, len(rows)))


class PHONG_APPROX_OT_choose_methods(bpy.types.Operator):
    """For every Phong Approx material, the cheapest method whose predicted worst error at its n is
    within the budget (Max Error, Target of the Phong Approx panel); applied in one undo step"""

    bl_idname = "phong_approx.choose_methods"
    bl_label = "Choose Methods for This Scene"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if context.scene is None or not scene_materials():
            cls.poll_message_set("No Phong Approx material in the file")
            return False
        return True

    def _plan(self, context):
        try:
            return scene_plan(context.scene)
        except (advice.AdviceError, ValueError) as e:
            self.report({"ERROR"}, f"Choose Methods: {e} (Phong Approx panel, Max Error / Target); nothing changed")
            return None

    def invoke(self, context, _event):
        if self._plan(context) is None:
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
        rows, unit, total, target, max_error = got
        by_name = {m.name: m for m in scene_materials()}  # the file's own, never a library's namesake
        changed = 0
        for r in rows:
            if r["after"] is not None and r["after"] != r["before"]:
                materials.set_method(by_name[r["material"]], r["after"])
                changed += 1
        _store(context.scene.phong_approx_advice, *got)
        kept = [r["material"] for r in rows if r["after"] is None]
        msg = f"Choose Methods: {changed} of {len(rows)} material(s) switched (max error {max_error:g}, {target})"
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
    col.operator(PHONG_APPROX_OT_choose_methods.bl_idname, icon="CHECKMARK")
    if len(s.rows):
        box = layout.box()
        draw_rows(box, stored_rows(s), s.done_unit, stored_total(s), s.done_target, s.done_max_error)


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
