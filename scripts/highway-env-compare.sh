#!/usr/bin/env bash
# OGR against PPO trained with highway-env's own reward, on highway-env through the
# bridge (docs/SIMULATORS.md § Results): for each seed, `ogr train --simulator
# highway-env` with the OGR method, and the vanilla-ppo method with every branch on
# bridge/highway_env_reward.rhai (highway-env's reward, through a copy of the registry
# with a `sim_reward` variable); then SR / CR / TOR at the highest density per run, the
# paired differences (OGR − PPO, same evaluation seeds) and their standard error.
#
#   scripts/highway-env-compare.sh [OUT_DIR] [PRESET] [SEEDS] [EVAL_EPISODES]
#   scripts/highway-env-compare.sh target/hw-compare tiny "1 2 3" 10
#   OGR=path/to/ogr scripts/highway-env-compare.sh …   # a binary of your own
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-target/hw-compare}"
preset="${2:-tiny}"
seeds="${3:-1 2 3}"
episodes="${4:-10}"
if [[ -z "${OGR:-}" ]]; then
    cargo build --release --quiet   # the Rust side at opt-level 3: a quick stage in minutes
fi
ogr="${OGR:-target/release/ogr}"
export OGR_HIGHWAY_ENV_PYTHON="${OGR_HIGHWAY_ENV_PYTHON:-$(scripts/highway-env-venv.sh)}"
mkdir -p "$out"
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
    [[ -f "$out/ogr-s$s/report.md" ]] || "$ogr" train --simulator highway-env --preset "$preset" \
        --seed "$s" --config "$out/ogr.toml" --out "$out/ogr-s$s" > "$out/ogr-s$s.log" 2>&1
    [[ -f "$out/ppo-s$s/report.md" ]] || "$ogr" --registry "$registry" train --simulator highway-env \
        --preset "$preset" --seed "$s" --config "$out/ppo.toml" \
        --reward bridge/highway_env_reward.rhai --out "$out/ppo-s$s" > "$out/ppo-s$s.log" 2>&1
done
python3 - "$out" $seeds <<'PY'
import math, sqlite3, sys
out, seeds = sys.argv[1], sys.argv[2:]
def high(run):
    c = sqlite3.connect(f"file:{out}/{run}/memory.sqlite?mode=ro", uri=True)
    return c.execute("SELECT episodes, success_rate, collision_rate + off_road_rate, timeout_rate "
                     "FROM final_evaluations WHERE policy = 'final' AND density = 'high'").fetchone()
rows = [(s, high(f"ogr-s{s}"), high(f"ppo-s{s}")) for s in seeds]
print("| seed | episodes | OGR SR / CR / TOR % | PPO (highway-env reward) SR / CR / TOR % |")
print("|---|---:|---:|---:|")
for s, o, p in rows:
    f = lambda r: " / ".join(f"{100 * v:.0f}" for v in r[1:])
    print(f"| {s} | {o[0]} | {f(o)} | {f(p)} |")
for k, name in ((1, "SR"), (2, "CR"), (3, "TOR")):
    d = [100 * (o[k] - p[k]) for _, o, p in rows]
    m = sum(d) / len(d)
    se = math.sqrt(sum((x - m) ** 2 for x in d) / (len(d) - 1) / len(d)) if len(d) > 1 else float("nan")
    print(f"paired {name} difference (OGR − PPO): {m:+.1f} ± {se:.1f} points (mean ± standard error, {len(d)} seeds)")
PY
