r"""The reduced solve as a differentiable function of the activation history.

The robust solve (:mod:`rom.reduced.dynamics`) has ``while_loop``\ s (Newton, cut-back) that reverse
mode cannot pass and that forward mode should not: the derivative of a converged Newton solve
is not the derivative of its iterations. It is the implicit function theorem's. At each step
:math:`n` the equilibrium :math:`R(q_n;\ z_{n-1}, q_{n-1}, a_n) = 0` defines :math:`q_n` as a
function of the activation and of the step's frozen history, so

.. math::
    \mathrm dq_n = -K_n^{-1}\,\big(\partial_{a}R\,\mathrm da_n + \partial_{z}R\,\mathrm dz_{n-1}
    + \dots\big), \qquad K_n = \partial_q R(q_n).

:func:`replay` obtains exactly that by one Newton step from the converged coordinates
:math:`Q_n` of the robust solve, held constant: :math:`q_n = Q_n - K_n^{-1}R(Q_n;\dots)` with
:math:`K_n` (the consistent tangent at :math:`Q_n`) also constant. Its value is :math:`Q_n`
(plus a correction within Newton's tolerance) and its derivative is
:math:`-K_n^{-1}\,\partial R` at the root: the implicit derivative. The Newton points'
states follow from :math:`q_n` through the steps (``lax.scan``), and the force and the RoI
fields from all the :math:`q_n` by the observers the solve uses
(:mod:`rom.reduced.observers`), so their derivatives chain through the steps. (The replay
runs on the output grid: at a step the solve cut back, it integrates over the whole step.)

The force inference (:mod:`rom.inference.force`) takes the Jacobian over its few activation
coefficients by forward mode (``jax.jacfwd``: one pass per coefficient, all vectorised);
``tests/rom/test_infer.py`` checks it against central differences of the robust solve.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from fullfe.fem.quasistatic import SLOW
from fullfe.muscle.history import QUANTITIES, ROI_COLUMNS, ROI_NAMES, roi_column
from fullfe.muscle.outputs import point_quantities
from rom.reduced import operator as opr
from rom.reduced.observers import observe


def _newton_step(op, Q, frozen, a):
    """``Q - K^{-1} R(Q)`` with ``Q`` and the tangent ``K`` held constant: the value of the
    converged solve, the implicit function theorem's derivative."""
    Q = jax.lax.stop_gradient(Q)
    K = opr.residual_tangent(op, Q, jax.lax.stop_gradient(frozen),
                             jax.lax.stop_gradient(a))[1]
    R = opr.residual(op, Q, frozen, a)[0]
    return Q - jnp.linalg.solve(jax.lax.stop_gradient(K), R)


def _frozen(op, states, h):
    return tuple(opr.freeze(m, s, h) for m, s in zip(op.materials, states, strict=True))


def replay(op, times, a, Q):
    """The force (nt,) and the RoI points' fields (F-bar, S, S_vol), each (nt, m, ...), of the
    reduced solution through activation values ``a`` (nt,) on ``times``, whose converged
    coordinates are ``Q`` (nt, r) (from the robust solve of the same ``a``): differentiable in
    ``a`` (module docstring). The first instant is the solve's history-free start; the
    outputs follow from the coordinates by the observers the solve uses
    (:mod:`rom.reduced.observers`)."""
    rest = opr.newton_states(op, jnp.zeros(op.n_modes))
    q0 = _newton_step(op, Q[0], _frozen(op, rest, SLOW), a[0])
    newton = opr.newton_states(op, q0)

    def step(newton, x):
        Qn, an, h = x
        frozen = _frozen(op, newton, h)
        q = _newton_step(op, Qn, frozen, an)
        parts = opr.residual(op, q, frozen, an)[1]
        return tuple(opr.advance(m, s, p, h) for m, s, p in
                     zip(op.materials, newton, parts, strict=True)), q

    _, q = jax.lax.scan(step, newton, (Q[1:], a[1:], jnp.diff(times)))
    out = observe(op, times, a, jnp.concatenate([q0[None], q]))
    return out["force"], out["fields"]


def series(fields, force, W, N, columns) -> jax.Array:
    """The requested output ``columns`` (``'force'`` or ``'<RoI>_<q>'``) as (nt, n_columns),
    from :func:`replay`'s force and RoI fields, ``W`` the
    :func:`rom.reduced.model.roi_weights` and ``N`` the fibre direction, in JAX
    (differentiable)."""
    qp = point_quantities(*fields, N, xp=jnp)  # (nt, m) each
    pick = {roi_column(r, q): (q, i) for i, r in enumerate(ROI_NAMES) for q in QUANTITIES}
    out = []
    for c in columns:
        if c == "force":
            out.append(force)
        else:
            q, i = pick[c]
            out.append(qp[q] @ W[i])
    return jnp.stack(out, axis=1)


OUTPUTS = ("force", *ROI_COLUMNS)
"""The columns of :func:`series_jacobian` (all of them: one compilation for any sensor set)."""


@jax.jit
def series_jacobian(op, times, B, theta, Q, W, N):
    """(nt, len(OUTPUTS), k): the derivative of the force and every RoI column (:data:`OUTPUTS`)
    of the activation ``B @ theta`` ((nt, k) basis, (k,) coefficients) with respect to
    ``theta``, by forward mode through :func:`replay` (``Q``: the converged coordinates of
    that activation's robust solve)."""
    def f(th):
        force, fields = replay(op, times, B @ th, Q)
        return series(fields, force, W, N, OUTPUTS)

    return jax.jacfwd(f)(theta)
