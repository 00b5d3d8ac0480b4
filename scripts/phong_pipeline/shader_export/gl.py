"""The GLSL export on a real GL implementation, headless: moderngl over EGL, compute shaders.

Without a GPU this is Mesa's llvmpipe (Debian ``libegl1`` + ``libgl1-mesa-dri``); on a machine with
one, the same code runs on it. :func:`evaluate` runs a function over given float32 inputs (the
numbers check); :class:`TimedKernel` measures ns per evaluation (the cost benchmark). A dispatch is
limited to 65,535 groups per dimension, so work is laid out in two dimensions.
"""

from __future__ import annotations

import time

import numpy as np

from . import common, glsl

LOCAL = 64
MAX_GROUPS = 65535


class GLError(RuntimeError):
    """No GL 4.3 context (compute shaders) could be made, or a shader did not compile."""


def context():
    try:
        import moderngl

        return moderngl.create_standalone_context(backend="egl", require=430)
    except Exception as e:  # moderngl raises plain Exceptions for a missing EGL/driver
        raise GLError(f"no headless GL 4.3 context through EGL ({e}); install Debian's libegl1 and "
                      "libgl1-mesa-dri (scripts/setup.sh does) and PyPI moderngl (requirements.lock)") from None


def renderer(ctx) -> str:
    return f"{ctx.info['GL_RENDERER']} ({ctx.info['GL_VERSION']})"


