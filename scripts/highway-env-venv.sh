#!/usr/bin/env bash
# Installs highway-env (and gymnasium, its dependency) from PyPI into a virtual
# environment cached under target/, and prints the path of its `python`. The bridge's
# tests (tests/highway_env.rs), `ogr train --simulator highway-env` (through
# OGR_HIGHWAY_ENV_PYTHON or this default path) and .ci/run call it; a second call reuses
# the environment. Exit status 2: no python3 (the tests then skip, loudly).
#
# numpy and gymnasium are pinned beside highway-env: they do its arithmetic and seed its
# random draws, so a run's episodes are the same on every machine that ran this script
# (the comparison's records, docs/results/highway-env-compare/, name these versions).
#
#   scripts/highway-env-venv.sh                 → target/highway-env-venv/bin/python
#   HIGHWAY_ENV_VERSION=1.10.1 scripts/highway-env-venv.sh   (pin another version)
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${OGR_HIGHWAY_ENV_VENV:-target/highway-env-venv}"
version="${HIGHWAY_ENV_VERSION:-1.12.1}"
numpy=2.4.6 gymnasium=1.4.0
bin=$(scripts/pip-venv.sh highway-env-venv "$venv" \
    "highway-env-$version-numpy-$numpy-gymnasium-$gymnasium" \
    "highway-env==$version" "numpy==$numpy" "gymnasium==$gymnasium")
echo "$bin/python"
