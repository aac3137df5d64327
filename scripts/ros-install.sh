#!/usr/bin/env bash
# Installs what the ROS closed loop needs from Debian (bookworm ships ROS 1): the master
# (python3-rosmaster, `rosmaster`), rospy and the geometry_msgs Python modules (for the
# test that checks our hand-written messages against a real ROS client). Idempotent: does
# nothing when they are there. Needs root (or sudo) and the Debian archive the first time.
set -euo pipefail
have() {
    command -v rosmaster >/dev/null 2>&1 &&
        /usr/bin/python3 -c "import rospy, geometry_msgs.msg, std_msgs.msg" 2>/dev/null
}
if have; then
    exit 0
fi
sudo=""
if [[ $(id -u) -ne 0 ]]; then
    sudo="sudo"
fi
pkgs=(python3-rosmaster python3-rospy python3-geometry-msgs)
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get install -y --no-install-recommends "${pkgs[@]}" >&2 ||
    { $sudo apt-get update >&2 && $sudo apt-get install -y --no-install-recommends "${pkgs[@]}" >&2; }
have || { echo "ros-install: rosmaster or rospy still missing after apt-get" >&2; exit 1; }
