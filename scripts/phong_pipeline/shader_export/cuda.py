"""CUDA export: ``__host__ __device__`` functions ``float phong_approx_<id>(float cos_gamma, float n)``.

The C export's functions and helpers (the same float maths, the same safe semantics), each marked
``__host__ __device__`` under nvcc (``PHONG_APPROX_FN``), and plain ``static inline`` in a host C++
compiler, so one header serves a kernel and the host code that checks it. ``fma`` ops stay
``a * b + c``: on the device nvcc contracts it into one FFMA (its default ``--fmad=true``), on the host
it rounds twice as numpy does. Under ``-use_fast_math`` ``log2f``/``exp2f``/``powf`` become the MUFU
approximations (``phong-approx cost --gpu-isa`` measures both modes).
"""

from __future__ import annotations

from dataclasses import replace

from . import c, clike

FN = "PHONG_APPROX_FN "

HEAD = """#include <math.h>
#if defined(__CUDACC__)
#define PHONG_APPROX_FN __host__ __device__ static inline
#else
#define PHONG_APPROX_FN static inline
#endif"""

DIALECT = replace(
    c.DIALECT,
    lang="cuda",
    helpers={op: src.replace("static inline ", FN, 1) for op, src in c.HELPERS.items()},
    fn_prefix=FN,
    file_head=HEAD,
    guard="PHONG_APPROX_CUH",
    notes=("CUDA (nvcc, any sm_75 and later; -use_fast_math or not) and host C++: #include it in a .cu or .cpp.",
           "fma ops are written a * b + c: one FFMA on the device (nvcc's --fmad=true), numpy's rounding on the host."),
)


def export(methods=None, max_errors=None, safe=True) -> str:
    return clike.file_source(DIALECT, methods, max_errors, safe)
