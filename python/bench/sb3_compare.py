"""Stable-Baselines3's PPO against OGR-rs's own PPO on ``ogr_rs/Overtaking-v0``, with
the same reward (the expert reward), network sizes, PPO settings and episode budget,
seed by seed; both policies are evaluated here on the same high-density episodes.

OGR-rs's side is ``ogr train`` with ``method = "vanilla-ppo"`` and the quick preset's
learner, as one uninterrupted training of one policy (one branch, one stage: no branch
selection, no keep-or-advance), so that the two runs differ in the learner only. Its
settings are read from the run's own ``config.toml`` and given to SB3:

* 4 environments × 64 steps per rollout, 4 minibatches (SB3 ``batch_size`` 64),
  8 epochs, γ, GAE λ, clip ε, entropy and value weights, the gradient-norm limit;
* actor and critic MLPs of the same widths and activation (SB3 ``net_arch`` pi / vf);
* running observation and return normalisation (SB3 ``VecNormalize``, frozen at test);
* SB3 has one optimiser: it gets the actor's learning rate (ours: actor and critic
  each their own, see the printed table).

The training tasks are the run's target tasks: high density, the three speed modes
equally (``TaskMix`` draws one per episode). Training stops after the same number of
finished episodes on both sides. Evaluation: ``--eval-episodes`` greedy episodes at high
density, speed modes in turn, seeds 1,000,000 + i, the same for every policy.

    python python/bench/sb3_compare.py --ogr target/debug/ogr --seeds 7 8 9 --out DIR
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
import tomllib

import gymnasium as gym
import numpy as np

import ogr_rs
from ogr_rs.envs import OgrDrivingEnv, SPEED_MODES

EVAL_SEED_BASE = 1_000_000


class TaskMix(gym.Env):
    """One env per high-density speed mode; each episode plays one of them, drawn with
    this env's own generator (the target task distribution, equal weights)."""

    def __init__(self, decision_interval: int, controller: str):
        self.envs = [
            OgrDrivingEnv(density="high", speed_mode=m, decision_interval=decision_interval, controller=controller)
            for m in SPEED_MODES
        ]
        self.observation_space = self.envs[0].observation_space
        self.action_space = self.envs[0].action_space
        self.current = self.envs[0]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.current = self.envs[int(self.np_random.integers(len(self.envs)))]
        return self.current.reset(seed=int(self.np_random.integers(2**62)))

    def step(self, action):
        return self.current.step(action)


def ours_config(episodes: int) -> str:
    """The `--config` laid over `--preset quick`: vanilla PPO, one branch, one stage."""
    return f"""method = "vanilla-ppo"
branches = 1
keep_parent = false
target_test_episodes = 0
test_episodes = 1
clips_per_branch = 0
eval_episodes = 1

[schedule]
total_episodes = {episodes}
orchestrate_every = {episodes}
reward_every = {episodes}
curriculum_every = {episodes}
"""


def train_ours(ogr: str, seed: int, episodes: int, out: str) -> tuple[str, float]:
    run = os.path.join(out, f"ogr-s{seed}")
    cfg = os.path.join(out, "ours.toml")
    with open(cfg, "w") as f:
        f.write(ours_config(episodes))
    t0 = time.perf_counter()
    subprocess.run(
        [ogr, "train", "--preset", "quick", "--config", cfg, "--seed", str(seed), "--out", run],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return run, time.perf_counter() - t0


class StopAfterEpisodes:
    """An SB3 callback factory: stops training once `n` episodes have finished."""

    def __new__(cls, n):
        from stable_baselines3.common.callbacks import BaseCallback

        class _Stop(BaseCallback):
            def __init__(self):
                super().__init__()
                self.episodes = 0

            def _on_step(self) -> bool:
                self.episodes += int(np.sum(self.locals["dones"]))
                return self.episodes < n

        return _Stop()


def train_sb3(cfg: dict, seed: int, episodes: int, torch_threads: int):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(torch_threads)
    ppo = cfg["ppo"]
    n_envs = cfg["envs_per_branch"]
    make = lambda: TaskMix(cfg["decision_interval"], cfg["controller"])  # noqa: E731
    venv = DummyVecEnv([make for _ in range(n_envs)])
    venv.seed(seed)
    venv = VecNormalize(
        venv,
        norm_obs=ppo["norm_obs"],
        norm_reward=ppo["norm_reward"],
        clip_obs=ppo["clip_obs"],
        clip_reward=ppo["clip_reward"],
        gamma=ppo["gamma"],
    )
    activation = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}[ppo["activation"]]
    rollout = n_envs * ppo["num_steps"]
    lr = ppo["actor_lr"]
    model = PPO(
        "MlpPolicy",
        venv,
        learning_rate=(lambda f: lr * f) if ppo["anneal_lr"] else lr,
        n_steps=ppo["num_steps"],
        batch_size=rollout // ppo["num_minibatches"],
        n_epochs=ppo["update_epochs"],
        gamma=ppo["gamma"],
        gae_lambda=ppo["gae_lambda"],
        clip_range=ppo["clip_coef"],
        clip_range_vf=ppo["clip_coef"] if ppo["clip_vloss"] else None,
        normalize_advantage=ppo["norm_adv"],
        ent_coef=ppo["ent_coef"],
        vf_coef=ppo["vf_coef"],
        max_grad_norm=ppo["max_grad_norm"],
        target_kl=ppo.get("target_kl"),
        policy_kwargs=dict(
            net_arch=dict(pi=ppo["actor_hidden"], vf=ppo["critic_hidden"]),
            activation_fn=activation,
            optimizer_kwargs=dict(eps=ppo["adam_eps"]),
        ),
        seed=seed,
        device="cpu",
        verbose=0,
    )
    t0 = time.perf_counter()
    # The step budget is only a ceiling: the callback stops at `episodes` episodes.
    model.learn(total_timesteps=10**9, callback=StopAfterEpisodes(episodes))
    wall = time.perf_counter() - t0
    venv.training = False
    return model, venv, wall


