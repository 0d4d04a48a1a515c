#!/usr/bin/env bash
# The README's test command: sets up .venv (and the GL libraries) where needed, then runs the
# headless test suite on every core (pytest-xdist; a test file stays on one worker, so its
# module fixtures are made once, and the files that start Ray share one: tests/conftest.py).
# Extra arguments go to pytest (-n 0: one process).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup_env.sh
exec python -m pytest -q -n auto --dist loadgroup "$@"
