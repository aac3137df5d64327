#!/usr/bin/env bash
# Trains one preset twice on this machine — with the local executor and with
# `--executor ray` on a Ray head started here (2 CPUs, loopback) — prints both wall
# times, the stage barrier and import figures `ogr train` reports, and checks that the
# two runs' tables are identical. The head is stopped on exit, whatever happens.
#
#   scripts/ray-compare.sh OGR_BINARY PRESET OUT_DIR [extra ogr train flags…]
#   scripts/ray-compare.sh target/release/ogr paper /tmp/cmp --seed 7
#
# Ray comes from scripts/ray-venv.sh. BRANCH_CPUS (1.0 if unset) is what Ray reserves
# per branch job: 2/N_G lets every branch of a stage run at once on the 2-CPU head, as
# the local executor's one-thread-per-branch does.
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
ogr="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
preset="$2"
out="$3"
shift 3
ray="$("$here/scripts/ray-venv.sh")"
mkdir -p "$out"
out="$(cd "$out" && pwd)"
temp="/tmp/ogr-ray-cmp-$$"
dash=$((20000 + $$ % 20000))
setsid "$ray" start --head --block --disable-usage-stats --num-cpus 2 --num-gpus 0 \
    --node-ip-address 127.0.0.1 --dashboard-host 127.0.0.1 --dashboard-port "$dash" \
    --port $((dash + 1)) --ray-client-server-port $((dash + 2)) \
    --object-store-memory 100000000 --temp-dir "$temp" >"$out/ray-head.log" 2>&1 &
head=$!
stop() {
    kill -TERM -- "-$head" 2>/dev/null || true
    for _ in $(seq 30); do
        kill -0 "$head" 2>/dev/null || break
        sleep 0.5
    done
    kill -KILL -- "-$head" 2>/dev/null || true
    wait "$head" 2>/dev/null || true
    rm -rf "$temp"
}
trap stop EXIT
for _ in $(seq 240); do
    curl -fs "http://127.0.0.1:$dash/api/jobs/" >/dev/null 2>&1 && break
    sleep 0.5
done
cfg="$out/executor.toml"
echo "branch_cpus = ${BRANCH_CPUS:-1.0}" >"$cfg"
run() { # name, flags…
    local name="$1"
    shift
    rm -rf "$out/$name"
    local t0
    t0=$(date +%s.%N)
    "$ogr" --registry "$here/observation_registry.toml" train --preset "$preset" \
        --out "$out/$name" --config "$cfg" "$@" >"$out/$name.log" 2>&1
    echo "$name: $(echo "$(date +%s.%N) - $t0" | bc) s wall; load $(cut -d' ' -f1-3 /proc/loadavg)"
    grep '^branches:' "$out/$name.log" || true
}
run ray --executor ray --ray-address "http://127.0.0.1:$dash" "$@"
run local "$@"
python3 - "$out/local/memory.sqlite" "$out/ray/memory.sqlite" <<'EOF'
import sqlite3, sys
queries = [
    "SELECT e.stage, e.branch, e.episode, e.task, e.outcome, e.return, e.length, group_concat(ec.component || '=' || ec.total, ';') FROM episodes e LEFT JOIN episode_components ec ON ec.episode_id = e.id GROUP BY e.id ORDER BY e.stage, e.branch, e.episode",
    "SELECT stage, branch, script FROM reward_scripts ORDER BY stage, branch",
    "SELECT stage, branch, seq, tasks FROM curricula ORDER BY stage, branch, seq",
    "SELECT stage, chosen_branch, choice_note FROM stages ORDER BY stage",
    "SELECT stage, branch, task, success_rate, collision_rate, mean_return FROM evaluations ORDER BY stage, branch, task",
]
a, b = (sqlite3.connect(p) for p in sys.argv[1:])
for q in queries:
    ra, rb = a.execute(q).fetchall(), b.execute(q).fetchall()
    name = q.split(" FROM ")[1].split()[0]
    print(f"{name}: {len(ra)} rows, {'identical' if ra == rb else 'DIFFERENT'}")
    if ra != rb:
        sys.exit(1)
EOF
