r"""The afterloaded isotonic contraction: the top tendon end rests on a stop until the muscle's
force reaches the load, then moves so that the force stays the load.

The top edge is a grip (``fullfe/MODEL.md`` §5.1): every node moves by the same
:math:`u_y = \Delta L`, :math:`u_x = 0`. Its :math:`\Delta L` is not prescribed but found at
each step, by a secant iteration on the full model's own Newton solves (the FE's Newton as it
is, one Dirichlet problem per trial :math:`\Delta L`), so that the bottom reaction, the force,
equals the ``load`` to :data:`FORCE_RTOL`. :math:`\Delta L \le 0`: the stop holds the complex
at its reference length whenever the force would be below the load (the muscle does not lift
it, or sets it down again), and the contraction is isometric there.
"""

from __future__ import annotations

import numpy as np

from fullfe.fem.newton import NewtonResult
from fullfe.fem.quasistatic import QuasiStatic

FORCE_RTOL = 1e-7
"""The force matches the load to this fraction of it."""
MAX_TRIALS = 12
"""Trial lengths per step before the step is cut back."""
FIRST_PROBE = 1e-3
"""cm: the first secant step when no slope dF/dΔL is known yet."""


class IsotonicStepper(QuasiStatic):
    """:class:`~fullfe.fem.quasistatic.QuasiStatic` whose grip length ``cell[0]`` (read by
    the problem's top support) is solved for at each step; ``force_dofs``: the bottom's y
    dofs (force = minus their summed reaction); ``top_dof``: one y dof of the grip;
    ``limit``: the largest shortening (cm) allowed."""

    def __init__(self, problem, activation, options, *, cell: list, load: float,
                 force_dofs: np.ndarray, top_dof: int, limit: float):
        super().__init__(problem, activation, options)
        self.cell, self.load, self.limit = cell, float(load), float(limit)
        self.force_dofs, self.top_dof = force_dofs, int(top_dof)
        self.slope: float | None = None  # dF/dΔL (N/cm) of the last pair of trials

    def _force(self, res: NewtonResult) -> float:
        return -float(np.sum(res.f_int[self.force_dofs]))

    def _trial(self, dL, u, states, dt, t, extrapolate):
        self.cell[0] = float(dL)
        res = super()._solve(u, states, dt, t, extrapolate)
        return res, (self._force(res) - self.load if res.converged else np.nan)

    def _solve(self, u, states, dt, t, extrapolate=False):
        start = float(u[self.top_dof])
        first = None
        if start >= 0.0:  # on the stop: isometric while the force stays below the load
            res, gap = self._trial(0.0, u, states, dt, t, extrapolate)
            if not res.converged or gap <= FORCE_RTOL * self.load:
                return res
            first = (0.0, res, gap)
        return self._lift(start, first, u, states, dt, t, extrapolate)

    def _lift(self, start, first, u, states, dt, t, extrapolate) -> NewtonResult:
        """The step's solve with the grip where the force is the load: a secant iteration on
        the grip's length, kept within [-limit, 0] (0: the stop, where a force below the load
        ends it). ``first``: the trial already made on the stop, or None. The Newton
        iterations of every trial are counted."""
        if first is None:
            guess = start + (self.velocity[self.top_dof] * dt if extrapolate else 0.0)
            a = min(max(guess, -self.limit), 0.0)
            res, ga = self._trial(a, u, states, dt, t, extrapolate)
        else:
            a, res, ga = first
        iterations = res.iterations

        def done(r, ok=True, why=""):
            return NewtonResult(r.u, iterations, r.residuals, ok and r.converged,
                                why or r.reason, r.f_int)

        for _ in range(MAX_TRIALS):
            if not res.converged:
                return done(res)
            if abs(ga) <= FORCE_RTOL * self.load or (a == 0.0 and ga < 0.0):
                return done(res)  # on the load, or back on the stop below it
            k = self.slope if self.slope and self.slope > 0 else None
            b = min(max(a - ga / k if k else a - np.sign(ga) * FIRST_PROBE, -self.limit), 0.0)
            if b == a == -self.limit:  # the force still above the load at the limit
                return done(res, False, f"the load {self.load:g} N would shorten the complex "
                                        f"by more than {self.limit:.3g} cm ([length] "
                                        f"max_change)")
            rb, gb = self._trial(b, u, states, dt, t, extrapolate)
            iterations += rb.iterations
            if rb.converged and b != a:
                self.slope = (gb - ga) / (b - a)
            a, ga, res = b, gb, rb
        return done(res, False, f"the grip's length did not settle on the load "
                                f"{self.load:g} N in {MAX_TRIALS} trials")
