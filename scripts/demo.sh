#!/usr/bin/env bash
# The main job on the built-in default data: simulate the demo sequence
# (cached after the first time), run FD-RIO on it, evaluate, print the table.
source "$(dirname "$0")/venv.sh" ""
exec "$VENV/bin/fdrio" demo "$@"
