# Sourced by demo.sh and test.sh: make (or reuse) the project's virtual
# environment and install the project into it, so each command works on a
# fresh machine that has only Python 3.11+ and pip.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${FDRIO_VENV:-$ROOT/.venv}"
PYTHON="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
  echo "creating virtual environment in $VENV" >&2
  "$PYTHON" -m venv "$VENV"
  "$VENV/bin/pip" install -q --upgrade pip
fi
# $1: the extras to install, e.g. "[test]" or ""
"$VENV/bin/pip" install -q -e "$ROOT${1:-}"
