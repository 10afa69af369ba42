#!/usr/bin/env bash
# Set up jaxlm on a fresh Debian/Ubuntu machine with Python 3.11: the system packages the tests
# use (LLVM 19 for Mitsuba 3's JIT; glslang-tools to compile the shipped runtime shaders;
# chromium for the viewer's browser tests; node + npm for the Khronos glTF validator), then a
# virtual environment in .venv and the validator in .node/ (npm gltf-validator).
set -euo pipefail
cd "$(dirname "$0")/.."
need=()
[ -e /usr/lib/x86_64-linux-gnu/libLLVM-19.so ] || need+=(libllvm19)
command -v glslangValidator >/dev/null || need+=(glslang-tools)
[ -x /usr/bin/chromium ] || need+=(chromium)
command -v npm >/dev/null || need+=(nodejs npm)
if [ ${#need[@]} -gt 0 ] && command -v apt-get >/dev/null; then
    SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
    $SUDO apt-get install -y -q "${need[@]}" >/dev/null 2>&1 \
        || { $SUDO apt-get update -q >/dev/null && $SUDO apt-get install -y -q "${need[@]}" >/dev/null; } \
        || echo "setup: ${need[*]} not installed; the Mitsuba / shader-compile / browser tests will be skipped" >&2
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e '.[dev]'
# The Khronos glTF validator that `jaxlm export` runs (jaxlm.exporting.validate), pinned.
if command -v npm >/dev/null && [ ! -f .node/node_modules/gltf-validator/package.json ]; then
    mkdir -p .node
    npm install -q --no-audit --no-fund --prefix .node gltf-validator@2.0.0-dev.3.10 >/dev/null \
        || echo "setup: npm gltf-validator not installed; jaxlm export will not validate" >&2
fi
