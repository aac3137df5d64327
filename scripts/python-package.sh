#!/usr/bin/env bash
# The Python package (python/, `ogr_rs`): a venv cached under target/ with maturin,
# gymnasium, numpy and pytest; builds the package as a wheel, installs it there and runs
# its tests (python/tests) against the real sandbox, simulator and a tiny `ogr train` run.
#
# The wheel is built with cargo's `dev` profile by default: the workspace's dependencies
# at opt-level 2 and ours at 1, the very artefacts `cargo test` builds in CI, so only
# the extension itself is compiled and linked here. Throughput figures use
# OGR_PY_PROFILE=release. Extra arguments go to pytest.
# Idempotent: the venv is rebuilt only when its pinned requirements change.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${OGR_PY_VENV:-target/python-package-venv}"
reqs="maturin==1.16.0 gymnasium==1.4.0 numpy==2.4.6 pytest==9.2.0"
bash scripts/python-wheel.sh "$venv" "$reqs" "${OGR_PY_PROFILE:-dev}"
target="${CARGO_TARGET_DIR:-target}"
# The policy tests train a tiny run with the command-line program.
cargo build --quiet --bin ogr
OGR_BIN="$target/debug/ogr" "$venv/bin/python" -m pytest -q -p no:cacheprovider python/tests "$@"
