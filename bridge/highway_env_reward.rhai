// highway-env's own reward (HighwayEnv._reward, normalised to [0, 1], times on_road),
// as highway-env reports it each step: the PPO baseline of docs/SIMULATORS.md trains on
// it. Reads `sim_reward`, which the shipped registry does not define: the comparison
// script (scripts/highway-env-compare.sh) adds it to a copy.
fn reward(obs) {
    #{ highway_env: obs.sim_reward }
}
