"""`phong-approx cost --gpu-isa`: what each method costs in NVIDIA's instruction set (SASS), no GPU needed.

For each method the CUDA export's function is wrapped in a one-line kernel (``out[i] = f(t[i], n[i])``)
and compiled by NVIDIA's nvcc (from its PyPI wheels) for every target, in both maths modes
(``fast_math``: ``-use_fast_math``, the semantics shader compilers use for ``pow``; ``ieee``: CUDA's
accurate ``powf``/``log2f``). ``cuobjdump -sass`` gives the SASS; the harness kernel's own index, load and
store instructions (the same kernel around ``t[i] + n[i]``, less its one FADD) are subtracted opcode
by opcode, so what remains is the function's own code. Counts are static (every instruction of the
function once, both sides of a branch).

``cycles`` is a throughput model per warp on one SM sub-partition (SMSP, a quarter of an SM, one
warp-instruction issued per clock): the bottleneck over the issue slots (one per instruction) and each
pipe, a pipe taking 32 / (its results per clock per SM / 4) clocks per warp-instruction. The rates are
NVIDIA's published ones: *CUDA C++ Programming Guide*, "Arithmetic Instructions", table "Throughput of
Native Arithmetic Instructions (Number of Results per Clock Cycle per Multiprocessor)": 32-bit
floating-point add/multiply/multiply-add 64 (7.5, 8.0) or 128 (8.6, 8.9, 9.0, and later); reciprocal,
rsqrt, log2, exp2, sine, cosine (MUFU) 16; 32-bit integer add/multiply-add/shift/logic and compare,
minimum, maximum 64; "all other type conversions" 16. Integer and compare/select instructions share
one pipe (the ALU), as they do on these GPUs. It is a model of peak throughput (all pipes busy, no
latency or memory stalls), the figure that decides when many warps evaluate a highlight.
"""

from __future__ import annotations

import collections
import re
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from ..shader_export import common, cuda, cuda_tools

MODES = tuple(cuda_tools.MODES)

# results per clock per SM, by compute capability (table cited in the module doc)
FP32_RATE = {75: 64, 80: 64, 86: 128, 87: 128, 88: 128, 89: 128, 90: 128}
OTHER_RATES = {"mufu": 16, "alu": 64, "conversion": 16}
LATER_FP32_RATE = 128  # 10.x and 12.x: as 9.0

# SASS opcodes (without modifiers) by class
CLASSES = {
    "fp32": {"FADD", "FMUL", "FFMA", "FADD32I", "FMUL32I", "FFMA32I", "FSWZADD"},
    "mufu": {"MUFU"},
    "integer": {"IADD3", "IADD", "IADD32I", "IMAD", "IMUL", "LEA", "LOP3", "LOP", "LOP32I", "SHF", "SHL", "SHR",
                "IABS", "BMSK", "SGXT", "PRMT", "FLO", "POPC", "BREV", "ISCADD", "IDP", "VIADD"},
    "compare_select": {"FSETP", "FSEL", "FMNMX", "FSET", "ISETP", "SEL", "IMNMX", "VIMNMX", "PLOP3", "FCHK",
                       "P2R", "R2P", "FMNMX3"},
    "conversion": {"F2I", "I2F", "F2F", "FRND", "I2FP", "F2IP"},
    "branches": {"BRA", "BRX", "BSSY", "BSYNC", "CALL", "RET", "JMP", "JMX", "BREAK", "WARPSYNC", "BMOV"},
}
# the kernel's thread index, parameter, load and store instructions: never the function's
INDEX_LOAD_STORE = {"S2R", "S2UR", "CS2R", "ULDC", "LDC", "LDG", "STG", "EXIT"}
PIPE_OF = {"fp32": "fp32", "mufu": "mufu", "integer": "alu", "compare_select": "alu", "conversion": "conversion"}

_LINE = re.compile(r"^\s*/\*([0-9a-f]+)\*/\s+(.*?)\s*;")
_PRED = re.compile(r"^@!?U?P[T0-9]+\s+")


def targets() -> list[str]:
    """sm_75, sm_86, sm_89, sm_90 and the newer ones this nvcc compiles for (one per major line)."""
    have = cuda_tools.nvcc_archs()
    newer = [a for a in have if int(a[3:]) in (100, 120)]
    return [a for a in cuda_tools.TARGETS if a in have] + newer


def kernel_name(fn: str) -> str:
    return f"phong_isa_{fn}"


def kernels_source(methods) -> str:
    body = "{{ const int i = blockIdx.x * blockDim.x + threadIdx.x; out[i] = {expr}; }}"
    head = 'extern "C" __global__ void {k}(const float* __restrict__ t, const float* __restrict__ n, float* __restrict__ out)'
    src = [cuda.export(methods, dict.fromkeys((m.id for m in methods), None))]
    for m in methods:
        fn = common.function_name(m.id)
        src.append(head.format(k=kernel_name(fn)) + body.format(expr=f"{fn}(t[i], n[i])"))
    src.append(head.format(k=kernel_name("harness")) + body.format(expr="t[i] + n[i]"))
    return "\n".join(src) + "\n"