def evaluate(act, cfg: dict, n: int) -> dict:
    """SR / CR / TOR over `n` greedy high-density episodes (speed modes in turn)."""
    envs = [
        OgrDrivingEnv(density="high", speed_mode=m, decision_interval=cfg["decision_interval"], controller=cfg["controller"])
        for m in SPEED_MODES
    ]
    counts = {"success": 0, "collision": 0, "timeout": 0}
    for i in range(n):
        env = envs[i % len(envs)]
        obs, _ = env.reset(seed=EVAL_SEED_BASE + i)
        while True:
            obs, _, term, trunc, info = env.step(act(obs))
            if term or trunc:
                outcome = info["outcome"]
                counts[outcome] = counts.get(outcome, 0) + 1
                break
    return {k: 100.0 * v / n for k, v in counts.items()}


def mean_std(xs):
    return statistics.mean(xs), (statistics.stdev(xs) if len(xs) > 1 else 0.0)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--ogr", required=True, help="the ogr binary")
    p.add_argument("--seeds", type=int, nargs="+", default=[7, 8, 9])
    p.add_argument("--episodes", type=int, default=480)
    p.add_argument("--eval-episodes", type=int, default=99)
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--out", required=True)
    args = p.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rows = []
    for seed in args.seeds:
        run, ours_wall = train_ours(args.ogr, seed, args.episodes, args.out)
        with open(os.path.join(run, "config.toml"), "rb") as f:
            cfg = tomllib.load(f)
        policy = ogr_rs.Policy.load(run)
        ours = evaluate(lambda o: policy.act(o), cfg, args.eval_episodes)
        model, venv, sb3_wall = train_sb3(cfg, seed, args.episodes, args.torch_threads)
        sb3 = evaluate(
            lambda o: model.predict(venv.normalize_obs(o[None, :]), deterministic=True)[0][0],
            cfg,
            args.eval_episodes,
        )
        row = {"seed": seed, "ours": ours, "ours_wall_s": ours_wall, "sb3": sb3, "sb3_wall_s": sb3_wall}
        rows.append(row)
        print(json.dumps(row), flush=True)
    with open(os.path.join(args.out, "sb3_compare.json"), "w") as f:
        json.dump(rows, f, indent=1)
    print()
    print(f"| learner | high SR % | high CR % | high TOR % | training wall s | ({len(rows)} seeds, mean ± std) |")
    print("|---|---:|---:|---:|---:|---|")
    for side, name in (("ours", "OGR-rs PPO (vanilla-ppo)"), ("sb3", "Stable-Baselines3 PPO")):
        cells = []
        for k in ("success", "collision", "timeout"):
            m, s = mean_std([r[side].get(k, 0.0) for r in rows])
            cells.append(f"{m:.1f} ± {s:.1f}")
        m, s = mean_std([r[f"{side}_wall_s"] for r in rows])
        cells.append(f"{m:.0f} ± {s:.0f}")
        print(f"| {name} | " + " | ".join(cells) + " | |")
    diffs = [r["ours"]["success"] - r["sb3"]["success"] for r in rows]
    m, s = mean_std(diffs)
    se = s / len(diffs) ** 0.5 if len(diffs) > 1 else float("nan")
    print(f"\nSR ours − SB3, paired by seed: {m:+.1f} points (standard error {se:.1f})")
    ratio = [r["sb3_wall_s"] / r["ours_wall_s"] for r in rows]
    print(f"training wall time SB3 / ours: {statistics.mean(ratio):.2f}×")
    return 0


if __name__ == "__main__":
    sys.exit(main())
