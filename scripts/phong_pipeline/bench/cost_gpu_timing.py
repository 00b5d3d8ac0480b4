"""Real GPU timing for `phong-approx cost`, when this machine has a CUDA device (a driver and a GPU).

Every method's CUDA function in a timing kernel: each thread evaluates it ``PER_THREAD`` times on
inputs made from its index (cos γ in [0.5, 1), n log-spaced over [1, 1024]: no memory traffic but
one store per thread, so the kernel measures the function, not the bus) and stores the sum. A harness
kernel with ``cos_gamma + n`` in place of the function times the rest. ns per evaluation over
``elements`` ≥ 2^24 evaluations, from CUDA events around each launch, median of the repeats,
round-robin over the methods; ``ratio_to_exact`` divides by exact's.

The driver API is called through ctypes (``libcuda.so.1``, the driver's own library: no extra
package). The kernels are compiled by the same nvcc as ``cost --gpu-isa`` into one fat binary for
the device's compute capability. Without a driver or a device :func:`measure` returns
``(None, reason)``; the tests compile :func:`timing_source` for every target either way.
"""

from __future__ import annotations

import ctypes
import statistics
import tempfile
from pathlib import Path

from ..shader_export import common, cuda, cuda_tools

PER_THREAD = 64
BLOCK = 256
ELEMENTS = 1 << 24


def kernel_name(fn: str) -> str:
    return f"phong_time_{fn}"


def timing_source(methods) -> str:
    src = [cuda.export(methods, dict.fromkeys((m.id for m in methods), None))]
    fns = [common.function_name(m.id) for m in methods] + ["harness"]
    for fn in fns:
        expr = "cos_gamma + n" if fn == "harness" else f"{fn}(cos_gamma, n)"
        src.append(f'''extern "C" __global__ void {kernel_name(fn)}(float* __restrict__ out)
{{
    const unsigned i = blockIdx.x * blockDim.x + threadIdx.x;
    float acc = 0.0f;
    for (unsigned k = 0; k < {PER_THREAD}u; ++k) {{
        const unsigned j = i * {PER_THREAD}u + k;
        const float cos_gamma = 0.5f + (float)(j & 4095u) * (0.5f / 4096.0f);
        const float n = exp2f((float)((j >> 12) & 1023u) * (10.0f / 1024.0f));
        acc += {expr};
    }}
    out[i] = acc;
}}''')
    return "\n".join(src) + "\n"


class _Cuda:
    """The few driver-API calls the timing needs; every non-zero status raises with its name."""

    def __init__(self):
        self.lib = ctypes.CDLL("libcuda.so.1")

    def __call__(self, name, *args):
        status = getattr(self.lib, name)(*args)
        if status != 0:
            msg = ctypes.c_char_p()
            self.lib.cuGetErrorName(status, ctypes.byref(msg))
            raise RuntimeError(f"{name}: {msg.value.decode() if msg.value else status}")


def device() -> tuple[_Cuda | None, str]:
    """(the driver, "sm_XX") of device 0, or (None, the reason there is no timing)."""
    try:
        cu = _Cuda()
    except OSError as e:
        return None, f"no CUDA driver on this machine (libcuda.so.1: {e})"
    try:
        cu("cuInit", 0)
        count = ctypes.c_int()
        cu("cuDeviceGetCount", ctypes.byref(count))
        if count.value < 1:
            return None, "the CUDA driver reports no device"
        major, minor = ctypes.c_int(), ctypes.c_int()
        cu("cuDeviceGetAttribute", ctypes.byref(major), 75, 0)  # CU_DEVICE_ATTRIBUTE_COMPUTE_CAPABILITY_MAJOR
        cu("cuDeviceGetAttribute", ctypes.byref(minor), 76, 0)  # ..._MINOR
    except RuntimeError as e:
        return None, f"no usable CUDA device ({e})"
    return cu, f"sm_{major.value}{minor.value}"


def measure(methods, mode: str, repeats: int = 7, elements: int = ELEMENTS):
    """({"device", "mode", "elements", "methods": {id: {"ns", "repeats", "ratio_to_exact"}}, "harness_ns"},
    None) on a CUDA device; (None, reason) without one."""
    cu, arch = device()
    if cu is None:
        return None, arch
    threads = max(elements // PER_THREAD, BLOCK) // BLOCK * BLOCK
    evals = threads * PER_THREAD
    with tempfile.TemporaryDirectory(prefix="phong-time-") as d:
        image = cuda_tools.fatbin(timing_source(methods), [arch], mode, Path(d) / "time.fatbin").read_bytes()
    ctx, mod, buf = ctypes.c_void_p(), ctypes.c_void_p(), ctypes.c_uint64()
    dev = ctypes.c_int()
    cu("cuDeviceGet", ctypes.byref(dev), 0)
    cu("cuCtxCreate_v2", ctypes.byref(ctx), 0, dev)
    try:
        cu("cuModuleLoadData", ctypes.byref(mod), ctypes.c_char_p(image))
        cu("cuMemAlloc_v2", ctypes.byref(buf), ctypes.c_size_t(threads * 4))
        start, stop = ctypes.c_void_p(), ctypes.c_void_p()
        cu("cuEventCreate", ctypes.byref(start), 0)
        cu("cuEventCreate", ctypes.byref(stop), 0)
        names = [common.function_name(m.id) for m in methods] + ["harness"]
        funcs = {}
        for fn in names:
            f = ctypes.c_void_p()
            cu("cuModuleGetFunction", ctypes.byref(f), mod, kernel_name(fn).encode())
            funcs[fn] = f
        arg = ctypes.c_uint64(buf.value)
        params = (ctypes.c_void_p * 1)(ctypes.cast(ctypes.byref(arg), ctypes.c_void_p))
        times = {fn: [] for fn in names}
        for rep in range(repeats + 1):  # the first round warms up (module load, clocks): not kept
            for fn in names:
                cu("cuEventRecord", start, None)
                cu("cuLaunchKernel", funcs[fn], threads // BLOCK, 1, 1, BLOCK, 1, 1, 0, None, params, None)
                cu("cuEventRecord", stop, None)
                cu("cuEventSynchronize", stop)
                ms = ctypes.c_float()
                cu("cuEventElapsedTime", ctypes.byref(ms), start, stop)
                if rep:
                    times[fn].append(ms.value * 1e6 / evals)
        cu("cuMemFree_v2", buf)
    finally:
        cu("cuCtxDestroy_v2", ctx)
    med = {fn: statistics.median(v) for fn, v in times.items()}
    ex = med[names[0]] if methods[0].id == "exact" else None
    return {"device": arch, "mode": mode, "elements": evals, "harness_ns": med["harness"],
            "methods": {m.id: {"ns": med[fn], "repeats": times[fn], "ratio_to_exact": med[fn] / ex if ex else None}
                        for m, fn in zip(methods, names, strict=False)}}, None
