"""The reduced model: ``solve(mu)`` gives the full model's outputs from the reduced solution."""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import jax
import jax.numpy as jnp
import numpy as np

from fullfe.muscle.history import QUANTITIES, ROI_NAMES, History, roi_column
from fullfe.muscle.outputs import point_quantities
from fullfe.muscle.profiles import Profile, get_profile
from rom.estimate.envelope import beyond, length_beyond
from rom.estimate.indicator import features, vector
from rom.estimate.trust import ErrorEstimate
from rom.reduced.newton import NewtonControl
from rom.reduced.observers import SUBSTEPS
from rom.reduced.operator import CubatureOperator


def activation_history(mu, times: np.ndarray) -> np.ndarray:
    """Activation values at ``times`` of a profile name, spec, callable or array."""
    if isinstance(mu, str):
        mu = get_profile(mu, duration=float(times[-1] - times[0]))
    elif getattr(mu, "duration", None) is not None and not np.isclose(
            mu.duration, times[-1] - times[0]):
        raise ValueError(f"profile '{mu.name}' is defined over {mu.duration} s but the model "
                         f"runs over {times[-1] - times[0]} s")
    if isinstance(mu, Profile):  # evaluates arrays of times
        a = np.asarray(mu(times), dtype=float)
    elif callable(mu):
        a = np.array([float(mu(t)) for t in times])
    else:
        a = np.asarray(mu, dtype=float)
    if a.shape != times.shape or not np.all((a >= 0) & (a <= 1)):
        raise ValueError(f"activation must be {times.shape} values in [0, 1], got {a.shape}")
    return a


@dataclass(frozen=True, eq=False)
class ReducedSolution:
    """One reduced solve: the outputs as a :class:`~fullfe.muscle.history.History`, and beside them
    the reduced coordinates ``q`` (nt, r), the Newton evaluations (and of them the tangents)
    and the step halvings per step, whether each step converged (False from a failed step
    on) and the wall time (after compilation)."""

    history: History
    q: np.ndarray
    iterations: np.ndarray
    cutbacks: np.ndarray
    converged: np.ndarray
    wall_s: float
    estimate: ErrorEstimate | None = None  # the trust estimate (rom.estimate.trust), when computed
    tangents: np.ndarray | None = None  # of the evaluations, those with a tangent, per step

    @property
    def all_converged(self) -> bool:
        return bool(np.all(self.converged))


