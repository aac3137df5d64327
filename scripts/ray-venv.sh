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
bin=$(scripts/pip-venv.sh ray-venv "$venv" "ray-$version" "ray[default]==$version")
echo "$bin/ray"
