"""FLIP's viewing conditions and flip_evaluator's threads: what both FLIP paths share.

:mod:`.flip` (FLIP on crops) and :mod:`.flip_kernel` (our kernel, whose self-check compares it with
flip_evaluator) both need FLIP's filter radius and flip_evaluator's OpenMP threads; they are here
so that neither imports the other for them.
"""

from __future__ import annotations

import ctypes
import glob
import math
import os

# FLIP's default pixels per degree: 0.7 m from a 0.7 m wide, 3840-pixel display (FLIP.h, calculatePPD)
PPD = 0.7 * (3840.0 / 0.7) * (math.pi / 180.0)


def radius(ppd: float = PPD) -> int:
    """FLIP's filter radius in pixels: the larger of its spatial and feature filters' (FLIP.h)."""
    spatial = math.ceil(3.0 * math.sqrt(0.04 / (2.0 * math.pi**2)) * ppd)  # largest b of the CSF Gaussians
    feature = math.ceil(3.0 * 0.5 * 0.082 * ppd)  # 3σ, σ = ½·gw·ppd
    return max(spatial, feature)


_GOMP = None


def _gomp():
    """The libgomp the flip_evaluator wheel bundles (False when not found)."""
    global _GOMP
    if _GOMP is None:
        import flip_evaluator

        libs = os.path.join(os.path.dirname(flip_evaluator.__file__), os.pardir, "flip_evaluator.libs")
        found = sorted(glob.glob(os.path.join(libs, "libgomp*.so*")))
        _GOMP = ctypes.CDLL(found[0]) if found else False
    return _GOMP


def set_threads(n: int) -> bool:
    """Threads of FLIP's OpenMP loops in this thread (omp_set_num_threads of the libgomp the
    flip_evaluator wheel bundles); False when that library is not found. Values do not change."""
    if not _gomp():
        return False
    _GOMP.omp_set_num_threads(int(n))
    return True


def threads() -> int | None:
    """FLIP's OpenMP threads in this thread (omp_get_max_threads), None when unknown."""
    return int(_GOMP.omp_get_max_threads()) if _gomp() else None
