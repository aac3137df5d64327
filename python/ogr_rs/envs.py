"""The driving scenarios of OGR-rs as gymnasium environments.

``import ogr_rs`` registers them (or name the module: ``gymnasium.make("ogr_rs:ogr_rs/Overtaking-v0")``):

=================================  ===================================================
``ogr_rs/Overtaking-v0``           three-lane overtaking; ``density``, ``speed_mode``
``ogr_rs/Merging-v0``              on-ramp merging; ``density``, ``speed_mode``
``ogr_rs/IntersectionLeft-v0``     unsignalised intersection, turning left; ``density``
``ogr_rs/IntersectionStraight-v0`` ... going straight
``ogr_rs/IntersectionRight-v0``    ... turning right
=================================  ===================================================

The observation is the policy's (``ogr_sim::observation``, float32), the action the
policy's MultiDiscrete ``[5, 5, 3]`` (waypoint, speed, lane); ``step`` runs the MPC
executor for ``decision_interval`` simulation steps (5 at 10 Hz by default, as
``ogr train``), and the reward is the expert reward (engine/rewards/expert.rhai) or
the Rhai/WebAssembly reward given as ``reward=``, evaluated in the sandbox;
``info["rewards"]`` holds each component summed over the decision (highway-env's
convention), ``info["outcome"]`` how an ended episode ended.
"""

from __future__ import annotations

import os
from typing import Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ogr_rs import _native
from ogr_rs.sandbox import _limits, _registry, _source

DENSITIES = ("empty", "low", "medium", "high")
SPEED_MODES = ("mode0", "mode1", "mode2")

#: id → (scenario, movement or None)
SCENARIOS = {
    "ogr_rs/Overtaking-v0": ("overtaking", None),
    "ogr_rs/Merging-v0": ("merging", None),
    "ogr_rs/IntersectionLeft-v0": ("intersection", "left"),
    "ogr_rs/IntersectionStraight-v0": ("intersection", "straight"),
    "ogr_rs/IntersectionRight-v0": ("intersection", "right"),
}


def _task(scenario: str, density: str, speed_mode: str, movement: Optional[str]) -> str:
    if density not in DENSITIES:
        raise ValueError(f"density {density!r} is not one of {', '.join(DENSITIES)}")
    if scenario == "intersection":
        return f"{density}/{movement}"
    if speed_mode not in SPEED_MODES:
        raise ValueError(f"speed_mode {speed_mode!r} is not one of {', '.join(SPEED_MODES)}")
    return f"{density}/{speed_mode}"


def _reward_source(reward):
    """A reward given as a path, Rhai text (a string with ``fn reward`` or a newline),
    or WebAssembly bytes; None for the expert reward."""
    if reward is None:
        return None
    if isinstance(reward, (bytes, bytearray)):
        return _source(wasm=reward)
    if isinstance(reward, os.PathLike) or (isinstance(reward, str) and "\n" not in reward and os.path.exists(reward)):
        return _source(reward)
    return _source(text=reward)


def _native_args(scenario, movement, density, speed_mode, reward, registry, controller, decision_interval, limits):
    return dict(
        scenario=scenario,
        task=_task(scenario, density, speed_mode, movement),
        reward=_reward_source(reward),
        registry=None if registry is None else _registry(registry),
        controller=controller,
        decision_interval=decision_interval,
        limits_json=_limits(limits),
    )


def _seed_from(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**63 - 1))


class OgrDrivingEnv(gym.Env):
    """One OGR-rs driving scenario on one task (``density`` × ``speed_mode`` or movement)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        scenario: str = "overtaking",
        movement: Optional[str] = None,
        density: str = "high",
        speed_mode: str = "mode0",
        reward=None,
        registry=None,
        controller: str = "mpc",
        decision_interval: Optional[int] = None,
        limits=None,
        render_mode: Optional[str] = None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        args = _native_args(scenario, movement, density, speed_mode, reward, registry, controller, decision_interval, limits)
        self._env = _native.NativeEnv(**args)
        self.task = self._env.task
        n = self._env.observation_len
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
        self.action_space = spaces.MultiDiscrete(self._env.action_dims)
        self.reward_components = self._env.components

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        obs = self._env.reset(_seed_from(self.np_random))
        return obs, {"task": self.task}

    def step(self, action):
        obs, reward, terminated, truncated, rewards, outcome = self._env.step(
            [int(a) for a in np.asarray(action).reshape(-1)]
        )
        info = {"rewards": rewards, "task": self.task}
        if outcome is not None:
            info["outcome"] = outcome
            info["is_success"] = outcome == "success"
        return obs, float(reward), bool(terminated), bool(truncated), info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._env.render()
        return None


class OgrVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of one scenario stepped by one native call; an ended episode
    is reset in the same step (gymnasium's ``SAME_STEP`` autoreset:
    ``info["final_obs"]``, ``info["final_info"]``)."""

    metadata = {"render_modes": [], "autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str = "overtaking",
        movement: Optional[str] = None,
        density: str = "high",
        speed_mode: str = "mode0",
        reward=None,
        registry=None,
        controller: str = "mpc",
        decision_interval: Optional[int] = None,
        limits=None,
        render_mode: Optional[str] = None,
    ):
        args = _native_args(scenario, movement, density, speed_mode, reward, registry, controller, decision_interval, limits)
        self._env = _native.NativeVecEnv(num_envs, **args)
        self.num_envs = num_envs
        n = self._env.observation_len
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
        self.single_action_space = spaces.MultiDiscrete([5, 5, 3])
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.render_mode = None

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        if seed is not None:
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(seed)
        obs = self._env.reset(_seed_from(self.np_random))
        return obs, {}

    def step(self, actions):
        a = np.asarray(actions, dtype=np.int64).reshape(self.num_envs, 3)
        obs, rewards, terminated, truncated, ended = self._env.step(a)
        info = {}
        if ended:
            final_obs = np.full(self.num_envs, None, dtype=object)
            mask = np.zeros(self.num_envs, dtype=bool)
            outcomes = np.full(self.num_envs, None, dtype=object)
            for i, last, outcome in ended:
                final_obs[i], mask[i], outcomes[i] = last, True, outcome
            info = {
                "final_obs": final_obs,
                "_final_obs": mask,
                "final_info": {"outcome": outcomes, "_outcome": mask},
                "_final_info": mask,
            }
        return obs, rewards, terminated, truncated, info


def register_envs() -> None:
    """Registers the five scenarios with gymnasium (idempotent)."""
    for env_id, (scenario, movement) in SCENARIOS.items():
        if env_id in gym.registry:
            continue
        kwargs = {"scenario": scenario}
        if movement is not None:
            kwargs["movement"] = movement
        gym.register(
            id=env_id,
            entry_point="ogr_rs.envs:OgrDrivingEnv",
            vector_entry_point="ogr_rs.envs:OgrVectorEnv",
            kwargs=kwargs,
            disable_env_checker=False,
        )
