#!/usr/bin/env bash
# Second interpreter for the extension tests on Blender 4.2 LTS: .venv-bpy42 with bpy 4.2.23
# (the newest 4.2.x wheel on PyPI) and numpy 1.26.4. Idempotent: when the venv already holds
# exactly these versions it returns at once (a stamp file records them).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV42:-.venv-bpy42}
PINS="bpy==4.2.23 numpy==1.26.4"
STAMP="$VENV/.bpy42-stamp"

if [ -x "$VENV/bin/python" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$PINS" ]; then
  exit 0
fi

. scripts/find_python.sh
require_python "$VENV"

echo "setup: creating $VENV ($PINS) for the Blender 4.2 LTS tests" >&2
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
# shellcheck disable=SC2086
"$VENV/bin/python" -m pip install -q --disable-pip-version-check $PINS
echo "$PINS" > "$STAMP"
