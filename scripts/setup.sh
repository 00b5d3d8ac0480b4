#!/usr/bin/env bash
# One-time set-up for `make compare` / `make test`: a Python 3.11 venv with the pinned
# wheels, the project installed editable (.venv/bin/phong-approx), POV-Ray 3.7 when missing.
# `--browser`: only Debian's chromium, for the report's browser test. `--venv`: the venv only.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}

# _apt PACKAGE WHY MISSING: install PACKAGE from Debian's packages as root, else say what is missing.
_apt() {
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing $1 from Debian's packages ($2)" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$1" >/dev/null
  else
    echo "error: $3 ($2). Install it: sudo apt-get install $1" >&2
    exit 2
  fi
}

# apt_install COMMAND PACKAGE WHY: install PACKAGE unless COMMAND exists.
apt_install() {
  command -v "$1" >/dev/null 2>&1 || _apt "$2" "$3" "$1 is not on PATH"
}

# apt_install_lib PACKAGE WHY: the same for a library (no command to look for): checked with dpkg.
apt_install_lib() {
  dpkg -s "$1" 2>/dev/null | grep -q '^Status: install ok installed' || _apt "$1" "$2" "the library package $1 is not installed"
}

if [ "${1:-}" = "--browser" ]; then
  apt_install chromium chromium "for the report's browser test"
  exit 0
fi

. scripts/find_python.sh
require_python "the project venv $VENV"

if [ -x "$VENV/bin/python" ] && ! "$VENV/bin/python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  echo "setup: $VENV is not Python 3.11; recreating it" >&2
  rm -rf "$VENV"
fi
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check -r requirements.lock
"$VENV/bin/python" -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .

# our FLIP kernel (scripts/phong_pipeline/compare/flipcore.c), built now rather than by the first comparison
# and checked against flip_evaluator; should either fail, FLIP is computed by flip_evaluator itself
if ! command -v cc >/dev/null 2>&1; then  # optional: without a compiler FLIP is flip_evaluator's own
  if [ "$(id -u)" = 0 ]; then apt_install cc gcc "to build the FLIP kernel"
  else echo "note: no C compiler: FLIP will run through flip_evaluator (slower; sudo apt-get install gcc)" >&2; fi
fi
"$VENV/bin/python" -c 'from phong_pipeline.compare import flip_kernel as f; why = f.why_not()  # builds, loads, checks
print("setup: FLIP kernel " + ("built and checked" if not why else "not used (FLIP via flip_evaluator): " + why))' >&2 \
  || echo "setup: the FLIP kernel could not be built; FLIP is computed by flip_evaluator" >&2

# `--venv`: the venv alone (make test-fast needs no renderer, compiler tool or browser)
[ "${1:-}" = "--venv" ] && exit 0

apt_install povray povray "POV-Ray 3.7, the exact reference renderer"
# shader exports and `phong-approx cost`: compile GLSL/HLSL to SPIR-V, optimise and count it, run GL headless
apt_install glslangValidator glslang-tools "to compile the GLSL and HLSL exports"
apt_install spirv-opt spirv-tools "to optimise and count the exports' SPIR-V"
apt_install_lib libegl1 "headless EGL for the GLSL exports' GL harness"
apt_install_lib libgl1-mesa-dri "Mesa's llvmpipe, the GL device without a GPU"
# the CUDA export and `cost --gpu-isa`: NVIDIA's nvcc (pinned wheels, above) needs a host C++ compiler
apt_install g++ g++ "nvcc's host compiler, for the CUDA export and cost --gpu-isa"
# bubblewrap confines each POV-Ray job to its folder (POV-Ray 3.7's own restrictions are not
# enforced by Debian's build); without it jobs run unconfined, so a non-root user is only told.
if ! command -v bwrap >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then apt_install bwrap bubblewrap "to confine POV-Ray's file I/O to each job folder"
  else echo "note: bwrap not found: POV-Ray jobs will run unconfined (sudo apt-get install bubblewrap)" >&2; fi
fi
