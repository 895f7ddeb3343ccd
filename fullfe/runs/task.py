"""One profile of one configuration as a task: what a sweep's worker runs, in a local process
or on a Dask worker (:mod:`fullfe.runs.sweep`, :mod:`fullfe.runs.cluster`), and how its result,
or its failure, comes back."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, NamedTuple

from fullfe.muscle.lengths import LengthHistory
from fullfe.muscle.profiles import Profile

_MODEL: dict[str, Any] = {}
"""The worker process's model, built once per configuration (the whole of it: a worker of
the warm pool, :func:`fullfe.runs.sweep.worker_pool`, serves later sweeps, whose ``[rom]``
or ``[length]`` tables may differ while :func:`~fullfe.base.config.config_hash` does not)."""


def _model(cfg):
    from fullfe import enable_compilation_cache
    from fullfe.muscle.model import build_model

    enable_compilation_cache()
    key = hashlib.sha256(json.dumps(cfg, sort_keys=True, default=str).encode()).hexdigest()
    if key not in _MODEL:
        _MODEL.clear()
        _MODEL[key] = build_model(cfg)
    return _MODEL[key]


class Task(NamedTuple):
    """One profile of one configuration, written under ``out`` (``outputs``: the optional
    files, None: all; ``length``: the top end's length history, None: isometric)."""

    cfg: dict
    profile: Profile
    out: str
    outputs: tuple[str, ...] | None = None
    length: LengthHistory | None = None


def run_one(cfg: dict, profile: Profile, out: str, outputs=None, length=None) -> dict:
    """Worker: run one profile and write its folder. Returns its summary, or a failure."""
    from fullfe.fem.quasistatic import StepFailure
    from fullfe.runs.run import run_profile

    try:
        return run_profile(_model(cfg), profile, out=Path(out), outputs=outputs, length=length)
    except StepFailure as err:
        return {"profile": {"name": profile.name}, "failed": str(err), "t": err.t,
                "residuals": err.residuals}
    except Exception as err:  # noqa: BLE001 - reported, and the other profiles go on
        return {"profile": {"name": profile.name}, "failed": f"{type(err).__name__}: {err}",
                "t": float("nan"), "residuals": []}


def task_result(fut, task: Task) -> dict:
    """The result of a finished future; an exception (a worker killed: BrokenProcessPool,
    Dask's KilledWorker) becomes the task's failure."""
    try:
        return fut.result()
    except Exception as err:  # noqa: BLE001 - reported, and the other profiles go on
        return {"profile": {"name": task.profile.name}, "t": float("nan"),
                "failed": f"{type(err).__name__}: {err}", "residuals": []}
