#!/usr/bin/env bash
# Installs Ray (`ray[default]`: the head, the dashboard and its Job Submission API) from
# PyPI into a virtual environment cached under target/, and prints the path of its `ray`
# command. The Ray test (tests/ray.rs) and .ci/run call it; a second call reuses the
# environment. Exit status 2: no python3 (the test then skips, loudly).
#
#   scripts/ray-venv.sh            → target/ray-venv/bin/ray
#   RAY_VERSION=2.59.0 scripts/ray-venv.sh   (pin another version)
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${OGR_RAY_VENV:-target/ray-venv}"
version="${RAY_VERSION:-2.60.0}"
if ! command -v python3 >/dev/null 2>&1; then
    echo "ray-venv: no python3 on PATH" >&2
    exit 2
fi
stamp="$venv/.ray-$version"
if [[ ! -f "$stamp" ]]; then
    rm -rf "$venv"
    python3 -m venv "$venv" >&2
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "ray[default]==$version" >&2
    touch "$stamp"
fi
echo "$(cd "$venv/bin" && pwd)/ray"
