"""Quasi-static time stepping with automatic cut-back.

Each interval of the requested time grid is one step; when Newton fails (no convergence, an
inverted element, a singular tangent) the interval is split into shorter *real* time steps
(the Prony recursion and the fibre rate see the shorter steps), halving up to
``max_cutbacks`` times, and the step size grows back after successes. When the cut-backs are
exhausted a :class:`StepFailure` names the time, the step and the residual history.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fullfe.fem.newton import NewtonOptions, newton
from fullfe.fem.problem import Problem

SLOW = 1e30  # s: the step length of a history-free, rate-free equilibrium


class StepFailure(RuntimeError):
    """Newton failed at a time step after all cut-backs."""

    def __init__(self, t: float, step: int, dt: float, residuals: list[float], reason: str):
        self.t, self.step, self.dt, self.residuals, self.reason = t, step, dt, residuals, reason
        hist = ", ".join(f"{r:.2e}" for r in residuals)
        super().__init__(f"step {step} to t = {t:.6g} s failed with sub-step dt = {dt:.3g} s after "
                         f"all cut-backs: {reason}; residual history [N]: [{hist}]")


@dataclass
class StepInfo:
    """What the solver needed for one requested step."""

    t: float
    substeps: int
    iterations: int  # Newton iterations summed over the sub-steps
    residuals: list[float] = field(default_factory=list)  # of the last sub-step


@dataclass
class Solution:
    """Converged states at the requested times."""

    times: np.ndarray
    u: np.ndarray  # (n_times, n_nodes, 2)
    reactions: np.ndarray  # (n_times, ndof): f_int - f_ext at the constrained dofs (N)
    info: list[StepInfo]


def _same(dt: float, last: float) -> bool:
    """Equal step lengths (up to the round-off of a uniform time grid)."""
    return abs(dt - last) <= 1e-9 * dt


def extrapolation_rate(rates: list[np.ndarray]) -> np.ndarray:
    r"""The mean rate over the next step of the polynomial through the last states, from the
    velocities ``rates`` (oldest first) of up to three steps of one length: with backward
    differences of :math:`v_n`, :math:`u_{n+1} - u_n = \Delta t\,(v_n + \nabla v_n
    + \nabla^2 v_n)`, i.e. :math:`v_n`, :math:`2v_n - v_{n-1}` and :math:`3v_n - 3v_{n-1}
    + v_{n-2}` for one, two and three rates (first, second and third order)."""
    if len(rates) >= 3:
        return 3.0 * rates[-1] - 3.0 * rates[-2] + rates[-3]
    if len(rates) == 2:
        return 2.0 * rates[-1] - rates[-2]
    return rates[-1]


def _check_times(times) -> np.ndarray:
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size < 1 or not np.all(np.isfinite(times)):
        raise ValueError(f"times must be a finite 1-D array, got shape {times.shape}")
    if np.any(np.diff(times) <= 0):
        k = int(np.argmax(np.diff(times) <= 0))
        raise ValueError(f"time steps must be > 0: times[{k}] = {times[k]}, "
                         f"times[{k + 1}] = {times[k + 1]}")
    return times


class QuasiStatic:
    """Stepper for a :class:`Problem`; ``activation(t)`` gives the fibre activation in [0, 1]."""

    def __init__(self, problem: Problem, activation: Callable[[float], float] | None = None,
                 options: NewtonOptions | None = None):
        self.problem = problem
        self.activation = activation or (lambda t: 0.0)
        self.opts = options or NewtonOptions()
        self.asm = problem.assembler()
        self.free = ~problem.constrained()
        self.velocity = np.zeros(self.asm.ndof)  # of every dof at the last step, for the guess
        self.rates: list[np.ndarray] = []  # the last (up to 3) velocities, steps of one length
        self.act_rates: list[float] = []  # the activation's rates over the same steps
        self.last_a = 0.0  # the activation at the last converged state
        self.last_dt = 0.0
        self.quadratic: float | None = None  # Newton's r1 / r0^2 in the last solve

    def _a(self, t: float) -> float:
        a = float(self.activation(t))
        if not (np.isfinite(a) and 0.0 <= a <= 1.0):
            raise ValueError(f"activation at t = {t:.6g} s is {a!r}; allowed: [0, 1]")
        return a

    def start(self, t0: float):
        """Equilibrium at ``t0`` with no history and zero fibre rate: returns
        ``(u, states, f_int)``.

        It is solved as an infinitely slow step (``dt`` = 1e30 s): the Prony gains
        :math:`(1-e^{-x})/x` and the fibre rate vanish, so the stress is the relaxed
        (long-term) one of the history-free state, with its consistent tangent.
        """
        u = np.zeros(self.asm.ndof)
        self.last_a = self._a(t0)
        res = self._solve(u, self.asm.init_states(u), SLOW, t0)
        if not res.converged:
            raise StepFailure(t0, 0, 0.0, res.residuals, res.reason)
        return res.u, self.asm.init_states(res.u), res.f_int

    def _solve(self, u, states, dt, t, extrapolate=False):
        """Newton for the state at ``t``, from ``u`` (the state at ``t - dt``) or, with
        ``extrapolate``, from ``u`` extrapolated from the last steps of this length by the
        polynomial through them (:func:`extrapolation_rate`; :meth:`_guess_rate` picks its
        order). The quadratic-convergence constant of the last solve lets Newton check a first
        correction predicted to converge with the residual alone
        (:func:`fullfe.fem.newton.newton`'s ``quadratic``)."""
        a = self._a(t)
        evaluate = lambda v: self.asm.residual_tangent(v, states, dt, a)  # noqa: E731
        residual = None  # a residual-only path, where the assembler has one
        if hasattr(self.asm, "residual"):
            residual = lambda v: self.asm.residual(v, states, dt, a)  # noqa: E731
        u1 = self.problem.prescribed(t, u)
        u0 = u + self._guess_rate(t, dt) * dt if extrapolate else u
        res = newton(evaluate, u0, u1, self.free, self.problem.external_force(t), self.opts,
                     residual=residual, quadratic=self.quadratic if extrapolate else None)
        if len(res.residuals) >= 2 and res.residuals[0] > 0:
            self.quadratic = res.residuals[1] / res.residuals[0] ** 2
        return res

    def _guess_rate(self, t: float, dt: float) -> np.ndarray:
        """The extrapolation rate towards ``t``: of the orders the last steps of length ``dt``
        allow (up to three), the one whose extrapolation of the *activation* over these steps
        predicts ``a(t)`` best, the higher on a tie. The state follows the activation: on a
        smooth history that is the third order (the guess off by O(dt^4)); at an edge of a
        pulse or a step, where a high order overshoots, a lower one."""
        if not (self.rates and _same(dt, self.last_dt)):
            return self.velocity
        target = self._a(t) - self.last_a
        errors = [abs(target - dt * extrapolation_rate(self.act_rates[-k:]))
                  for k in range(1, len(self.rates) + 1)]
        best = min(errors)
        k = max(k for k, e in enumerate(errors, start=1) if e <= best * (1 + 1e-9) + 1e-15)
        return extrapolation_rate(self.rates[-k:])

    def step(self, u, states, t0: float, t1: float, k: int):
        """Advance from ``t0`` to ``t1`` with cut-back.

        Returns ``(u, states, f_int, fields, info)`` at ``t1``.
        """
        t, dt, cuts = t0, t1 - t0, 0
        info = StepInfo(t1, 0, 0)
        while t < t1 - 1e-12 * (t1 - t0):
            dt = min(dt, t1 - t)
            res = self._solve(u, states, dt, t + dt, extrapolate=True)
            info.iterations += res.iterations
            if not res.converged and np.any(self.velocity):
                res = self._solve(u, states, dt, t + dt)  # without the extrapolated guess
                info.iterations += res.iterations
            if not res.converged:
                cuts += 1
                if cuts > self.opts.max_cutbacks:
                    raise StepFailure(t + dt, k, dt, res.residuals, res.reason)
                dt *= 0.5
                continue
            a1 = self._a(t + dt)
            states, fields = self.asm.update_states(res.u, states, dt, a1)
            v = (res.u - u) / dt  # every dof: a moving support is extrapolated too
            keep = _same(dt, self.last_dt)
            self.rates = (self.rates[-2:] if keep else []) + [v]
            self.act_rates = (self.act_rates[-2:] if keep else []) + [(a1 - self.last_a) / dt]
            self.velocity, self.last_dt, self.last_a = v, dt, a1
            u, t, f = res.u, t + dt, res.f_int
            info.substeps += 1
            info.residuals = res.residuals
            if res.iterations <= 5:
                dt *= 2.0
        return u, states, f, fields, info


def solve_quasistatic(problem: Problem, times, activation=None, options=None,
                      callback: Callable | None = None, stepper=QuasiStatic) -> Solution:
    """Solve ``problem`` through ``times``; the first is the initial instant (equilibrium with
    no history and zero fibre rate).

    ``callback(k, t, u, states, fields, info)`` is called at every time, the first included,
    with the converged displacement, internal states and Gauss-point fields (per group:
    F-bar (ne, q, 2, 2), PK2 and volumetric PK2 in Voigt order (ne, q, 6)).
    """
    times = _check_times(times)
    qs = stepper(problem, activation, options)
    u, states, f = qs.start(times[0])
    fixed = ~qs.free
    react = lambda f, t: np.where(fixed, f - problem.external_force(t), 0.0)  # noqa: E731
    us, reacts, infos = [u], [react(f, times[0])], [StepInfo(times[0], 0, 0)]
    if callback is not None:
        fields = qs.asm.update_states(u, states, SLOW, qs._a(times[0]))[1]
        callback(0, times[0], u, states, fields, infos[0])
    for k in range(1, times.size):
        u, states, f, fields, info = qs.step(u, states, times[k - 1], times[k], k)
        us.append(u)
        reacts.append(react(f, times[k]))
        infos.append(info)
        if callback is not None:
            callback(k, times[k], u, states, fields, info)
    return Solution(times, np.stack(us).reshape(times.size, -1, 2), np.stack(reacts), infos)
