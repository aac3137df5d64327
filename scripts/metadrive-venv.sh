#!/usr/bin/env bash
# Installs MetaDrive (PyPI `metadrive-simulator`) into a virtual environment cached under
# target/, and prints the path of its `python`. The bridge's MetaDrive test
# (tests/metadrive.rs), `ogr train --simulator metadrive` (through OGR_METADRIVE_PYTHON or
# this default path) and scripts/test.sh call it; a second call reuses the environment.
# Exit status 2: no python3 (the tests then skip, loudly).
#
# Pinned to 0.3.0.1: the last release whose wheel carries MetaDrive's assets (later ones
# download them from GitHub on first use, which these machines cannot reach), with the
# panda3d-simplepbr its code imports from (0.10; later ones dropped `_load_shader_str`).
#
#   scripts/metadrive-venv.sh                   → target/metadrive-venv/bin/python
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${OGR_METADRIVE_VENV:-target/metadrive-venv}"
version="${METADRIVE_VERSION:-0.3.0.1}"
bin=$(scripts/pip-venv.sh metadrive-venv "$venv" "metadrive-$version" \
    "metadrive-simulator==$version" "panda3d-simplepbr==0.10")
echo "$bin/python"
