#!/usr/bin/env bash
# Build ./wheelhouse: every runtime dependency of fdrio as a wheel, pinned to
# the versions installed in the project's venv, plus the build backend
# (setuptools, wheel) that `pip install /src` needs inside the image.
#
# WHY: the image build must work with no package index (this machine has no
# registry for images, and CI must not depend on the network mid-build).
# The host is CPython 3.11 on x86_64 glibc, the same as both image bases
# (Debian bookworm's python3 and python:3.11-slim), so host-built/downloaded
# manylinux wheels install there offline. The pins come from the venv so the
# container runs exactly the versions the test suite ran.
#
# Output:
#   wheelhouse/*.whl           the wheels
#   wheelhouse/requirements.txt  the runtime closure, pinned (the Dockerfile's
#                              dependency layer installs exactly this, so that
#                              layer only rebuilds when a pin changes)
#
# Usage: scripts/build-wheelhouse.sh [--force]   (skips work if up to date)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="${FDRIO_HOST_PYTHON:-$ROOT/.venv/bin/python}"
OUT="$ROOT/wheelhouse"
STAMP="$OUT/.pyproject.sha256"

cd "$ROOT"
if [[ ! -x "$PY" ]]; then
    echo "build-wheelhouse: no Python at $PY (create the venv first: python3.11 -m venv .venv && .venv/bin/pip install -e '.[test]')" >&2
    exit 1
fi
if [[ "$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')" != "3.11" ]]; then
    echo "build-wheelhouse: $PY is not CPython 3.11; the image bases are 3.11, so the wheels would not install there" >&2
    exit 1
fi

# Up to date when pyproject.toml and the venv's pins are unchanged.
WANT="$( (cat pyproject.toml; "$PY" -m pip freeze --exclude-editable) | sha256sum | cut -d' ' -f1)"
if [[ "${1:-}" != "--force" && -f "$STAMP" && "$(cat "$STAMP")" == "$WANT" && -f "$OUT/requirements.txt" ]]; then
    echo "build-wheelhouse: up to date ($(ls "$OUT"/*.whl | wc -l) wheels)"
    exit 0
fi

TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
"$PY" -m pip freeze --exclude-editable > "$TMP/constraints.txt"

rm -rf "$OUT"
mkdir -p "$OUT"
# fdrio's runtime dependencies, as pyproject.toml declares them.
"$PY" -c 'import tomllib; print("\n".join(tomllib.load(open("pyproject.toml", "rb"))["project"]["dependencies"]))' \
    > "$TMP/dependencies.txt"
# Wheels for their whole closure, pinned by the venv (sdists such as
# filterpy are built into wheels here, once).
"$PY" -m pip wheel --quiet --wheel-dir "$TMP/all" --constraint "$TMP/constraints.txt" -r "$TMP/dependencies.txt"
# The build backend for installing fdrio from source inside the image.
"$PY" -m pip download --quiet --only-binary=:all: --dest "$OUT" "setuptools>=77" wheel

# Keep the wheels and pin the closure (fdrio itself is built in the image
# from the source it copies, in a later layer).
cp "$TMP"/all/*.whl "$OUT"/
"$PY" - "$TMP/all" > "$OUT/requirements.txt" <<'EOF'
import pathlib, sys
# Wheel file names are NAME-VERSION-...whl with NAME normalised (PEP 427).
for wheel in sorted(pathlib.Path(sys.argv[1]).glob("*.whl")):
    name, version = wheel.name.split("-")[:2]
    print(f"{name}=={version}")
EOF
echo "$WANT" > "$STAMP"
echo "build-wheelhouse: $(ls "$OUT"/*.whl | wc -l) wheels, $(du -sh "$OUT" | cut -f1) in $OUT"
