"""A trained run's policy, acting on the environments' observations."""

from __future__ import annotations

import os

import numpy as np

from ogr_rs import _native


class Policy:
    """The final policy of a run directory, or a checkpoint directory's
    (docs/CHECKPOINTS.md); observations are normalised as in training."""

    def __init__(self, native):
        self._native = native

    @classmethod
    def load(cls, path) -> "Policy":
        return cls(_native.Policy.load(os.fspath(path)))

    @property
    def path(self) -> str:
        return self._native.path

    @property
    def observation_len(self) -> int:
        return self._native.observation_len

    @property
    def scenario(self) -> str:
        return self._native.scenario

    @property
    def decision_interval(self) -> int:
        return self._native.decision_interval

    def act(self, obs, deterministic: bool = True) -> np.ndarray:
        """The action (3 indices) for one observation, or N × 3 for a batch (N × length)."""
        x = np.ascontiguousarray(obs, dtype=np.float32)
        if x.ndim == 2:
            return self._native.act_batch(x, deterministic)
        return self._native.act(x, deterministic)
