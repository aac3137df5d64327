#!/usr/bin/env bash
# Installs onnxruntime and numpy from PyPI into a virtual environment cached under
# target/, and prints the path of its python. The ONNX export test (tests/onnx_export.rs)
# and .ci/run call it; a second call reuses the environment (a stamp names the versions).
#
#   scripts/onnx-venv.sh                  → target/onnx-venv/bin/python
#   OGR_ONNX_VENV=/elsewhere scripts/onnx-venv.sh
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${OGR_ONNX_VENV:-target/onnx-venv}"
ort="${ONNXRUNTIME_VERSION:-1.23.2}"
numpy="${NUMPY_VERSION:-2.2.6}"
if ! command -v python3 >/dev/null 2>&1; then
    echo "onnx-venv: no python3 on PATH" >&2
    exit 2
fi
stamp="$venv/.onnxruntime-$ort-numpy-$numpy"
if [[ ! -f "$stamp" ]]; then
    rm -rf "$venv"
    python3 -m venv "$venv" >&2
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
        "onnxruntime==$ort" "numpy==$numpy" >&2
    touch "$stamp"
fi
echo "$(cd "$venv/bin" && pwd)/python"
