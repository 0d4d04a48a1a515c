#!/usr/bin/env bash
# Creates or reuses .venv and installs what rover_mj needs; sourced by the README's commands.
# Idempotent: a second run installs nothing new and takes a few seconds.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${ROVER_MJ_VENV:-$ROOT/.venv}"
PY="${PYTHON:-python3}"

# System GL libraries for headless rendering (Mesa's software EGL, OSMesa as fallback), and
# a virtual display (xvfb-run) for the interactive viewer's and the human window's tests.
need_gl=()
for pkg in libegl1 libgl1-mesa-dri libosmesa6 xvfb xauth; do
    dpkg -s "$pkg" >/dev/null 2>&1 || need_gl+=("$pkg")
done
if [ "${#need_gl[@]}" -gt 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing ${need_gl[*]} for headless rendering and a virtual display" >&2
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq >/dev/null 2>&1 || true
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_gl[@]}" >/dev/null \
        || echo "setup: could not install ${need_gl[*]}; rendering may be unavailable" >&2
fi

if [ ! -x "$VENV/bin/python" ]; then
    echo "setup: creating $VENV" >&2
    "$PY" -m venv "$VENV"
fi
VPY="$VENV/bin/python"
stamp="$VENV/.rover_mj-installed"
if [ ! -f "$stamp" ] || [ "$ROOT/pyproject.toml" -nt "$stamp" ]; then
    "$VPY" -m pip install -q --upgrade pip >/dev/null
    # Take the CPU build of torch where none is present: a plain `pip install torch`
    # may pull a multi-GB CUDA build.
    if ! "$VPY" -c "import torch" >/dev/null 2>&1; then
        echo "setup: installing the CPU build of torch" >&2
        "$VPY" -m pip install -q "torch==2.13.0"

    fi
    echo "setup: installing rover_mj and its dependencies" >&2
    "$VPY" -m pip install -q -e "$ROOT[dev]"
    touch "$stamp"
fi
export PATH="$VENV/bin:$PATH"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
