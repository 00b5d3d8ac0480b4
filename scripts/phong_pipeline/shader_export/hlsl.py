"""HLSL export: the GLSL functions in HLSL spelling (``fmod``, ``asfloat``), e.g. for D3D or Slang.

Checked with glslang's HLSL front end (``glslangValidator -D``) down to SPIR-V.
"""

from __future__ import annotations

from . import clike, glsl

HELPERS = dict(glsl.HELPERS)
HELPERS["pow"] = (glsl.POW.replace("uintBitsToFloat(0x7f800000u)", "asfloat(0x7f800000u)")
                  .replace("mod(b, 2.0)", "fmod(b, 2.0)"))

DIALECT = clike.Dialect(
    lang="hlsl", ops={**glsl.OPS, "clamp": "saturate({0})"}, helpers=HELPERS, plain=dict(glsl.PLAIN), guard="PHONG_APPROX_HLSL",
    notes=("HLSL (Shader Model 5 and later); include it in your shader.",),
)


def export(methods=None, max_errors=None, safe=True) -> str:
    return clike.file_source(DIALECT, methods, max_errors, safe)
