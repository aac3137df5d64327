#!/usr/bin/env bash
# OGR against PPO trained with highway-env's own reward, on highway-env through the
# bridge (docs/SIMULATORS.md § Results): for each seed, `ogr train --simulator
# highway-env` with the OGR method, and the vanilla-ppo method with every branch on
# bridge/highway_env_reward.rhai (highway-env's reward, through a copy of the registry
# with a `sim_reward` variable); then SR / CR / TOR at the highest density per run, the
# paired differences (OGR − PPO, same evaluation seeds) and their standard error.
#
# Each finished run leaves `OUT/RUN.tsv`: its final-evaluation table with a header
# naming the binary, preset, seed and episodes. A run whose .tsv exists is not run
# again, so a comparison spans machines: docs/results/highway-env-compare/ holds the
# records of the runs behind SIMULATORS.md's table (copy them into OUT to go on).
#
#   scripts/highway-env-compare.sh [OUT_DIR] [PRESET] [SEEDS] [EVAL_EPISODES]
#   scripts/highway-env-compare.sh target/hw-compare tiny "1 2 3" 10
#   TABLE_ONLY=1 scripts/highway-env-compare.sh docs/results/highway-env-compare quick 1 40
#                                      # the table from records alone (a missing one is an error)
#   METHODS="ogr ppo meta" scripts/highway-env-compare.sh …   # and the meta-action column
#   OGR=path/to/ogr scripts/highway-env-compare.sh …   # a binary of your own
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-target/hw-compare}"
preset="${2:-tiny}"
seeds="${3:-1 2 3}"
episodes="${4:-10}"
# `meta` adds OGR with highway-env's DiscreteMetaAction as the executor: its own column.
methods="${METHODS:-ogr ppo}"
mkdir -p "$out"

# The final-evaluation table of a finished run, with where it came from.
record() {
    local run="$1" method="$2"
    python3 - "$out/$run/memory.sqlite" "$ogr" "$preset" "$method" "$episodes" > "$out/$run.tsv" <<'PY'
import sqlite3, subprocess, sys
db, ogr, preset, method, episodes = sys.argv[1:]
c = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
(seed,) = c.execute("SELECT seed FROM runs ORDER BY id LIMIT 1").fetchone()
version = subprocess.run([ogr, "--version"], capture_output=True, text=True).stdout.strip()
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                        text=True).stdout.strip()
simulator = "highway-env-meta" if method == "meta" else "highway-env"
print(f"# {version} (checkout {commit}); simulator {simulator}; preset {preset}; "
      f"method {method}; seed {seed}; eval_episodes {episodes}")
print("policy\tdensity\tepisodes\tsuccess_rate\tcollision_rate\toff_road_rate\ttimeout_rate")
for row in c.execute("SELECT policy, density, episodes, success_rate, collision_rate, "
                     "off_road_rate, timeout_rate FROM final_evaluations ORDER BY id"):
    print("\t".join(str(v) for v in row))
PY
}

missing=0
for s in $seeds; do
    for m in $methods; do
        if [[ ! -f "$out/$m-s$s.tsv" ]]; then
            missing=1
            if [[ -n "${TABLE_ONLY:-}" ]]; then
                echo "TABLE_ONLY: no record $out/$m-s$s.tsv (method $m, seed $s)" >&2
                exit 1
            fi
        fi
    done
done
if [[ $missing == 1 ]]; then
    if [[ -z "${OGR:-}" ]]; then
        cargo build --release --quiet   # the Rust side at opt-level 3: a quick stage in minutes
    fi
    ogr="${OGR:-target/release/ogr}"
    export OGR_HIGHWAY_ENV_PYTHON="${OGR_HIGHWAY_ENV_PYTHON:-$(scripts/highway-env-venv.sh)}"
    registry="$out/registry-with-sim-reward.toml"
    cat observation_registry.toml - > "$registry" <<'TOML'

[[variable]]
name = "sim_reward"
type = "float"
unit = ""
range = [-10.0, 10.0]
description = "The external simulator's own reward of this step (highway-env's `_reward`)."
default = 0.0
source = "sim_reward"
TOML
    printf 'eval_episodes = %s\n' "$episodes" > "$out/ogr.toml"
    printf 'eval_episodes = %s\nmethod = "vanilla-ppo"\nreward_audit = false\n' "$episodes" > "$out/ppo.toml"
    for s in $seeds; do
        for m in $methods; do
            run="$m-s$s"
            [[ -f "$out/$run.tsv" ]] && continue
            case $m in
                ogr) args=(train --simulator highway-env --config "$out/ogr.toml") ;;
                meta) args=(train --simulator highway-env-meta --config "$out/ogr.toml") ;;
                ppo) args=(--registry "$registry" train --simulator highway-env
                           --config "$out/ppo.toml" --reward bridge/highway_env_reward.rhai) ;;
                *) echo "unknown method \`$m\` in METHODS (ogr, ppo, meta)" >&2; exit 2 ;;
            esac
            [[ -f "$out/$run/report.md" ]] || "$ogr" "${args[@]}" --preset "$preset" --seed "$s" \
                --out "$out/$run" > "$out/$run.log" 2>&1
            record "$run" "$m"
        done
    done
fi
python3 - "$out" "$methods" $seeds <<'PY'
import csv, math, sys
out, methods, seeds = sys.argv[1], sys.argv[2].split(), sys.argv[3:]
names = {"ogr": "OGR", "ppo": "PPO (highway-env reward)", "meta": "OGR, meta-actions"}
def high(run):
    with open(f"{out}/{run}.tsv") as f:
        rows = csv.DictReader((line for line in f if not line.startswith("#")), delimiter="\t")
        r = next(r for r in rows if r["policy"] == "final" and r["density"] == "high")
    return (int(r["episodes"]), float(r["success_rate"]),
            float(r["collision_rate"]) + float(r["off_road_rate"]), float(r["timeout_rate"]))
runs = {(m, s): high(f"{m}-s{s}") for m in methods for s in seeds}
print("| seed | episodes | " + " | ".join(f"{names[m]} SR / CR / TOR %" for m in methods) + " |")
print("|---|---:|" + "---:|" * len(methods))
for s in seeds:
    f = lambda r: " / ".join(f"{100 * v:.1f}" for v in r[1:])
    print(f"| {s} | {runs[methods[0], s][0]} | " + " | ".join(f(runs[m, s]) for m in methods) + " |")
if "ppo" in methods:
    for m in (m for m in methods if m != "ppo"):
        for k, name in ((1, "SR"), (2, "CR"), (3, "TOR")):
            d = [100 * (runs[m, s][k] - runs["ppo", s][k]) for s in seeds]
            mean = sum(d) / len(d)
            se = (math.sqrt(sum((x - mean) ** 2 for x in d) / (len(d) - 1) / len(d))
                  if len(d) > 1 else float("nan"))
            print(f"paired {name} difference ({names[m]} − PPO): {mean:+.1f} ± {se:.1f} "
                  f"points (mean ± standard error, {len(d)} seeds)")
PY
