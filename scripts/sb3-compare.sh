#!/usr/bin/env bash
# Stable-Baselines3's PPO against OGR-rs's own PPO on ogr_rs/Overtaking-v0
# (python/bench/sb3_compare.py): a venv of its own under target/ with CPU-only use of
# PyPI's torch (its CUDA libraries are installed but never loaded: device "cpu"), the
# package built with OGR_PY_PROFILE (default dev, the profile `ogr` is built with here,
# so both sides step the same simulator code). Not run in CI (torch is ~5 GB).
# Arguments go to the benchmark (default: seeds 7 8 9, results in target/sb3-compare).
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${OGR_SB3_VENV:-target/sb3-venv}"
reqs="maturin==1.16.0 gymnasium==1.4.0 numpy==2.4.6 torch==2.16.0 stable-baselines3==2.9.2"
bash scripts/python-wheel.sh "$venv" "$reqs" "${OGR_PY_PROFILE:-dev}"
cargo build --quiet --bin ogr
target="${CARGO_TARGET_DIR:-target}"
"$venv/bin/python" python/bench/sb3_compare.py --ogr "$target/debug/ogr" --out "$target/sb3-compare" "$@"
