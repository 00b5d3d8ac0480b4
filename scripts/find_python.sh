# Sourced by the set-up scripts: find_python prints a Python 3.11 interpreter or fails.
# bpy (5.0.1 and 4.2.x alike) is built for CPython 3.11 only.
find_python() {
  for cand in "${PYTHON:-}" python3.11 python3; do
    [ -n "$cand" ] || continue
    command -v "$cand" >/dev/null 2>&1 || continue
    if "$cand" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      echo "$cand"; return 0
    fi
  done
  return 1
}

require_python() {  # $1: what needs it
  if ! PY=$(find_python); then
    found=$(python3 --version 2>&1 || echo "no python3")
    echo "error: Python 3.11 is required for $1 (bpy is built for CPython 3.11 only); found: $found." >&2
    echo "       Install python3.11, or set PYTHON=/path/to/python3.11, then run make again." >&2
    exit 2
  fi
}
