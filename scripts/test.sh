#!/usr/bin/env bash
# The test suite: unit tests, multi-process Zenoh integration tests on
# loopback, end-to-end runs on simulated sequences. Extra arguments go to pytest.
source "$(dirname "$0")/venv.sh" "[test]"
# The official Boreas devkit, for the test that decodes our scans with its own
# load_radar. --no-deps: it declares opencv-python, which would replace the
# opencv-python-headless cv2 this project uses; load_radar needs only cv2 and numpy.
"$VENV/bin/pip" install -q --no-deps "asrl-pyboreas==2.0.0"
cd "$ROOT"
exec "$VENV/bin/python" -m pytest -q "$@"
