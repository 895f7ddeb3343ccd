"""The reduced model: ``solve(mu)`` gives the full model's outputs from the reduced solution."""

from __future__ import annotations

import time

import jax.numpy as jnp
import numpy as np

from fullfe.outputs import QUANTITIES, point_quantities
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

    def solve(self, mu) -> dict:
        """Outputs of one profile ``mu``: ``force`` (nt,), ``<RoI>_<quantity>`` (nt,), ``q``,
        ``iterations``, ``converged`` and ``wall_s`` (after compilation, if compiled)."""
        a = activation_history(mu, self.times)
        t0 = time.perf_counter()
        out = solve(self.op, jnp.asarray(self.times), jnp.asarray(a), self.control)
        out = {k: np.asarray(v) if k != "fields" else v for k, v in out.items()}
        wall = time.perf_counter() - t0
        return self._finish(out, a, wall)

    def solve_exported(self, mu) -> dict:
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

    def solve_many(self, mus, batch_size: int | None = None) -> list[dict]:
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

    def _finish(self, out: dict, a: np.ndarray, wall: float) -> dict:
        Fb, S, S_vol = (np.asarray(x) for x in out["fields"][self.belly])
        with np.errstate(invalid="ignore"):  # the steps after a failed one are inf
            qp = point_quantities(Fb, S, S_vol, self.N)  # (nt, m, q) each
        res = {"times": self.times, "activation": a, "force": out["force"], "q": out["q"],
               "iterations": out["iterations"], "converged": out["converged"], "wall_s": wall}
        for name, (e, q, w) in self.sampler.roi_index.items():
            order = np.argsort(self.roi_rows)
            rows = order[np.searchsorted(self.roi_rows, e, sorter=order)]
            for k in QUANTITIES:
                res[f"{name}_{k}"] = np.sum(qp[k][:, rows, q] * w, axis=-1)
        return res
