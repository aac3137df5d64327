#!/usr/bin/env bash
# Builds the Python package (python/, `ogr_rs`) as a wheel with cargo profile PROFILE
# and installs it into the venv VENV, created with the pinned requirements REQS when it
# does not hold them yet (idempotent, cached under target/). What
# scripts/python-package.sh (the tests, CI) and scripts/python-throughput.sh (the
# benchmark) share.
#
#   scripts/python-wheel.sh VENV "REQS" PROFILE
set -euo pipefail
cd "$(dirname "$0")/.."
venv=$1 reqs=$2 profile=$3
if ! [ -x "$venv/bin/python" ] || [ "$(cat "$venv/.ogr-requirements" 2>/dev/null)" != "$reqs" ]; then
    rm -rf "$venv"
    python3 -m venv "$venv"
    # shellcheck disable=SC2086
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check $reqs
    echo "$reqs" >"$venv/.ogr-requirements"
fi
wheels="${CARGO_TARGET_DIR:-target}/python-wheels-$(basename "$venv")"
rm -rf "$wheels"
# pyo3 finds the interpreter it builds for through PYO3_PYTHON.
PYO3_PYTHON="$PWD/$venv/bin/python" "$venv/bin/maturin" build --quiet --profile "$profile" \
    -m python/Cargo.toml --interpreter "$venv/bin/python" --out "$wheels"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --force-reinstall "$wheels"/ogr_rs-*.whl
