"""A trained run's policy from Python: a tiny `ogr train` run, loaded and acting."""

import os
import pathlib
import shutil
import subprocess

import gymnasium as gym
import numpy as np
import pytest

import ogr_rs


def _ogr(root):
    binary = os.environ.get("OGR_BIN") or shutil.which("ogr")
    if not binary and (root / "target" / "debug" / "ogr").exists():
        binary = str(root / "target" / "debug" / "ogr")
    if not binary:
        pytest.skip("no `ogr` binary (set OGR_BIN)")
    return binary


@pytest.fixture(scope="module")
def run_dir(root, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "r"
    subprocess.run(
        [_ogr(root), "train", "--preset", "tiny", "--seed", "3", "--out", str(out)],
        cwd=root,
        check=True,
        capture_output=True,
    )
    return out


def test_a_run_directory_gives_its_final_policy_acting_on_env_observations(run_dir):
    policy = ogr_rs.Policy.load(run_dir)
    assert policy.scenario == "overtaking"
    assert pathlib.Path(policy.path).is_relative_to(run_dir / "checkpoints")
    env = gym.make("ogr_rs/Overtaking-v0", density="high", decision_interval=policy.decision_interval)
    obs, _ = env.reset(seed=0)
    assert policy.observation_len == obs.shape[0]
    for _ in range(5):
        action = policy.act(obs)
        assert env.action_space.contains(action)
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break
    # The checkpoint directory itself acts the same; greedy acting is deterministic.
    again = ogr_rs.Policy.load(policy.path)
    batch = np.stack([obs, obs * 0.5])
    actions = again.act(batch)
    assert actions.shape == (2, 3)
    assert np.array_equal(actions, policy.act(batch))
    assert np.array_equal(actions[0], policy.act(obs))
    assert np.array_equal(policy.act(obs), policy.act(obs))


def test_a_wrong_observation_or_path_is_refused_naming_it(run_dir, tmp_path):
    policy = ogr_rs.Policy.load(run_dir)
    with pytest.raises(ogr_rs.OgrError, match="observation values"):
        policy.act(np.zeros(3, dtype=np.float32))
    with pytest.raises(ogr_rs.OgrError, match=str(tmp_path / "nothing")):
        ogr_rs.Policy.load(tmp_path / "nothing")
