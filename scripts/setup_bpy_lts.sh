#!/usr/bin/env bash
# Extra interpreters for the extension tests on Blender's LTS lines: `setup_bpy_lts.sh 4.2` makes
# .venv-bpy42 with bpy 4.2.23, `setup_bpy_lts.sh 4.5` makes .venv-bpy45 with bpy 4.5.15 (the newest
# wheels of each line on PyPI), both with numpy 1.26.4. Idempotent: when the venv already holds
# exactly these versions it returns at once (a stamp file records them).
set -euo pipefail
cd "$(dirname "$0")/.."
LINE=${1:?usage: setup_bpy_lts.sh 4.2|4.5}
case "$LINE" in
  4.2) PINS="bpy==4.2.23 numpy==1.26.4" ;;
  4.5) PINS="bpy==4.5.15 numpy==1.26.4" ;;
  *) echo "error: setup_bpy_lts.sh: unknown Blender line '$LINE' (known: 4.2, 4.5)" >&2; exit 2 ;;
esac
VENV=.venv-bpy${LINE/./}
STAMP="$VENV/.bpy-stamp"

if [ -x "$VENV/bin/python" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$PINS" ]; then
  exit 0
fi

. scripts/find_python.sh
require_python "$VENV"

echo "setup: creating $VENV ($PINS) for the Blender $LINE LTS tests" >&2
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
# shellcheck disable=SC2086
"$VENV/bin/python" -m pip install -q --disable-pip-version-check $PINS
echo "$PINS" > "$STAMP"