class ReducedModel:
    """A reduced operator with its time grid and the RoI sampling of the full model."""

    def __init__(self, op: CubatureOperator, times, sampler, roi_points, N,
                 control: NewtonControl, reductor=None):
        self.op, self.times, self.sampler = op, np.asarray(times, dtype=float), sampler
        self.roi_points = tuple(np.asarray(x) for x in roi_points)  # (belly element, point)
        self.N, self.control, self.reductor = np.asarray(N), control, reductor
        self._programs: dict = {}  # exported programs loaded (jitted; None: no cache folder)
        self._roi_weights = None  # (n_RoI, m), on first use (roi_outputs)

    @property
    def n_modes(self) -> int:
        return self.op.n_modes

    def solve(self, mu, length=None) -> ReducedSolution:
        """The outputs of one profile ``mu`` (a name, spec, :class:`Profile`, callable or
        activation values on the model's time grid), isometric or with the grip moved through
        ``length`` (a :class:`~fullfe.muscle.lengths.LengthHistory` or ΔL values on the grid;
        the model must carry the lifting). An answer under a length history is trusted only
        by a model trained and calibrated on such histories, inside their envelope
        (:func:`rom.estimate.envelope.length_beyond`)."""
        from rom.reduced.dynamics import (
            solve,  # diffrax: imported by a solve, not by a query's load
        )

        a = activation_history(mu, self.times)
        dL = None if length is None else np.asarray(
            length(self.times) if callable(length) else length, dtype=float)
        if dL is not None and dL.shape != self.times.shape:
            raise ValueError(f"length values must be one per time of the model's grid "
                             f"({self.times.size}), got shape {dL.shape}")
        t0 = time.perf_counter()
        out = solve(self.op, jnp.asarray(self.times), jnp.asarray(a), self.control,
                    length=None if dL is None else jnp.asarray(dL))
        out = jax.tree.map(np.asarray, out)
        sol = self._finish(out, a, time.perf_counter() - t0, dL)
        env = getattr(self.reductor, "envelope", {}) or {}
        outside = length_beyond(dL, self.times, env, a)
        if outside:  # no calibration covers it
            est = sol.estimate or ErrorEstimate({}, {}, {}, sol.all_converged)
            sol = replace(sol, estimate=ErrorEstimate(
                est.indicators, est.estimated, {g: float("inf") for g in est.upper},
                est.converged, (*est.reasons, *outside)))
        return sol

    def contraction(self, mu):
        """``(activation, ΔL or None)`` on the model's grid of a profile (as :meth:`solve`
        takes it) or of a contraction spec ``'<activation>+<length>'``
        (:func:`fullfe.muscle.lengths.split_contraction`)."""
        if isinstance(mu, str) and "+" in mu:
            from fullfe.muscle.lengths import contraction_length, split_contraction

            return (activation_history(split_contraction(mu)[0], self.times),
                    contraction_length(mu, self.times))
        return activation_history(mu, self.times), None

    def solve_exported(self, mu) -> ReducedSolution:
        """As :meth:`solve`, through the solve exported to the compilation cache folder
        (:mod:`rom.reduced.export`): a new process skips tracing it (what a CLI query wants). Falls
        back to :meth:`solve` without a cache folder."""
        from rom.reduced.export import exported_solve

        fn = self._program("solve", lambda: exported_solve(self))
        if fn is None:
            return self.solve(mu)
        a = activation_history(mu, self.times)
        t0 = time.perf_counter()
        out = jax.tree.map(np.asarray, fn(jnp.asarray(a)))
        return self._finish(out, a, time.perf_counter() - t0)

    def series_jacobian(self, B, theta, Q, W, N) -> np.ndarray:
        """:func:`rom.reduced.differentiable.series_jacobian` of this model (the force
        inference's): through the program exported to the compilation cache folder
        (:mod:`rom.reduced.export`; a new process does not trace it again), loaded once per
        basis size; without a cache folder, the jitted function."""
        from rom.reduced.export import exported_jacobian

        x = tuple(jnp.asarray(v, dtype=float) for v in (B, theta, Q, W, N))
        fn = self._program(("series_jacobian", x[1].shape[0]),
                           lambda: exported_jacobian(self, *x))
        if fn is None:
            from rom.reduced.differentiable import series_jacobian

            return np.asarray(series_jacobian(self.op, jnp.asarray(self.times), *x))
        return np.asarray(fn(*x))

    def _program(self, key, load):
        """The exported program ``key``, jitted, loaded by ``load()`` on first use (once per
        model: later calls reuse it); None without a cache folder."""
        if key not in self._programs:
            fn = load()
            self._programs[key] = None if fn is None else jax.jit(fn)
        return self._programs[key]

    def solve_many(self, mus, vectorize: bool | None = None, workers: int | None = None,
                   done=None) -> list[ReducedSolution]:
        """Outputs of several profiles in one call, in their order. ``vectorize``: ``vmap``
        over the profiles with a fixed number of Newton evaluations per step (the batched
        path), a member it flags as unconverged solved again by the robust path; else robust
        solves (the compiled program of :meth:`solve`: no second compilation), ``workers`` of
        them at a time in threads (default: the usable cores; JAX runs a solve without the
        GIL, so the cores share the batch). ``None`` (default): vectorised where JAX runs on
        an accelerator, threads on a CPU (where they measured faster: ``pennate bench rom``).
        ``done(i, solution)``: called as each profile is solved (progress)."""
        if vectorize is None:
            vectorize = jax.default_backend() != "cpu"
        pairs = [self.contraction(m) for m in mus]
        A = np.stack([a for a, _ in pairs])
        if any(dL is not None for _, dL in pairs):  # one program: ΔL = 0 is the isometric
            zero = np.zeros(self.times.size)
            return self._threaded(A, workers, done, [zero if dL is None else dL
                                                     for _, dL in pairs])
        if not vectorize:
            return self._threaded(A, workers, done)
        from rom.reduced.dynamics import solve_vmap

        t0 = time.perf_counter()
        out = jax.tree.map(np.asarray, solve_vmap(self.op, jnp.asarray(self.times),
                                                  jnp.asarray(A), self.control))
        wall = (time.perf_counter() - t0) / len(mus)
        res = [self._finish(jax.tree.map(lambda v, i=i: v[i], out), A[i], wall)
               for i in range(len(mus))]
        res = [r if r.all_converged else self.solve(A[i]) for i, r in enumerate(res)]
        if done is not None:
            for i, r in enumerate(res):
                done(i, r)
        return res

    def _threaded(self, A: np.ndarray, workers: int | None, done, lengths=None
                  ) -> list[ReducedSolution]:
        n = len(A)
        workers = max(1, min(n, workers or len(os.sched_getaffinity(0))))
        out: list = [None] * n
        lock = threading.Lock()

        def one(i):
            out[i] = self.solve(A[i], None if lengths is None else lengths[i])
            if done is not None:
                with lock:  # one report at a time
                    done(i, out[i])

        if n:
            one(0)  # compiles (once) before the threads share the program
        with ThreadPoolExecutor(workers) as pool:
            for f in [pool.submit(one, i) for i in range(1, n)]:
                f.result()  # re-raises a worker's error
        return out

    def roi_outputs(self, fields) -> dict[str, np.ndarray]:
        """The RoI columns from the RoI points' fields (F-bar, S, S_vol), each (nt, m, ...),
        averaged as the full model's :class:`~fullfe.muscle.outputs.Sampler` averages them
        (:func:`roi_weights`)."""
        Fb, S, S_vol = (np.asarray(x) for x in fields)
        with np.errstate(invalid="ignore"):  # the steps after a failed one are inf
            qp = point_quantities(Fb, S, S_vol, self.N)  # (nt, m) each
            if self._roi_weights is None:
                self._roi_weights = roi_weights(self)
            out = {}
            for q in QUANTITIES:
                bad = ~np.all(np.isfinite(qp[q]), axis=1)  # from a failed step on: inf
                means = np.where(bad[:, None], 0.0, qp[q]) @ self._roi_weights.T
                means[bad] = np.inf
                out.update({roi_column(r, q): means[:, i] for i, r in enumerate(ROI_NAMES)})
            return out

    def _finish(self, out: dict, a: np.ndarray, wall: float, dL=None) -> ReducedSolution:
        history = History(self.times, a, out["force"], self.roi_outputs(out["fields"]))
        return ReducedSolution(history, out["q"], out["iterations"], out["cutbacks"],
                               out["converged"], wall, self.estimate(out, a, dL),
                               out.get("tangents"))

    def features(self, out: dict, a: np.ndarray, dL=None) -> dict | None:
        """The indicator's features of a converged solve (``out``: its saved arrays; ``dL``:
        its length history, None: isometric), or None without an indicator or when the solve
        did not converge."""
        if not self.op.indicator or not np.all(out["converged"]):
            return None
        envelope = getattr(self.reductor, "envelope", {}) or {}
        return features(out, self.n_modes, a, self.times, envelope, dL)

    def estimate(self, out: dict, a: np.ndarray, dL=None) -> ErrorEstimate | None:
        """The solve's :class:`~rom.estimate.trust.ErrorEstimate`: not converged, uncalibrated, or
        the calibrated error model's estimates and bounds (None without an indicator)."""
        if not self.op.indicator:
            return None
        f = self.features(out, a, dL)
        env = getattr(self.reductor, "envelope", {}) or {}
        if f is None:
            return ErrorEstimate.judge({}, {}, {}, False, beyond(a, self.times, env))
        model = getattr(self.reductor, "error_model", None)
        if model is None:
            return ErrorEstimate(f, {}, {}, True, ("no calibrated error model",))
        x = vector(f)
        est, up = model.predict(x)
        outside = beyond(a, self.times, env) + model.beyond(x) + lost_substeps(out)
        if outside:  # no calibration covers it: no bound there
            up = {g: float("inf") for g in up}
        return ErrorEstimate.judge(f, est, up, True, outside)


