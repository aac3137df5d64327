"""Reward scripts in the OGR-rs sandbox, from Python.

A reward is compiled once against a typed observation registry and evaluated in the
sandbox (Rhai with pure packages only, or WebAssembly with no imports), every
evaluation bounded by the limits (operations, fuel, wall clock, memory): generated
reward code never runs as Python.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Mapping, Optional, Union

import numpy as np

from ogr_rs import _native

PathLike = Union[str, "os.PathLike[str]"]


class Registry:
    """An observation registry: the variables a reward may read."""

    def __init__(self, native):
        self._native = native

    @classmethod
    def embedded(cls) -> "Registry":
        """The registry compiled into the package (the repository's)."""
        return cls(_native.Registry.embedded())

    @classmethod
    def load(cls, path: PathLike) -> "Registry":
        """The registry file at ``path``; raises :class:`RegistryError` naming every problem."""
        return cls(_native.Registry.load(os.fspath(path)))

    @property
    def file(self) -> str:
        return self._native.file

    def variables(self) -> list:
        """Every variable as a dict: name, type, unit, range, default, description."""
        return self._native.variables()

    def names(self) -> list:
        return [v["name"] for v in self.variables()]


def _registry(registry) -> "_native.Registry":
    if registry is None:
        return _native.Registry.embedded()
    if isinstance(registry, Registry):
        return registry._native
    return _native.Registry.load(os.fspath(registry))


def _source(script=None, *, text=None, wasm=None, origin=None):
    if sum(x is not None for x in (script, text, wasm)) != 1:
        raise TypeError("give one of: a script path, text= (Rhai) or wasm= (bytes or .wat text)")
    if script is not None:
        return _native.Source.load(os.fspath(script))
    if text is not None:
        return _native.Source.rhai(text, origin or "<python>.rhai")
    data = wasm.encode() if isinstance(wasm, str) else bytes(wasm)
    return _native.Source.wasm(data, origin or "<python>.wasm")


def _limits(limits: Optional[Mapping]) -> Optional[str]:
    return None if limits is None else json.dumps(dict(limits))


@dataclass(frozen=True)
class Read:
    """A variable the script reads, where it first reads it."""

    name: str
    line: int
    column: int


@dataclass(frozen=True)
class Missing:
    """A variable the script reads that the registry lacks (what a review request asks for)."""

    name: str
    line: int
    column: int
    suggestion: str = ""


@dataclass(frozen=True)
class Warning_:
    """A mistake that does not stop the script (e.g. a bool compared with a number)."""

    file: str
    line: int
    column: int
    message: str
    rendered: str


@dataclass
class CheckReport:
    """What ``ogr reward check`` reports: reads, missing variables, warnings, cost, and
    (when nothing is missing) the components and runtime of the compiled program."""

    origin: str
    kind: str
    sha256: str
    reads: list = field(default_factory=list)
    missing: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    cost: Optional[str] = None
    cost_mean: Optional[float] = None
    cost_budget: Optional[int] = None
    components: Optional[list] = None
    runtime: Optional[str] = None
    not_compiled: Optional[str] = None
    reward: Optional["Reward"] = None
    _source: object = None
    _registry: object = None

    @property
    def ok(self) -> bool:
        """True when the script can run: nothing is missing."""
        return not self.missing

    def request_reviews(self, directory: PathLike, origin: str = "ogr_rs (Python)") -> list:
        """Files a review request for every missing variable in ``directory`` (as
        ``ogr reward check --request`` does): ``[(variable, request id, newly filed)]``."""
        return _native.request_reviews(self._source, self._registry, os.fspath(directory), origin)


def check(
    script=None,
    *,
    text: Optional[str] = None,
    wasm=None,
    origin: Optional[str] = None,
    registry=None,
    scenario: Optional[str] = "overtaking",
    controller: str = "pure-pursuit",
    limits: Optional[Mapping] = None,
) -> CheckReport:
    """Checks a reward as ``ogr reward check`` does: compiled against ``registry`` (a
    :class:`Registry`, a path, or the embedded one), judged on the reference frames of
    ``scenario`` (None: on the registry's defaults only). Raises :class:`CompileError`
    for a script that does not compile; missing variables are reported, not raised."""
    src = _source(script, text=text, wasm=wasm, origin=origin)
    reg = _registry(registry)
    report, native_reward = _native.check(src, reg, scenario, controller, _limits(limits))
    return CheckReport(
        origin=report["origin"],
        kind=report["kind"],
        sha256=report["sha256"],
        reads=[Read(*r) for r in report["reads"]],
        missing=[Missing(*m) for m in report["missing"]],
        warnings=[Warning_(*w) for w in report["warnings"]],
        cost=report["cost"],
        cost_mean=report["cost_mean"],
        cost_budget=report["cost_budget"],
        components=report.get("components"),
        runtime=report.get("runtime"),
        not_compiled=report.get("not_compiled"),
        reward=None if native_reward is None else Reward(native_reward),
        _source=src,
        _registry=reg,
    )


def _kind(column: np.ndarray) -> str:
    if column.dtype == np.bool_:
        return "b"
    if np.issubdtype(column.dtype, np.integer):
        return "i"
    return "f"


class Reward:
    """A compiled reward. Evaluate it on an observation given by variable name (left
    out: the registry's default; derived variables computed), as ``ogr reward test``
    evaluates a case."""

    def __init__(self, native):
        self._native = native

    @classmethod
    def load(cls, script: PathLike, *, registry=None, limits: Optional[Mapping] = None) -> "Reward":
        """Compiles the script file (``.rhai``, ``.wat`` or ``.wasm``)."""
        return cls(_native.Reward.compile(_source(script), _registry(registry), _limits(limits)))

    @classmethod
    def from_text(
        cls, text: str, *, origin: str = "<python>.rhai", registry=None, limits: Optional[Mapping] = None
    ) -> "Reward":
        """Compiles Rhai text."""
        return cls(_native.Reward.compile(_source(text=text, origin=origin), _registry(registry), _limits(limits)))

    @classmethod
    def from_wasm(
        cls, module, *, origin: str = "<python>.wasm", registry=None, limits: Optional[Mapping] = None
    ) -> "Reward":
        """Compiles a WebAssembly module (``.wat`` text or binary bytes)."""
        return cls(_native.Reward.compile(_source(wasm=module, origin=origin), _registry(registry), _limits(limits)))

    @classmethod
    def expert(cls, *, registry=None) -> "Reward":
        """The expert reward of the baselines (engine/rewards/expert.rhai)."""
        return cls.from_text(_native.EXPERT_REWARD, origin="expert.rhai", registry=registry)

    @property
    def components(self) -> list:
        return self._native.components

    @property
    def runtime(self) -> str:
        return self._native.runtime

    @property
    def origin(self) -> str:
        return self._native.origin

    def reads(self) -> list:
        return [Read(*r) for r in self._native.reads()]

    def evaluate(self, obs: Mapping) -> tuple:
        """``(total, {component: value})`` on one observation."""
        return self._native.evaluate(dict(obs))

    def evaluate_batch(self, columns: Mapping) -> tuple:
        """``(totals, {component: values})`` on a batch: one numpy column per variable
        (bool, int or float), all of one length; one sandboxed evaluation per row."""
        names = list(columns)
        cols = [np.asarray(columns[n]) for n in names]
        lengths = {c.shape for c in cols}
        if len(lengths) > 1 or any(c.ndim != 1 for c in cols):
            raise ValueError(f"evaluate_batch: every column must be 1-D and of one length, got {sorted(lengths)}")
        rows = cols[0].shape[0] if cols else 0
        data = np.empty((rows, len(cols)), dtype=np.float64)
        for j, c in enumerate(cols):
            data[:, j] = c
        totals, comps = self._native.evaluate_batch(names, [_kind(c) for c in cols], data)
        return totals, dict(comps)

    def test(self, cases: Union[PathLike, str], *, text: bool = False) -> list:
        """Runs the cases of a TOML file (``ogr reward test``): ``[(name, passed,
        {component: value} with total, failures)]``."""
        if text:
            body, name = cases, "<cases>"
        else:
            name = os.fspath(cases)
            with open(name, encoding="utf-8") as f:
                body = f.read()
        return [(n, ok, dict(vals), fails) for n, ok, vals, fails in self._native.test(body, name)]

    def audit(self, scenario: str = "overtaking", controller: str = "mpc") -> dict:
        """``ogr reward audit``: mean return by outcome on the reference episodes, and
        whether they are ordered success > timeout > stopped > collision."""
        return self._native.audit(scenario, controller)
