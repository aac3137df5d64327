#!/usr/bin/env bash
# The whole test suite (the README's second command; `.ci/run` runs it after the
# formatting, lint and doc checks): installs what the tests of real outside components
# need, cached under target/ (idempotent: a second run reuses them), tells those tests
# that a missing component is a failure rather than a skip, runs `cargo test --workspace`
# and then the Python package's pytest suite. Extra arguments go to `cargo test`.
set -euo pipefail
cd "$(dirname "$0")/.."
# MetaDrive for tests/metadrive.rs (the simulator bridge): a gigabyte of wheels, so its
# install runs behind the others and the test build, and is waited for before the tests.
mkdir -p target
scripts/metadrive-venv.sh > target/metadrive-venv.log 2>&1 &
metadrive_install=$!
# The venv whose `tensorboard` package reads our event files back (tests/tensorboard.rs).
bash scripts/python-venv.sh
# onnxruntime and numpy for tests/onnx_export.rs (the exported policy run by onnxruntime).
scripts/onnx-venv.sh >/dev/null
# The ROS 1 master and rospy from Debian for tests/ros.rs.
bash scripts/ros-install.sh
export OGR_REQUIRE_ROS=1
# Ray for tests/ray.rs.
scripts/ray-venv.sh >/dev/null
export OGR_REQUIRE_RAY=1
# highway-env for tests/highway_env.rs (the simulator bridge; docs/SIMULATORS.md).
scripts/highway-env-venv.sh >/dev/null
export OGR_REQUIRE_HIGHWAY_ENV=1
cargo test --workspace --no-run "$@"
if ! wait "$metadrive_install"; then
    cat target/metadrive-venv.log >&2
    echo "test.sh: scripts/metadrive-venv.sh failed (above)" >&2
    exit 1
fi
export OGR_REQUIRE_METADRIVE=1
cargo test --workspace "$@"
# The Python package (python/, docs/PYTHON.md): its wheel built with the dev profile into
# a venv cached under target/, then its pytest suite (gymnasium's check_env per scenario,
# rewards against `ogr reward test`, a tiny run's policy).
bash scripts/python-package.sh
