#!/bin/sh
# CasADi beside the Rust MPC on the same recorded problems.
#
#   scripts/mpc_casadi.sh [PROBLEMS] [mpc_casadi.py options]
#
# Installs CasADi (PyPI) into target/casadi-venv, records the problems with
# `cargo bench -p ogr-sim --bench mpc -- --seeds 4 --write PROBLEMS --record-only` when
# PROBLEMS (default target/mpc_problems.txt) does not exist, and runs scripts/mpc_casadi.py.
# Compare its table with `cargo bench -p ogr-sim --bench mpc -- --problems PROBLEMS --moves 20`.
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/target/casadi-venv"
problems="${1:-$root/target/mpc_problems.txt}"
[ $# -gt 0 ] && shift
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/pip" install --quiet "casadi==3.8.2" "numpy>=1.24"
if [ ! -f "$problems" ]; then
    (cd "$root" && cargo bench -p ogr-sim --bench mpc -- --seeds 4 --write "$problems" --record-only)
fi
# qpOASES prints its licence banner on every build of a solver; keep the tables.
"$venv/bin/python" -u "$root/scripts/mpc_casadi.py" "$problems" "$@" 2>&1 |
    grep --line-buffered -v -E "^(qpOASES -- |Copyright \(C\)|Christian Kirches|qpOASES is distributed|GNU Lesser|useful, but|of MERCHANTABILITY|See the GNU|$)"
