"""Environment steps per second from Python: ogr_rs's scenarios (one env, and the native
vector env) against highway-env's highway-v0 and highway-fast-v0, in one process, with
uniformly random actions. Prints a markdown table.

    python python/bench/throughput.py [--seconds 10] [--envs 8]
"""

import argparse
import time

import gymnasium as gym
import numpy as np

import ogr_rs  # noqa: F401 (registers the ids)


def single(env, seconds):
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    space = env.action_space
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        if isinstance(space, gym.spaces.MultiDiscrete):
            a = rng.integers(space.nvec)
        else:
            a = int(rng.integers(space.n))
        _, _, term, trunc, _ = env.step(a)
        steps += 1
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def vector(venv, seconds):
    rng = np.random.default_rng(0)
    venv.reset(seed=0)
    nvec = venv.single_action_space.nvec
    calls, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        venv.step(rng.integers(nvec, size=(venv.num_envs, len(nvec))))
        calls += 1
    return calls * venv.num_envs / (time.perf_counter() - t0)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--envs", type=int, default=8)
    args = p.parse_args()
    rows = []
    for env_id in ("ogr_rs/Overtaking-v0", "ogr_rs/Merging-v0", "ogr_rs/IntersectionLeft-v0"):
        env = gym.make(env_id, density="high")
        rows.append((env_id, "1 env", single(env, args.seconds), 0.5))
        venv = gym.make_vec(env_id, num_envs=args.envs, vectorization_mode="vector_entry_point", density="high")
        rows.append((env_id, f"native vector, {args.envs} envs", vector(venv, args.seconds), 0.5))
    try:
        import highway_env  # noqa: F401

        gym.register_envs(highway_env)
        for env_id in ("highway-v0", "highway-fast-v0"):
            env = gym.make(env_id)
            freq = env.unwrapped.config["policy_frequency"]
            rows.append((env_id, "1 env", single(env, args.seconds), 1.0 / freq))
    except ImportError:
        print("(highway-env is not installed: no highway-v0 row)")
    base = next((r[2] for r in rows if r[0] == "highway-v0"), None)
    print("| environment | form | steps/s | simulated s per step | simulated s per wall s | × highway-v0 (steps/s) |")
    print("|---|---|---:|---:|---:|---:|")
    for env_id, form, sps, dt in rows:
        ratio = f"{sps / base:.0f}×" if base else "-"
        print(f"| {env_id} | {form} | {sps:,.1f} | {dt:g} | {sps * dt:,.1f} | {ratio} |")


if __name__ == "__main__":
    main()
