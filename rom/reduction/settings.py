"""The reduced model's settings: one frozen, validated object built once from ``[rom]``.

Every default lives in the configuration (``fullfe/data/default.toml``, table ``[rom]``),
nowhere else: functions take a :class:`RomSettings`, and a command-line option that changes
one setting makes a copy with :meth:`RomSettings.replace`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from fullfe.base.config import require
from rom.reduced.predictor import PREDICTORS

TANGENTS = ("newton", "chord", "secant")
"""The Newton variants of ``[rom] tangent`` (:mod:`rom.reduced.newton`)."""

ADDED = {"predictor": "activation"}
"""``[rom]`` keys added after models were trained, with the value that those models' solves
had: a model file that records no such key is solved as it was."""


def _positive(value, key: str, integer: bool = False, zero: bool = False) -> float | int:
    kind = int if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kind) or not math.isfinite(value) \
            or value < 0 or (value == 0 and not zero):
        allowed = "an integer" if integer else "a finite number"
        raise ValueError(f"'rom.{key}' must be {allowed} {'>=' if zero else '>'} 0, "
                         f"got {value!r}")
    return value


@dataclass(frozen=True)
class RomSettings:
    """What a reduced model is trained and solved with (``[rom]``; see ``fullfe/MODEL.md``).

    ``training``: the Table-4 profiles (names) whose FE snapshots train the model;
    ``modes``: POD modes (``None``: as many as ``pod_rtol`` keeps); ``pod_rtol``: keep the
    modes with singular value above it times the first; ``normalize``: unit-norm snapshots;
    ``cubature_rtol``: relative training residual of the empirical cubature's greedy NNLS;
    ``cubature_stride``: every how many steps of a training history the cubature is fitted;
    ``rate_lag``: the lag of the fibre stretch rate (s); ``xtol``: Newton's step tolerance;
    ``tangent``: ``"newton"``, ``"chord"`` or ``"secant"`` (:mod:`rom.reduced.newton`);
    ``predictor``: the step's initial guess, ``"activation"``, ``"time"`` or ``"adaptive"``
    (:mod:`rom.reduced.predictor`);
    ``indicator_modes``: the extra POD modes of the error indicator; ``greedy_budget``: FE runs
    the greedy training may add; ``greedy_candidates``: histories it screens;
    ``greedy_per_iteration``: FE runs per iteration (in parallel); ``calibration_runs``: FE runs
    of further candidates that only calibrate the error model; ``length_modes``,
    ``length_greedy_budget``, ``length_greedy_per_iteration`` and ``length_calibration_runs``:
    the POD modes, the greedy's FE runs, its runs per iteration and the calibration runs of
    the model of length histories (:mod:`rom.training.lengths`).
    """

    training: tuple[str, ...]
    modes: int | None
    pod_rtol: float
    normalize: bool
    cubature_rtol: float
    cubature_stride: int
    rate_lag: float
    xtol: float
    tangent: str
    predictor: str
    indicator_modes: int
    greedy_budget: int
    greedy_candidates: int
    greedy_per_iteration: int
    calibration_runs: int
    length_modes: int
    length_greedy_budget: int
    length_greedy_per_iteration: int
    length_calibration_runs: int

    def __post_init__(self):
        from fullfe.muscle.profiles import get_profile

        if not self.training or not all(isinstance(n, str) for n in self.training):
            raise ValueError(f"'rom.training' must be a non-empty list of profile names, got "
                             f"{self.training!r}")
        object.__setattr__(self, "training", tuple(self.training))
        for name in self.training:
            get_profile(name)  # a clear error for an unknown name
        if len(set(self.training)) != len(self.training):
            raise ValueError(f"'rom.training' names a profile twice: {list(self.training)}")
        if self.modes is not None:
            _positive(self.modes, "modes", integer=True)
        _positive(self.pod_rtol, "pod_rtol")
        if not isinstance(self.normalize, bool):
            raise ValueError(f"'rom.normalize' must be true or false, got {self.normalize!r}")
        _positive(self.cubature_rtol, "cubature_rtol")
        _positive(self.cubature_stride, "cubature_stride", integer=True)
        _positive(self.rate_lag, "rate_lag", zero=True)
        _positive(self.xtol, "xtol")
        if self.tangent not in TANGENTS:
            raise ValueError(f"'rom.tangent' must be one of {', '.join(TANGENTS)}, got "
                             f"{self.tangent!r}")
        if self.predictor not in PREDICTORS:
            raise ValueError(f"'rom.predictor' must be one of {', '.join(PREDICTORS)}, got "
                             f"{self.predictor!r}")
        _positive(self.indicator_modes, "indicator_modes", integer=True)
        _positive(self.greedy_budget, "greedy_budget", integer=True, zero=True)
        _positive(self.greedy_candidates, "greedy_candidates", integer=True)
        _positive(self.greedy_per_iteration, "greedy_per_iteration", integer=True)
        _positive(self.calibration_runs, "calibration_runs", integer=True, zero=True)
        _positive(self.length_modes, "length_modes", integer=True)
        _positive(self.length_greedy_budget, "length_greedy_budget", integer=True, zero=True)
        _positive(self.length_greedy_per_iteration, "length_greedy_per_iteration",
                  integer=True)
        _positive(self.length_calibration_runs, "length_calibration_runs", integer=True,
                  zero=True)

    @classmethod
    def from_config(cls, cfg: dict[str, Any]) -> RomSettings:
        """The settings of ``cfg['rom']``: every key required, none unknown."""
        table = require(cfg, "rom", "config")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(table) - set(names))
        if unknown:
            raise ValueError(f"unknown key(s) {unknown} in [rom]; allowed: {', '.join(names)}")
        table = {**ADDED, **table}
        return cls(**{n: require(table, n, "rom") for n in names})

    def replace(self, **changes) -> RomSettings:
        """A copy with ``changes`` (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain data (what a trained model records)."""
        d = dataclasses.asdict(self)
        d["training"] = list(self.training)
        return d
