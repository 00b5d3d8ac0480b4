"""The numbers Blender's and POV-Ray's sides of the comparison agree on, one definition each (no bpy).

* :data:`PASSES`: the shading passes compared (the full colour and the highlight alone), and
  :data:`ID_PASS`, which object each pixel shows (the coverage comparison, not a shading pass);
* :data:`N_MIN`: the exponent's clamp, n ← max(n, 2^-10) (exact in float32): the node groups apply
  it (so n ≤ 0 gives a finite highlight), and the SDL and the predicted error apply the same;
* :data:`FAIL_THRESHOLD`: a pixel fails when any channel is off by more than this, in
  ``fail_fraction`` and in the coverage comparison's shading part.

And :func:`material_id`, the id a material has in Cycles' "matid" pass and in the scene document
(from its name: the same in the extraction and the render, whatever other materials exist).
"""

from __future__ import annotations

import zlib

PASSES = ("beauty", "specular")
ID_PASS = "id"
N_MIN = 2.0**-10
FAIL_THRESHOLD = 0.01

MATERIAL_ID_BITS = 23  # the ids are exact in the float32 AOV (24-bit mantissa)
DEFAULT_MATERIAL_KEY = "\x00default"  # the scene document's key of an empty slot's default material


def material_id(name: str | None) -> int:
    """The id of the material named ``name`` (None: the default material of an empty slot), 1 … 2^23."""
    key = DEFAULT_MATERIAL_KEY if name is None else str(name)
    return (zlib.crc32(key.encode("utf-8", "surrogatepass")) & ((1 << MATERIAL_ID_BITS) - 1)) + 1
