"""The driving scenarios as gymnasium environments, on the real simulator and MPC."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ogr_rs
from ogr_rs.envs import SCENARIOS


@pytest.mark.parametrize("env_id", sorted(SCENARIOS))
def test_every_scenario_passes_gymnasiums_env_checker(env_id):
    env = gym.make(env_id, density="low", render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def _rollout(env, seed, steps=12):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.integers([5, 5, 3]))
        out.append(obs)
        if term or trunc:
            break
    return np.stack(out)


def test_a_seed_gives_the_same_episode_and_another_seed_another():
    env = gym.make("ogr_rs/Overtaking-v0", density="high", speed_mode="mode1")
    a, b = _rollout(env, 5), _rollout(env, 5)
    assert np.array_equal(a, b)
    assert not np.array_equal(a[0], _rollout(env, 6)[0])


def test_info_rewards_sum_to_the_reward_and_name_the_expert_components():
    env = gym.make("ogr_rs/Merging-v0", density="medium")
    env.reset(seed=1)
    names = set(ogr_rs.Reward.expert().components)
    for _ in range(5):
        _, r, term, trunc, info = env.step(np.array([2, 4, 1]))
        assert set(info["rewards"]) == names
        assert abs(sum(info["rewards"].values()) - r) < 1e-9
        if term or trunc:
            break


def test_a_rhai_reward_replaces_the_expert_reward():
    script = "fn reward(obs) { #{ speed: obs.ego_speed * 0.01, alive: 0.1 } }"
    env = gym.make("ogr_rs/IntersectionLeft-v0", density="empty", reward=script)
    env.reset(seed=2)
    _, r, _, _, info = env.step(np.array([2, 2, 1]))
    assert set(info["rewards"]) == {"speed", "alive"}
    # Five simulation steps per decision: 0.1 each.
    assert abs(info["rewards"]["alive"] - 0.5) < 1e-12
    assert abs(r - sum(info["rewards"].values())) < 1e-12


def test_a_failing_reward_raises_with_its_place():
    script = "fn reward(obs) {\n  #{ bad: 1 / (obs.lane_index - obs.lane_index) }\n}"
    env = gym.make("ogr_rs/Overtaking-v0", reward=script)
    env.reset(seed=0)
    with pytest.raises(ogr_rs.EvalError) as e:
        env.step(np.array([2, 2, 1]))
    assert e.value.kind == "arithmetic" and e.value.line == 2


def test_bad_arguments_are_refused_clearly():
    with pytest.raises(ValueError, match="density"):
        gym.make("ogr_rs/Overtaking-v0", density="rush-hour")
    env = gym.make("ogr_rs/Overtaking-v0")
    env.reset(seed=0)
    with pytest.raises(ogr_rs.OgrError, match="action"):
        env.unwrapped.step(np.array([7, 0, 0]))


def test_render_gives_an_rgb_frame():
    env = gym.make("ogr_rs/IntersectionRight-v0", render_mode="rgb_array")
    env.reset(seed=3)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0


def test_an_episode_ends_with_an_outcome():
    env = gym.make("ogr_rs/Overtaking-v0", density="empty")
    env.reset(seed=4)
    for _ in range(400):
        _, _, term, trunc, info = env.step(np.array([2, 4, 1]))
        if term or trunc:
            assert info["outcome"] in ("success", "collision", "off_road", "timeout")
            return
    pytest.fail("no episode end in 400 decisions")


def test_the_vector_env_steps_like_single_envs_and_resets_ended_ones():
    n = 3
    venv = gym.make_vec("ogr_rs/Overtaking-v0", num_envs=n, vectorization_mode="vector_entry_point", density="low")
    obs, _ = venv.reset(seed=11)
    assert obs.shape == (n, venv.single_observation_space.shape[0])
    assert venv.single_action_space == gym.spaces.MultiDiscrete([5, 5, 3])
    # Environment i of the native vector is the single env reset with seed s + i.
    native = ogr_rs.envs._native
    seed = ogr_rs.envs._seed_from(np.random.default_rng(11))
    single = native.NativeEnv("overtaking", "low/mode0")
    assert np.array_equal(single.reset(seed + 1), obs[1])
    actions = np.tile([2, 3, 1], (n, 1))
    o2, r, term, trunc, _ = venv.step(actions)
    s_obs, s_r, *_ = single.step([2, 3, 1])
    assert np.array_equal(o2[1], s_obs) and r[1] == s_r
    ended = 0
    for _ in range(300):
        o2, r, term, trunc, info = venv.step(actions)
        if (term | trunc).any():
            assert info["_final_obs"].any()
            ended += 1
            break
    assert ended
    assert o2.shape == obs.shape