def parse_sass(text: str) -> dict[str, dict[str, list[str]]]:
    """{arch: {function: [opcode with modifiers, ...]}} from ``cuobjdump -sass``; NOPs and the
    self-branch padding after EXIT left out (never executed)."""
    out: dict = {}
    arch = fn = None
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("arch = "):
            arch = s.split("=", 1)[1].strip()
            out.setdefault(arch, {})
        elif s.startswith("Function : "):
            fn = s.split(":", 1)[1].strip()
            out[arch][fn] = []
        elif fn and (m := _LINE.match(line)):
            addr, ins = int(m.group(1), 16), _PRED.sub("", m.group(2))
            parts = ins.split()
            op = parts[0]
            if op == "NOP" or (op == "BRA" and len(parts) > 1 and parts[1].startswith("0x")
                               and int(parts[1].rstrip(";"), 16) == addr):
                continue
            out[arch][fn].append(op)
    return out


def base(op: str) -> str:
    return op.split(".")[0]


def classify(op_counts: collections.Counter) -> dict[str, int]:
    row = {"instructions": sum(op_counts.values())}
    for cls, names in CLASSES.items():
        row[cls] = sum(c for o, c in op_counts.items() if o in names)
    row["other"] = row["instructions"] - sum(row[c] for c in CLASSES)
    return row


def cycles(row: dict, arch: str) -> tuple[float, str]:
    """(cycles per warp on one SMSP, the bottleneck): max over issue slots and pipes (module doc)."""
    cc = int(arch[3:])
    rates = {"fp32": FP32_RATE.get(cc, LATER_FP32_RATE), **OTHER_RATES}
    load = collections.Counter()
    for cls, pipe in PIPE_OF.items():
        load[pipe] += row[cls] * 32.0 / (rates[pipe] / 4.0)
    best, what = float(row["instructions"]), "issue"
    for pipe, c in sorted(load.items()):
        if c > best:
            best, what = c, pipe
    return best, what


def function_counts(kernel_ops: list[str], harness_ops: list[str]) -> tuple[collections.Counter, int]:
    """The function's own opcodes: the kernel's less its index/load/store instructions and less the
    rest of the harness (its address arithmetic; the harness without its one FADD), opcode by opcode;
    and how many of those harness instructions the kernel did not have under the same opcode (0 when
    the compiler built both kernels' addresses alike)."""
    def ops(seq):
        return collections.Counter(b for b in map(base, seq) if b not in INDEX_LOAD_STORE)

    skeleton = ops(harness_ops)
    skeleton["FADD"] -= 1
    kernel = ops(kernel_ops)
    return kernel - skeleton, sum((skeleton - kernel).values())


def function_row(kernel_ops: list[str], harness_ops: list[str], arch: str) -> dict:
    """Counts by class, cycles and opcodes of one function. When the kernel's address arithmetic
    differs from the harness's (``skeleton_unmatched`` > 0: e.g. LEA where the harness has IMAD.WIDE),
    the unmatched instructions are taken off the integer count and the total, so that the total is
    always the kernel's less the harness's."""
    ops, unmatched = function_counts(kernel_ops, harness_ops)
    row = classify(ops)
    take = min(unmatched, row["integer"])
    row["integer"] -= take
    row["other"] -= unmatched - take
    row["instructions"] -= unmatched
    row["cycles"], row["bottleneck"] = cycles(row, arch)
    row["opcodes"] = dict(sorted(ops.items()))
    row["skeleton_unmatched"] = unmatched
    return row


def measure(methods, archs=None, modes=MODES) -> dict:
    """``{"targets", "modes", "nvcc", "methods": {id: {arch: {mode: row}}}}`` (rows: module doc)."""
    archs = list(archs or targets())
    modes = tuple(modes)
    src = kernels_source(methods)
    with tempfile.TemporaryDirectory(prefix="phong-sass-") as d:
        def one(mode):
            return mode, parse_sass(cuda_tools.sass(cuda_tools.fatbin(src, archs, mode, Path(d) / f"{mode}.fatbin")))

        with ThreadPoolExecutor(len(modes)) as pool:
            parsed = dict(pool.map(one, modes))
    res: dict = {}
    for m in methods:
        k = kernel_name(common.function_name(m.id))
        res[m.id] = {}
        for arch in archs:
            res[m.id][arch] = {}
            for mode in modes:
                fns = parsed[mode][arch]
                res[m.id][arch][mode] = function_row(fns[k], fns[kernel_name("harness")], arch)
    version = cuda_tools.run([str(cuda_tools.bin_dir() / "nvcc"), "--version"], "nvcc --version").stdout
    release = next((x.strip() for x in version.splitlines() if "release" in x), version.strip())
    return {"targets": archs, "modes": list(modes), "nvcc": release,
            "flags": {mode: ["-O3", *cuda_tools.MODES[mode]] for mode in modes}, "methods": res}
