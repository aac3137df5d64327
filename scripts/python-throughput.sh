#!/usr/bin/env bash
# Environment steps/s from Python: ogr_rs against highway-env's highway-v0 and
# highway-fast-v0 in one process (python/bench/throughput.py). A venv of its own under
# target/ (the package's test venv never gets highway-env); the extension is built with
# OGR_PY_PROFILE (default release). Not run in CI. Arguments go to the benchmark.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${OGR_PY_BENCH_VENV:-target/python-bench-venv}"
reqs="maturin==1.16.0 gymnasium==1.4.0 numpy==2.4.6 highway-env==1.12.2"
if ! [ -x "$venv/bin/python" ] || [ "$(cat "$venv/.ogr-requirements" 2>/dev/null)" != "$reqs" ]; then
    rm -rf "$venv"
    python3 -m venv "$venv"
    # shellcheck disable=SC2086
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check $reqs
    echo "$reqs" >"$venv/.ogr-requirements"
fi
profile="${OGR_PY_PROFILE:-release}"
wheels="${CARGO_TARGET_DIR:-target}/python-bench-wheels"
rm -rf "$wheels"
PYO3_PYTHON="$PWD/$venv/bin/python" "$venv/bin/maturin" build --quiet --profile "$profile" \
    -m python/Cargo.toml --interpreter "$venv/bin/python" --out "$wheels"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --force-reinstall "$wheels"/ogr_rs-*.whl
"$venv/bin/python" python/bench/throughput.py "$@"
