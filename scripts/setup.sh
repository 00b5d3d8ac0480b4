#!/usr/bin/env bash
# One-time set-up for `make compare` / `make test`: a Python 3.11 venv with the pinned
# wheels, the project installed editable (.venv/bin/phong-approx), POV-Ray 3.7 when missing.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}

if [ "${1:-}" = "--browser" ]; then
  # Only the report's browser test needs it.
  if ! command -v chromium >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
      echo "setup: installing chromium from Debian's packages (for the report's browser test)" >&2
      apt-get update -qq
      DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
    else
      echo "error: chromium is not on PATH. Install it: sudo apt-get install chromium" >&2
      exit 2
    fi
  fi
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


if ! command -v povray >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing POV-Ray 3.7 from Debian's packages" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq povray >/dev/null
  else
    echo "error: povray (POV-Ray 3.7) is not on PATH. Install it: sudo apt-get install povray" >&2
    exit 2
  fi
fi
