"""The reduced model: ``solve(mu)`` gives the full model's outputs from the reduced solution."""

from __future__ import annotations

import time
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from fullfe.history import QUANTITIES, History, roi_column
from fullfe.outputs import point_quantities
from fullfe.profiles import get_profile

from .dynamics import solve, solve_batch
from .galerkin import NewtonControl, ReducedOperator


def activation_history(mu, times: np.ndarray) -> np.ndarray:
    """Activation values at ``times`` of a profile name, spec, callable or array."""
    if isinstance(mu, str):
        mu = get_profile(mu, duration=float(times[-1] - times[0]))
    elif getattr(mu, "duration", None) is not None and not np.isclose(
            mu.duration, times[-1] - times[0]):
        raise ValueError(f"profile '{mu.name}' is defined over {mu.duration} s but the model "
                         f"runs over {times[-1] - times[0]} s")
    if callable(mu):
        a = np.array([float(mu(t)) for t in times])
    else:
        a = np.asarray(mu, dtype=float)
    if a.shape != times.shape or not np.all((a >= 0) & (a <= 1)):
        raise ValueError(f"activation must be {times.shape} values in [0, 1], got {a.shape}")
    return a


@dataclass(frozen=True, eq=False)
class ReducedSolution:
    """One reduced solve: the outputs as a :class:`~fullfe.history.History`, and beside them
    the reduced coordinates ``q`` (nt, r), the Newton evaluations per step, whether each
    step converged (False from a failed step on) and the wall time (after compilation)."""

    history: History
    q: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    wall_s: float

    @property
    def all_converged(self) -> bool:
        return bool(np.all(self.converged))


class ReducedModel:
    """A reduced operator with its time grid and the RoI sampling of the full model."""

    def __init__(self, op: ReducedOperator, times, sampler, roi_rows, belly, N,
                 control: NewtonControl, reductor=None):
        self.op, self.times, self.sampler = op, np.asarray(times, dtype=float), sampler
        self.roi_rows, self.belly, self.N = np.asarray(roi_rows), belly, np.asarray(N)
        self.control, self.reductor = control, reductor

    @property
    def n_modes(self) -> int:
        return self.op.n_modes

    def solve(self, mu) -> ReducedSolution:
        """The outputs of one profile ``mu`` (a name, spec, :class:`Profile`, callable or
        activation values on the model's time grid)."""
        a = activation_history(mu, self.times)
        t0 = time.perf_counter()
        out = solve(self.op, jnp.asarray(self.times), jnp.asarray(a), self.control)
        out = {k: np.asarray(v) if k != "fields" else v for k, v in out.items()}
        return self._finish(out, a, time.perf_counter() - t0)

    def solve_exported(self, mu) -> ReducedSolution:
        """As :meth:`solve`, through the solve exported to the compilation cache folder
        (:mod:`rom.aot`): a new process skips tracing it (what a CLI query wants). Falls
        back to :meth:`solve` without a cache folder."""
        from .aot import exported_solve

        fn = exported_solve(self)
        if fn is None:
            return self.solve(mu)
        a = activation_history(mu, self.times)
        t0 = time.perf_counter()
        out = fn(jnp.asarray(a))
        out = {k: np.asarray(v) if k != "fields" else v for k, v in out.items()}
        return self._finish(out, a, time.perf_counter() - t0)

    def solve_many(self, mus, batch_size: int | None = None) -> list[ReducedSolution]:
        """Outputs of several profiles in one call: ``batch_size`` of them vmapped at a time
        (``None``: one after the other inside the call, fastest on a CPU)."""
        A = np.stack([activation_history(m, self.times) for m in mus])
        t0 = time.perf_counter()
        out = solve_batch(self.op, jnp.asarray(self.times), jnp.asarray(A), self.control,
                          batch_size)
        out = {k: np.asarray(v) if k != "fields" else v for k, v in out.items()}
        wall = time.perf_counter() - t0
        res = []
        for i in range(len(mus)):
            one = {k: (v[i] if k != "fields" else
                       [None if g is None else tuple(f[i] for f in g) for g in v])
                   for k, v in out.items()}
            res.append(self._finish(one, A[i], wall / len(mus)))
        return res

    def roi_outputs(self, fields) -> dict[str, np.ndarray]:
        """The RoI columns from the belly's RoI-element fields (F-bar, S, S_vol), each
        (nt, m, q, ...), averaged by the full model's :class:`~fullfe.outputs.Sampler`."""
        Fb, S, S_vol = (np.asarray(x) for x in fields)
        with np.errstate(invalid="ignore"):  # the steps after a failed one are inf
            qp = point_quantities(Fb, S, S_vol, self.N)  # (nt, m, q) each
        n_belly = self.sampler.wdet.shape[0]
        full = {}
        for k, v in qp.items():
            full[k] = np.full(v.shape[:1] + (n_belly,) + v.shape[2:], np.nan)
            full[k][:, self.roi_rows] = v
        means = self.sampler.rois(full)
        return {roi_column(r, q): means[r][q] for r in means for q in QUANTITIES}

    def _finish(self, out: dict, a: np.ndarray, wall: float) -> ReducedSolution:
        history = History(self.times, a, out["force"],
                          self.roi_outputs(out["fields"][self.belly]))
        return ReducedSolution(history, out["q"], out["iterations"], out["converged"], wall)
