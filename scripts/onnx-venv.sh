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
bin=$(scripts/pip-venv.sh onnx-venv "$venv" "onnxruntime-$ort-numpy-$numpy" \
    "onnxruntime==$ort" "numpy==$numpy")
echo "$bin/python"
