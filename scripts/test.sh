#!/usr/bin/env bash
# The test suite: unit tests, multi-process Zenoh integration tests on
# loopback, end-to-end runs on simulated sequences. Extra arguments go to pytest.
source "$(dirname "$0")/venv.sh" "[test]"
cd "$ROOT"
exec "$VENV/bin/python" -m pytest -q "$@"
