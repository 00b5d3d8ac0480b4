"""NVIDIA's compiler from its PyPI wheels (``nvidia-cuda-nvcc`` and friends, pinned in requirements.lock):
``nvcc``, ``cuobjdump``; no GPU is needed to compile or to read the SASS.

The wheels put the tools under ``site-packages/nvidia/cu13/bin``; :func:`bin_dir` finds them there
(or ``$PHONG_APPROX_CUDA_BIN``). :func:`host_eval` runs the CUDA export's functions on the host, compiled
either as plain C++ (``g++``) or by ``nvcc`` as ``__host__`` code.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from . import common, cuda
from .tools import ToolError, float32_inputs, run, run_evaluator

WHEELS = "nvidia-cuda-nvcc nvidia-nvvm nvidia-cuda-crt nvidia-cuda-runtime nvidia-cuda-cuobjdump nvidia-cuda-nvdisasm"
# the CUDA export's contract: these targets, both maths modes (gpu_isa measures the same)
TARGETS = ("sm_75", "sm_86", "sm_89", "sm_90")
MODES = {"fast_math": ("-use_fast_math",), "ieee": ()}


def bin_dir() -> Path:
    env = os.environ.get("PHONG_APPROX_CUDA_BIN")
    if env:
        cands = [Path(env)]
    else:
        try:
            import nvidia
        except ImportError:
            nvidia = None
        cands = [Path(p) / "cu13" / "bin" for p in getattr(nvidia, "__path__", [])]
    for c in cands:
        if (c / "nvcc").is_file() and (c / "cuobjdump").is_file():
            return c
    raise ToolError(f"NVIDIA's nvcc and cuobjdump were not found (looked in {', '.join(map(str, cands)) or 'no nvidia package'}): "
                    f"install the pinned wheels {WHEELS} into this venv (scripts/setup.sh does; "
                    "or pip install 'phong-approx[gpu]')")


def nvcc_archs() -> list[str]:
    """The sm_XX targets this nvcc can compile for (``--list-gpu-arch``), oldest first."""
    p = run([str(bin_dir() / "nvcc"), "--list-gpu-arch"], "nvcc --list-gpu-arch")
    archs = {int(s.split("_")[1]) for s in p.stdout.split() if s.startswith("compute_") and s.split("_")[1].isdigit()}
    return [f"sm_{a}" for a in sorted(archs)]


def host_compiler() -> str:
    path = shutil.which("g++")
    if path is None:
        raise ToolError("g++ is not on PATH (nvcc needs it as its host compiler): install Debian's g++ (scripts/setup.sh does)")
    return path


def nvcc(args, what: str, timeout=600) -> subprocess.CompletedProcess:
    host_compiler()
    return run([str(bin_dir() / "nvcc"), "-ccbin", host_compiler(), *args], what, timeout=timeout)


def fatbin(source: str, archs, mode: str, out: Path) -> Path:
    """``source`` (a .cu) compiled to SASS for every ``sm_XX`` in ``archs`` in one fat binary."""
    src = out.with_suffix(".cu")
    src.write_text(source)
    gencode = [a for arch in archs for a in ("-gencode", f"arch=compute_{arch[3:]},code={arch}")]
    nvcc(["-fatbin", "-O3", "-Werror", "all-warnings", *MODES[mode], *gencode, "-o", str(out), str(src)],
         f"nvcc {' '.join(MODES[mode])} for {', '.join(archs)}")
    return out


def sass(binary: Path) -> str:
    return run([str(bin_dir() / "cuobjdump"), "-sass", str(binary)], f"cuobjdump -sass {binary.name}").stdout


def _host_main(methods) -> str:
    # reuses the C evaluator's stdin/stdout protocol: count, t[], n[] in; each method's out[] back
    from .tools import c_eval_main

    return "#include <stdlib.h>\n" + c_eval_main(methods).replace("malloc(", "(float *)malloc(")


def host_eval(methods, t, n, compiler: str = "g++") -> dict[str, np.ndarray]:
    """The CUDA export's functions run on the host: ``compiler`` "g++" (plain C++17) or "nvcc" (a .cu,
    the functions as ``__host__`` code, nvcc's host pass)."""
    methods = common.resolve(methods)
    t, n = float32_inputs(t, n)
    src = cuda.export(methods, dict.fromkeys((m.id for m in methods), None)) + _host_main(methods)
    with tempfile.TemporaryDirectory(prefix="phong-cuda-") as d:
        exe = Path(d) / "eval"
        if compiler == "g++":
            (Path(d) / "eval.cpp").write_text(src)
            run([host_compiler(), "-std=c++17", "-O2", "-Wall", "-Werror", "-o", str(exe), str(Path(d) / "eval.cpp")],
                "g++ on the CUDA export")
        elif compiler == "nvcc":
            (Path(d) / "eval.cu").write_text(src)
            nvcc(["-O2", "-Werror", "all-warnings", "-o", str(exe), str(Path(d) / "eval.cu")], "nvcc (host) on the CUDA export")
        else:
            raise ValueError(compiler)
        return run_evaluator(exe, methods, t, n, f"CUDA host ({compiler})")
