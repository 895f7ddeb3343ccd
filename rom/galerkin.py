r"""The reduced (Galerkin, optionally hyper-reduced) operator and one quasi-static step of it.

With the displacement :math:`u = \Phi q` on the free dofs (zero on the supports), the reduced
internal force and tangent are sums over a set of elements :math:`\mathcal E` with weights
:math:`w_e`, evaluated with the full model's element kernel (one constitutive code):

.. math::
    R(q) = \sum_{e\in\mathcal E} w_e\,\Phi_e^T r_e(\Phi_e q), \qquad
    K_r(q) = \sum_{e\in\mathcal E} w_e\,\Phi_e^T K_e(\Phi_e q)\,\Phi_e,

:math:`\Phi_e` (8, r) being the rows of :math:`\Phi` at the element's dofs. Every element
:math:`w_e = 1` is the plain Galerkin model. Elements with :math:`w_e = 0` are evaluated only
for their internal states and outputs (the support elements give the reaction force, the RoI
elements the pressure and strains), as fullfe/MODEL.md's notes ask.

Newton uses only the elements with a positive weight (they come first in each group); one
stress update of every evaluated element per step (:func:`outputs`) advances the internal
states and gives the outputs. :func:`start` and :func:`step` are one quasi-static step each:
the first instant an infinitely slow (history-free, rate-free) equilibrium, then the full
model's time discretisation (Eq. 13 for Prony; the fibre rate with the material's lag,
which is the FE's backward difference when it is 0). :mod:`rom.dynamics` drives them
through a history with diffrax.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from fullfe.element import (
    deformation_gradients,
    element_init_state,
    element_residual,
    element_residual_tangent,
    element_update,
)
from fullfe.materials.kinematics import det2
from fullfe.quasistatic import SLOW

_EL = (None, 0, 0, 0, 0, None, None)  # vmap over elements: material and (dt, a) shared


class GroupOperator(NamedTuple):
    """The evaluated elements of one material group."""

    phi: jax.Array  # (n, 8, r): basis rows at the element dofs (zero rows on supports)
    dNdX: jax.Array  # (n, q, 4, 2)
    wdet: jax.Array  # (n, q)
    weight: jax.Array  # (n,): hyper-reduction weight in the reduced residual
    force: jax.Array  # (n, 8): force output = -thickness * sum(force * r_e)
    roi: jax.Array  # (m,) int: rows whose Gauss-point fields are returned (RoI elements)


class ReducedOperator(eqx.Module):
    """Materials and evaluated elements of every group, and the out-of-plane thickness.

    In each group the elements with a positive weight come first: ``n_weighted[g]`` of them
    enter the reduced residual, the others (support and RoI elements of zero weight) only the
    outputs.
    """

    materials: tuple
    groups: tuple
    thickness: float
    n_weighted: tuple = eqx.field(static=True)

    @property
    def n_modes(self) -> int:
        return int(self.groups[0].phi.shape[-1])


class NewtonControl(NamedTuple):
    r"""Newton stops when :math:`\|\delta q\| \le` ``xtol`` :math:`\|q\|` + ``xatol``.

    ``max_iter``: evaluations of the reduced residual per attempt; a trial step is halved at
    most ``max_halvings`` times (when it inverts an element or, in the damped attempt, does not
    lower the residual). The tangent of an earlier evaluation is reused (chord steps) while the
    residual falls by at least a factor ``refresh`` per evaluation; a slower fall recomputes it.
    ``tangent_each_step``: a fresh tangent at each step's first evaluation instead of the last
    step's (robust too, but about 1.5x slower on the default model). A chord step must lower
    the residual: before that rule, chord steps that were accepted while raising it made
    every fall-back fail at a step of NL5_A1.0 and of the cross-validation fold without
    NL10_A1.0.
    """

    xtol: float = 1e-8
    xatol: float = 1e-14
    max_iter: int = 25
    max_halvings: int = 8
    refresh: float = 0.1
    tangent_each_step: bool = False


DEFAULT_CONTROL = NewtonControl()


def element_u(go: GroupOperator, q):
    """Nodal displacements (n, 4, 2) of the group's elements at reduced coordinates ``q``."""
    return (go.phi @ q).reshape(-1, 4, 2)


def init_states(op: ReducedOperator, q):
    """Initial (history-free) internal states of the evaluated elements at ``q``."""
    init = jax.vmap(element_init_state, in_axes=(None, 0, 0, 0))
    return tuple(init(mat, element_u(go, q), go.dNdX, go.wdet)
                 for mat, go in zip(op.materials, op.groups, strict=True))


