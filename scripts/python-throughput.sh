#!/usr/bin/env bash
# Environment steps/s from Python: ogr_rs against highway-env's highway-v0 and
# highway-fast-v0 in one process (python/bench/throughput.py). A venv of its own under
# target/ (the package's test venv never gets highway-env); the extension is built with
# OGR_PY_PROFILE (default release). Not run in CI. Arguments go to the benchmark.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${OGR_PY_BENCH_VENV:-target/python-bench-venv}"
reqs="maturin==1.16.0 gymnasium==1.4.0 numpy==2.4.6 highway-env==1.12.2"
bash scripts/python-wheel.sh "$venv" "$reqs" "${OGR_PY_PROFILE:-release}"
"$venv/bin/python" python/bench/throughput.py "$@"
