"""Names of the comparison render's AOVs: one Cycles image for several methods (no bpy here).

Written by ``phong_approx.blender.comparison`` (the pipeline's comparison material) and read back
by the pipeline's EXR splitter (``phong_pipeline.workers.blender``), so both take them from here:

* ``beauty_<method>`` (colour): the method's colour, eq. (1) summed over the lights — except with
  exactly one light, where it is ``base_0`` + ``specular_<method>`` (the shader's own float32 sum,
  redone bit for bit when the EXR is split), so the render writes ``base_0`` once instead: ten
  fewer colour passes for ten methods, whose writing is a large part of the render's CPU time;
* ``base_0`` (colour, one light only): ambient + diffuse of the light, Base in eq. (1);
* ``specular_<method>`` (colour): Σᵢ lightᵢ·phong·S(tᵢ, n)·litᵢ, the highlight alone;
* ``x_<i>`` (value): xᵢ = n·log2(max(cos γᵢ, 2^-100)) of the material's light i, eq. (2);
* ``t_<i>`` (value): tᵢ = cos γᵢ = R·Lᵢ, what the groups are fed (x alone cannot tell the cosines
  ≤ 2^-100 apart, and Romanyuk's S differs there when n < 2);
* ``K_<i>`` (colour): Kᵢ = lightᵢ·(phong·litᵢ), the weight of S in light i's highlight, gated as
  the shader gates it (litᵢ = 0 when the light is behind the surface);
* ``n`` (value): the material's phong_size (the groups clamp it to 2^-10 and above).

Limits of Blender's AOV names (checked with bpy 5.0.1): a view-layer AOV name cannot hold a dot
(``aov.name = "beauty.exact"`` reads back ``"beauty_exact"``, and an AOV Output node naming
``beauty.exact`` then matches no pass), hence ``_`` as the separator; a multilayer EXR channel is
``<view layer>.<pass>.<channel>`` in at most 63 characters (``EXR_TOT_MAXNAME`` = 64 with the
terminating 0), so the comparison render names its view layer :data:`LAYER` and
:func:`comparison_aovs` refuses names that would not fit. Blender writes every pass as its own
EXR part (a colour AOV's channels are R, G, B, A; a value AOV's is X).
"""

from __future__ import annotations

LAYER = "PA"
MAX_CHANNEL_NAME = 63  # Blender's EXR_TOT_MAXNAME (64) minus the terminating 0


def beauty(method_id: str) -> str:
    return f"beauty_{method_id}"


def specular(method_id: str) -> str:
    return f"specular_{method_id}"


def x(i: int) -> str:
    return f"x_{i}"


def t(i: int) -> str:
    return f"t_{i}"


def k(i: int) -> str:
    return f"K_{i}"


def base(i: int) -> str:
    return f"base_{i}"


def beauty_is_derived(n_lights: int) -> bool:
    """True when a comparison render writes ``base_0`` instead of every method's beauty (one light)."""
    return n_lights == 1


N = "n"


def comparison_aovs(method_ids, n_lights: int) -> list[tuple[str, str]]:
    """Every AOV of a comparison render, as (name, "COLOR" | "VALUE"), in a fixed order."""
    out = []
    for m in method_ids:
        if not beauty_is_derived(n_lights):
            out.append((beauty(m), "COLOR"))
        out.append((specular(m), "COLOR"))
    if beauty_is_derived(n_lights):
        out.append((base(0), "COLOR"))
    for i in range(n_lights):
        out += [(x(i), "VALUE"), (t(i), "VALUE"), (k(i), "COLOR")]
    out.append((N, "VALUE"))
    for name, _kind in out:
        if "." in name:
            raise ValueError(f"AOV {name!r}: Blender does not allow a dot in an AOV name")
        longest = f"{LAYER}.{name}.R"  # colour channels are R, G, B, A; a value's is X
        if len(longest) > MAX_CHANNEL_NAME:
            raise ValueError(f"AOV {name!r}: the EXR channel {longest!r} would be longer than Blender's "
                             f"{MAX_CHANNEL_NAME} characters")
    return out