def roi_weights(model) -> np.ndarray:
    """(n_RoI, m): the RoI means (:class:`~fullfe.muscle.outputs.Sampler`) as weights on the reduced
    model's RoI points (``model.roi_points``), RoIs in :data:`ROI_NAMES` order."""
    e, q = model.roi_points
    index = {(int(a), int(b)): i for i, (a, b) in enumerate(zip(e, q, strict=True))}
    W = np.zeros((len(ROI_NAMES), e.size))
    for r, name in enumerate(ROI_NAMES):
        re, rq, w = model.sampler.roi_index[name]
        for a, b, wi in zip(re, rq, w, strict=True):
            W[r, index[(int(a), int(b))]] += wi
    return W


def lost_substeps(out: dict) -> list[str]:
    """Why a solve's indicator and outputs are not what its loop solved (a reason), when its
    cut-back steps made more sub-steps than the observers keep
    (:data:`rom.reduced.observers.SUBSTEPS`)."""
    n = int(np.asarray(out.get("substeps", 0)))
    if n <= SUBSTEPS:
        return []
    return [f"its cut-back steps made {n} sub-steps, more than the {SUBSTEPS} its outputs "
            f"and indicator integrate over"]


def distrust(sol: ReducedSolution) -> str | None:
    """Why the reduced answer ``sol`` is not trusted, in words (None: it is)."""
    est = sol.estimate
    if sol.all_converged and est is not None and est.trusted:
        return None
    if est is not None and est.reasons:
        return "; ".join(est.reasons)
    return "it did not converge" if not sol.all_converged else "it has no error estimate"


def require_converged(sol: ReducedSolution, name: str) -> ReducedSolution:
    """``sol`` if every step converged, else a clear error naming the step."""
    if not sol.all_converged:
        k = int(np.argmin(sol.converged))
        raise ValueError(f"the reduced model did not converge at step {k} "
                         f"(t = {sol.history.times[k]:.3g} s) for {name}")
    return sol
