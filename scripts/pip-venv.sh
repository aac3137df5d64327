#!/usr/bin/env bash
# Installs PyPI packages into a virtual environment once, and prints the path of its
# bin/ directory: the shared body of the scripts that install an outside component's
# Python (scripts/{onnx,ray,highway-env,metadrive}-venv.sh). The venv is rebuilt only
# when its stamp (naming the pinned versions) is missing, so a second call is instant and
# a changed pin reinstalls. Exit status 2: no python3 (the callers' tests then skip,
# loudly, unless their OGR_REQUIRE_* variable makes that a failure).
#
#   scripts/pip-venv.sh WHAT VENV STAMP PACKAGE...
#   scripts/pip-venv.sh ray-venv target/ray-venv ray-2.60.0 "ray[default]==2.60.0"
set -euo pipefail
what="$1" venv="$2" stamp="$2/.$3"
shift 3
if ! command -v python3 >/dev/null 2>&1; then
    echo "$what: no python3 on PATH" >&2
    exit 2
fi
if [[ ! -f "$stamp" ]]; then
    rm -rf "$venv"
    python3 -m venv "$venv" >&2
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "$@" >&2
    touch "$stamp"
fi
(cd "$venv/bin" && pwd)