def _groups(invocations: int) -> tuple[int, int]:
    groups = -(-invocations // LOCAL)
    gy = -(-groups // MAX_GROUPS)
    gx = -(-groups // gy)
    return gx, gy


def _compile(ctx, source: str):
    try:
        return ctx.compute_shader(source)
    except Exception as e:
        raise GLError(f"the GL driver rejected a compute shader: {e}") from None


EVAL_MAIN = """
layout(local_size_x = {local}) in;
layout(std430, binding = 0) readonly buffer InT {{ float t_in[]; }};
layout(std430, binding = 1) readonly buffer InN {{ float n_in[]; }};
layout(std430, binding = 2) writeonly buffer Out {{ float v_out[]; }};
uniform uint count;
void main()
{{
    uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * {local}u;
    if (i < count) v_out[i] = {call}(t_in[i], n_in[i]);
}}
"""


def evaluate(ctx, functions: str, call: str, t, n) -> np.ndarray:
    """``call(t, n)`` from the GLSL source ``functions`` at every float32 pair, on the GL device."""
    t = np.ascontiguousarray(t, dtype=np.float32).ravel()
    n = np.ascontiguousarray(n, dtype=np.float32).ravel()
    src = "#version 430\n" + functions + EVAL_MAIN.format(local=LOCAL, call=call)
    cs = _compile(ctx, src)
    bt, bn = ctx.buffer(t.tobytes()), ctx.buffer(n.tobytes())
    bo = ctx.buffer(reserve=t.nbytes)
    try:
        bt.bind_to_storage_buffer(0)
        bn.bind_to_storage_buffer(1)
        bo.bind_to_storage_buffer(2)
        cs["count"] = t.size
        cs.run(*_groups(t.size))
        ctx.finish()
        return np.frombuffer(bo.read(), dtype=np.float32).copy()
    finally:
        for b in (bt, bn, bo):
            b.release()
        cs.release()


def evaluate_methods(ctx, methods, t, n, max_errors=None) -> dict[str, np.ndarray]:
    """Every method's exported GLSL function at float32 (t, n)."""
    methods = common.resolve(methods)
    src = glsl.export(methods, max_errors or dict.fromkeys((m.id for m in methods), None))
    return {m.id: evaluate(ctx, src, common.function_name(m.id), t, n) for m in methods}


# Each invocation evaluates PER_INVOCATION points: its own n (log-spaced over [1, 1000], as materials
# differ between pixels) and cosines stepping through [0.5, 1] (the lit part of a highlight). The
# harness adds, per evaluation, the cosine's step (an add, a fract, a multiply-add) and the sum's add,
# the same for every method; `phong-approx cost` times it alone as ``glsl_harness_ns``.
TIME_MAIN = """
layout(local_size_x = {local}) in;
layout(std430, binding = 0) writeonly buffer Out {{ float v_out[]; }};
uniform float dt;
void main()
{{
    uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * {local}u;
    float k = float(i & 1023u);
    float n = exp2(k * (9.965784 / 1023.0));
    float c = 0.5 + float(i % 977u) * (0.5 / 977.0);
    float acc = 0.0;
    for (int j = 0; j < {per}; ++j) {{
        acc += {call}(c, n);
        c = fract(c + dt) * 0.5 + 0.5;
    }}
    v_out[i] = acc;
}}
"""
PER_INVOCATION = 64


class TimedKernel:
    """``call`` over at least ``evaluations`` points in one dispatch; :meth:`run` gives ns per evaluation."""

    def __init__(self, ctx, functions: str, call: str, evaluations: int):
        self.ctx, self.call = ctx, call
        invocations = max(LOCAL, -(-evaluations // PER_INVOCATION))
        self.groups = _groups(invocations)
        self.evaluations = self.groups[0] * self.groups[1] * LOCAL * PER_INVOCATION
        src = "#version 430\n" + functions + TIME_MAIN.format(local=LOCAL, per=PER_INVOCATION, call=call)
        self.cs = _compile(ctx, src)
        self.cs["dt"] = 0.0137
        self.out = ctx.buffer(reserve=4 * self.groups[0] * self.groups[1] * LOCAL)
        self.run()  # warm-up: the driver finishes compiling on first use

    def run(self) -> float:
        self.out.bind_to_storage_buffer(0)
        t0 = time.perf_counter()
        self.cs.run(*self.groups)
        self.ctx.finish()
        return (time.perf_counter() - t0) * 1e9 / self.evaluations

    def check(self) -> None:
        if not np.all(np.isfinite(np.frombuffer(self.out.read(), dtype=np.float32))):
            raise GLError(f"{self.call}: the timed kernel produced a non-finite sum")

    def release(self) -> None:
        self.out.release()
        self.cs.release()


# --- SPIR-V (e.g. the HLSL export compiled by glslang) through GL_ARB_gl_spirv -----------------

HLSL_EVAL_MAIN = """
[[vk::binding(0)]] StructuredBuffer<float> t_in;
[[vk::binding(1)]] StructuredBuffer<float> n_in;
[[vk::binding(2)]] RWStructuredBuffer<float> v_out;
[numthreads({local}, 1, 1)]
void main(uint3 id : SV_DispatchThreadID)
{{
    v_out[id.x] = {call}(t_in[id.x], n_in[id.x]);
}}
"""


def _gl_functions():
    """The few GL 4.6 / ARB_gl_spirv entry points moderngl does not wrap, from EGL."""
    import ctypes

    egl = ctypes.CDLL("libEGL.so.1")
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    u, i, vp = ctypes.c_uint, ctypes.c_int, ctypes.c_void_p
    sig = {
        "glCreateShader": (u, u), "glShaderBinary": (None, i, ctypes.POINTER(u), u, vp, i),
        "glSpecializeShaderARB": (None, u, ctypes.c_char_p, u, vp, vp),
        "glGetShaderiv": (None, u, u, ctypes.POINTER(i)), "glGetShaderInfoLog": (None, u, i, vp, ctypes.c_char_p),
        "glCreateProgram": (u,), "glAttachShader": (None, u, u), "glLinkProgram": (None, u),
        "glGetProgramiv": (None, u, u, ctypes.POINTER(i)), "glUseProgram": (None, u),
        "glDispatchCompute": (None, u, u, u), "glMemoryBarrier": (None, u),
        "glDeleteShader": (None, u), "glDeleteProgram": (None, u),
    }
    out = {}
    for name, (res, *args) in sig.items():
        p = egl.eglGetProcAddress(name.encode())
        if not p:
            raise GLError(f"the GL driver has no {name}")
        out[name] = ctypes.CFUNCTYPE(res, *args)(p)
    return out


def evaluate_spirv(ctx, spirv: bytes, t, n) -> np.ndarray:
    """Run a SPIR-V compute module (entry ``main``, local size LOCAL; float buffers at bindings 0 = t,
    1 = n, 2 = result) on the GL device through GL_ARB_gl_spirv, at every float32 pair."""
    import ctypes

    if "GL_ARB_gl_spirv" not in ctx.extensions:
        raise GLError(f"{renderer(ctx)} does not load SPIR-V (no GL_ARB_gl_spirv)")
    f = _gl_functions()
    t = np.ascontiguousarray(t, dtype=np.float32).ravel()
    n = np.ascontiguousarray(n, dtype=np.float32).ravel()
    groups = -(-t.size // LOCAL)
    if groups > MAX_GROUPS:
        raise ValueError(f"at most {MAX_GROUPS * LOCAL} points per call")
    pad = groups * LOCAL - t.size
    tp, np_ = np.pad(t, (0, pad), constant_values=1.0), np.pad(n, (0, pad), constant_values=1.0)
    status = ctypes.c_int()
    sh = f["glCreateShader"](0x91B9)  # GL_COMPUTE_SHADER
    f["glShaderBinary"](1, (ctypes.c_uint * 1)(sh), 0x9551, spirv, len(spirv))  # SHADER_BINARY_FORMAT_SPIR_V
    f["glSpecializeShaderARB"](sh, b"main", 0, None, None)
    f["glGetShaderiv"](sh, 0x8B81, ctypes.byref(status))  # GL_COMPILE_STATUS
    if not status.value:
        log = ctypes.create_string_buffer(4096)
        f["glGetShaderInfoLog"](sh, 4096, None, log)
        f["glDeleteShader"](sh)
        raise GLError(f"the GL driver rejected the SPIR-V module: {log.value.decode(errors='replace')}")
    prog = f["glCreateProgram"]()
    f["glAttachShader"](prog, sh)
    f["glLinkProgram"](prog)
    f["glGetProgramiv"](prog, 0x8B82, ctypes.byref(status))  # GL_LINK_STATUS
    bufs = [ctx.buffer(tp.tobytes()), ctx.buffer(np_.tobytes()), ctx.buffer(reserve=tp.nbytes)]
    try:
        if not status.value:
            raise GLError("the GL driver could not link the SPIR-V module")
        for k, b in enumerate(bufs):
            b.bind_to_storage_buffer(k)
        f["glUseProgram"](prog)
        f["glDispatchCompute"](groups, 1, 1)
        f["glMemoryBarrier"](0xFFFFFFFF)
        f["glUseProgram"](0)
        ctx.finish()
        return np.frombuffer(bufs[2].read(), dtype=np.float32)[: t.size].copy()
    finally:
        for b in bufs:
            b.release()
        f["glDeleteProgram"](prog)
        f["glDeleteShader"](sh)
