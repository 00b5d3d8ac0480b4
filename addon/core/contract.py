"""The numbers Blender's and POV-Ray's sides of the comparison agree on, one definition each (no bpy).

* :data:`PASSES`: the shading passes compared (the full colour and the highlight alone), and
  :data:`ID_PASS`, which object each pixel shows (the coverage comparison, not a shading pass);
* :data:`N_MIN`: the exponent's clamp, n ← max(n, 2^-10) (exact in float32): the node groups apply
  it (so n ≤ 0 gives a finite highlight), and the SDL and the predicted error apply the same;
* :data:`FAIL_THRESHOLD`: a pixel fails when any channel is off by more than this, in
  ``fail_fraction`` and in the coverage comparison's shading part.
"""

from __future__ import annotations

PASSES = ("beauty", "specular")
ID_PASS = "id"
N_MIN = 2.0**-10
FAIL_THRESHOLD = 0.01
