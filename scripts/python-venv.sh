#!/usr/bin/env bash
# A Python virtual environment with the `tensorboard` package, for the test that reads
# ogr's event files back with TensorBoard's own reader (tests/tensorboard.rs).
# Idempotent and cached: the venv lives in target/python-venv (or $OGR_PYTHON_VENV)
# and is only built when it cannot import tensorboard. Needs python3 with venv and
# access to PyPI the first time.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${OGR_PYTHON_VENV:-target/python-venv}"
if [ -x "$venv/bin/python" ] && "$venv/bin/python" -c "import tensorboard" 2>/dev/null; then
    exit 0
fi
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "tensorboard==2.21.0"
"$venv/bin/python" -c "import tensorboard; print('tensorboard', tensorboard.__version__, 'in', '$venv')"
