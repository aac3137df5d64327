"""OGR-rs from Python.

* :mod:`ogr_rs.sandbox` — reward scripts (Rhai or WebAssembly) checked, evaluated and
  audited in the OGR-rs sandbox: no ``exec`` of generated code in your process.
* :mod:`ogr_rs.envs` — the driving scenarios as gymnasium environments
  (``gymnasium.make("ogr_rs/Overtaking-v0")``, ``Merging-v0``,
  ``Intersection{Left,Straight,Right}-v0``).
* :mod:`ogr_rs.policy` — a trained run's policy acting on observations.
"""

from ogr_rs.errors import CompileError, EvalError, ObservationError, OgrError, RegistryError
from ogr_rs.sandbox import CheckReport, Missing, Read, Registry, Reward, Warning_, check
from ogr_rs.policy import Policy
from ogr_rs import envs as _envs

EXPERT_REWARD = _envs._native.EXPERT_REWARD
EXPERT_REWARD_CASES = _envs._native.EXPERT_REWARD_CASES

_envs.register_envs()

__all__ = [
    "CheckReport",
    "CompileError",
    "EvalError",
    "EXPERT_REWARD",
    "EXPERT_REWARD_CASES",
    "Missing",
    "ObservationError",
    "OgrError",
    "Policy",
    "Read",
    "Registry",
    "RegistryError",
    "Reward",
    "Warning_",
    "check",
]