def _weighted(op: ReducedOperator, states):
    """Per group: (material, the weighted elements' operator rows, their states)."""
    for mat, go, st, n in zip(op.materials, op.groups, states, op.n_weighted, strict=True):
        head = slice(0, n)
        yield mat, jax.tree.map(lambda x: x[head], go._replace(roi=go.roi[:0])), \
            jax.tree.map(lambda x: x[head], st)  # noqa: B023 (used at once)


def residual_tangent(op: ReducedOperator, q, states, dt, a):
    """Reduced residual (r,), tangent (r, r) and the smallest Gauss-point J."""
    R, K, jmin = 0.0, 0.0, jnp.inf
    for mat, go, st in _weighted(op, states):
        r, Ke, jm = jax.vmap(element_residual_tangent, in_axes=_EL)(
            mat, element_u(go, q), go.dNdX, go.wdet, st, dt, a)
        wphi = go.weight[:, None, None] * go.phi
        R = R + jnp.einsum("eir,ei->r", wphi, r)
        K = K + jnp.einsum("eir,eij,ejs->rs", wphi, Ke, go.phi)
        jmin = jnp.minimum(jmin, jnp.min(jm))
    return R * op.thickness, K * op.thickness, jmin


def residual(op: ReducedOperator, q, states, dt, a):
    """Reduced residual (r,) and the smallest Gauss-point J (no tangent: about 4x cheaper)."""
    R, jmin = 0.0, jnp.inf
    for mat, go, st in _weighted(op, states):
        u_e = element_u(go, q)
        r = jax.vmap(element_residual, in_axes=_EL)(mat, u_e, go.dNdX, go.wdet, st, dt, a)
        R = R + jnp.einsum("eir,ei->r", go.weight[:, None, None] * go.phi, r.reshape(-1, 8))
        J = det2(jax.vmap(deformation_gradients)(u_e, go.dNdX))
        jmin = jnp.minimum(jmin, jnp.min(J))
    return R * op.thickness, jmin


# growth of |R| a trial may cause, per attempt: full Newton from the extrapolated guess, full
# Newton from the last converged state (the full model's retry), then monotone damped Newton
_GROWTH = (jnp.inf, jnp.inf, 1.0)


def newton(op: ReducedOperator, guess, q_last, states, dt, a, K0, ctl: NewtonControl):
    r"""Newton on :math:`R(q) = 0` with fall-backs: ``(q, K, evaluations, converged)``.

    ``K0`` is the last tangent (of the previous step): an evaluation recomputes the tangent
    only when the previous one did not lower :math:`\|R\|` by the factor ``ctl.refresh``
    (chord steps otherwise; the converged solution is the same, the tangent only steers).
    Attempt 0 starts from ``guess``, as the full model. If it fails, attempt 1 restarts from
    ``q_last`` and attempt 2 is damped Newton from ``q_last``: a trial :math:`q + \alpha\,
    \delta q` is kept only when it lowers :math:`\|R\|`, else :math:`\alpha` is halved. (With
    an indefinite tangent, the active fibre's, the Galerkin tangent can be nearly singular and
    a full step jump far.) A failed attempt always recomputes the tangent. A trial that inverts
    an element is halved in every attempt. Never raises inside jit: when every attempt fails,
    ``converged = False``.
    """
    growth = jnp.asarray(_GROWTH)

    def small(q, dq, rn):
        return jnp.isfinite(rn) & (jnp.linalg.norm(dq) <= ctl.xtol * jnp.linalg.norm(q)
                                   + ctl.xatol)

    def cond(c):
        q, dq, rn, alpha, it, total, attempt, K, fresh = c
        return ~small(q, dq, rn) & (attempt < len(_GROWTH))

    def body(c):
        q, dq, rn, alpha, it, total, attempt, K, fresh = c
        trial = q + alpha * dq

        def with_tangent(_):
            return residual_tangent(op, trial, states, dt, a)

        def without(_):
            R, jmin = residual(op, trial, states, dt, a)
            return R, K, jmin

        R, K_new, jmin = jax.lax.cond(fresh, with_tangent, without, None)
        rt, new_dq = jnp.linalg.norm(R), -jnp.linalg.solve(K_new, R)
        # a chord step (old tangent) must lower |R|; one that does not is discarded and the
        # tangent recomputed at the last accepted point (not blamed on the step)
        accept = (jnp.isfinite(rt) & jnp.all(jnp.isfinite(new_dq)) & (jmin > 0)
                  & (rt < jnp.where(fresh, growth[attempt], 1.0) * rn))
        stale = ~fresh & ~accept
        # (near convergence |R| stalls at round-off: that is not slow)
        tiny = jnp.linalg.norm(new_dq) <= 10 * (ctl.xtol * jnp.linalg.norm(trial) + ctl.xatol)
        slow = accept & (rt > ctl.refresh * rn) & ~tiny
        q, dq = jnp.where(accept, trial, q), jnp.where(accept, new_dq, dq)
        rn = jnp.where(accept, rt, rn)
        alpha = jnp.where(accept, 1.0, jnp.where(stale, 0.0, 0.5 * alpha))
        it = it + accept
        fail = ~stale & ((alpha < 0.5**ctl.max_halvings) | (it >= ctl.max_iter))
        # a failed attempt restarts at q_last with a zero step: its first trial is q_last
        q, dq = jnp.where(fail, q_last, q), jnp.where(fail, 0.0, dq)
        rn, alpha = jnp.where(fail, jnp.inf, rn), jnp.where(fail, 0.0, alpha)
        fresh = stale | slow | fail | (attempt > 0)
        return (q, dq, rn, alpha, jnp.where(fail, 0, it), total + 1, attempt + fail, K_new,
                fresh)

    zero = jnp.zeros_like(guess)
    c = (guess, zero, jnp.array(jnp.inf), jnp.array(1.0), 0, 0, 0, K0,
         jnp.array(ctl.tangent_each_step))
    # the first trial is the guess itself (alpha * zero step)
    q, dq, rn, _, _, total, attempt, K, _ = jax.lax.while_loop(cond, body, c)
    return q + dq, K, total, small(q, dq, rn)


