#!/usr/bin/env bash
# The ROS closed loop, end to end on loopback: installs the master from Debian
# (scripts/ros-install.sh, idempotent), starts a real `rosmaster --core` on a free port of
# 127.0.0.1, the drive node (`ogr ros drive`) and the lab node (`ogr ros lab`), waits for
# the lab's episodes, stops everything and prints the lab's SR / CR / TOR table and the
# drive node's report (latency, safety stops).
#
#   scripts/ros-closed-loop.sh RUN_DIR --episodes N --density D [options]
#     --dropout P        share of poses the lab drops (default 0)
#     --noise M          position noise, m (default 0)
#     --speedup K        simulated seconds per wall second (default 1)
#     --freeze-after S   stop all poses S simulated seconds into episode 0 (stale-pose test)
#     --freeze-nearest   with --freeze-after: only the vehicle nearest the ego (lost body)
#     --lost-radius M    the drive node's lost-body radius, m (default 25)
#     --controller C     pure_pursuit (default) or mpc
#     --command K        twist (default: geometry_msgs/Twist on /cmd_vel) or ackermann
#                        (ackermann_msgs/AckermannDriveStamped on /ackermann_cmd)
#     --compare          also play the same episodes in process and print both tables
#
# OGR_BIN names the ogr binary (default: built with cargo into $CARGO_TARGET_DIR or target/).
set -euo pipefail
cd "$(dirname "$0")/.."
usage() { sed -n '2,20p' "$0" >&2; exit 2; }
[[ $# -ge 1 ]] || usage
run_dir=$1; shift
episodes=10 density=low dropout=0 noise=0 speedup=1 freeze="" controller=pure_pursuit compare=""
nearest="" lost_radius=25.0 command=twist
while [[ $# -gt 0 ]]; do
    case $1 in
        --episodes) episodes=$2; shift 2 ;;
        --density) density=$2; shift 2 ;;
        --dropout) dropout=$2; shift 2 ;;
        --noise) noise=$2; shift 2 ;;
        --speedup) speedup=$2; shift 2 ;;
        --freeze-after) freeze=$2; shift 2 ;;
        --controller) controller=$2; shift 2 ;;
        --command) command=$2; shift 2 ;;
        --compare) compare=--compare; shift ;;
        --freeze-nearest) nearest=--freeze-nearest; shift ;;
        --lost-radius) lost_radius=$2; shift 2 ;;
        *) echo "ros-closed-loop: unknown option $1" >&2; usage ;;
    esac
done
[[ -e $run_dir ]] || { echo "ros-closed-loop: $run_dir: no such run or checkpoint" >&2; exit 2; }

bash scripts/ros-install.sh
if [[ -z ${OGR_BIN:-} ]]; then
    cargo build --quiet --bin ogr
    OGR_BIN="${CARGO_TARGET_DIR:-target}/debug/ogr"
fi

work=$(mktemp -d)
port=$(/usr/bin/python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export ROS_IP=127.0.0.1 ROS_HOSTNAME=127.0.0.1 ROS_HOME="$work/ros-home"
export ROS_MASTER_URI="http://127.0.0.1:$port/"
cat > "$work/ros.toml" <<TOML
master = "$ROS_MASTER_URI"
command = "$command"
[drive]
controller = "$controller"
lost_radius = $lost_radius
[lab]
dropout = $dropout
noise_position = $noise
speedup = $speedup
TOML

pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    wait 2>/dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT

rosmaster --core -p "$port" >"$work/master.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do
    if /usr/bin/python3 -c "import xmlrpc.client as x; x.ServerProxy('$ROS_MASTER_URI').getPid('/probe')" 2>/dev/null; then
        break
    fi
    sleep 0.2
done
/usr/bin/python3 -c "import xmlrpc.client as x; x.ServerProxy('$ROS_MASTER_URI').getPid('/probe')" >/dev/null ||
    { echo "ros-closed-loop: the master did not start:" >&2; cat "$work/master.log" >&2; exit 1; }

"$OGR_BIN" ros drive "$run_dir" --config "$work/ros.toml" >"$work/drive.out" 2>"$work/drive.err" &
drive=$!
pids+=("$drive")
lab_args=(ros lab "$run_dir" --config "$work/ros.toml" --episodes "$episodes" --density "$density")
[[ -n $freeze ]] && lab_args+=(--freeze-after "$freeze")
[[ -n $compare ]] && lab_args+=("$compare")
[[ -n $nearest ]] && lab_args+=("$nearest")
status=0
"$OGR_BIN" "${lab_args[@]}" 2>"$work/lab.err" || status=$?
# The drive node ends on the lab's `done`; give it a moment, then stop it.
for _ in $(seq 50); do kill -0 "$drive" 2>/dev/null || break; sleep 0.1; done
kill -INT "$drive" 2>/dev/null || true
wait "$drive" 2>/dev/null || true
echo
echo "drive node:"
cat "$work/drive.out"
if [[ $status -ne 0 ]]; then
    echo "ros-closed-loop: the lab failed:" >&2
    cat "$work/lab.err" "$work/drive.err" >&2
fi
exit $status