def outputs(op: ReducedOperator, q, states, dt, a):
    """At a converged ``q``, one stress update of every evaluated element: the new states,
    the force (N) and, per group, the RoI elements' (F-bar, S, S_vol) at the Gauss points
    (``None`` for a group without RoI elements)."""
    new, fields, force = [], [], 0.0
    for mat, go, st in zip(op.materials, op.groups, states, strict=True):
        r, s, Fb, S, S_vol = jax.vmap(element_update, in_axes=_EL)(
            mat, element_u(go, q), go.dNdX, go.wdet, st, dt, a)
        force = force - op.thickness * jnp.sum(go.force * r.reshape(-1, 8))
        new.append(s)
        # (None for a group without RoI elements: no zero-size arrays, which lax.map's
        # batching cannot reshape)
        fields.append((Fb[go.roi], S[go.roi], S_vol[go.roi]) if go.roi.shape[0] else None)
    return tuple(new), force, tuple(fields)


class StepState(NamedTuple):
    """What one quasi-static step carries to the next: the reduced coordinates now and before
    (for the extrapolated guess), the last step length and the last tangent."""

    q: jax.Array
    q_prev: jax.Array
    dt_prev: jax.Array
    K: jax.Array


def start(op: ReducedOperator, a0, ctl: NewtonControl = DEFAULT_CONTROL):
    """The first instant: a step of length :data:`~fullfe.quasistatic.SLOW` from the
    history-free state at ``q = 0`` (Prony gains and fibre rate vanish: the full model's
    relaxed start). Returns ``(StepState, states, force, fields, iterations, converged)``."""
    q = jnp.zeros(op.n_modes)
    states = init_states(op, q)
    K = residual_tangent(op, q, states, SLOW, a0)[1]
    st = StepState(q, q, jnp.asarray(SLOW), K)
    return step(op, st, states, SLOW, a0, ctl)


def step(op: ReducedOperator, st: StepState, states, dt, a, ctl: NewtonControl):
    """One quasi-static step of length ``dt`` to activation ``a``: equilibrium by Newton from
    the full model's extrapolated guess, then the stress update of every evaluated element.
    Returns ``(StepState, states, force, fields, iterations, converged)``."""
    guess = st.q + (st.q - st.q_prev) * (dt / st.dt_prev)
    q1, K, it, ok = newton(op, guess, st.q, states, dt, a, st.K, ctl)
    new, force, fields = outputs(op, q1, states, dt, a)
    return StepState(q1, st.q, jnp.asarray(dt, dtype=q1.dtype), K), new, force, fields, it, ok
