r"""The reduced model in time: the internal variables as ODE states, integrated by diffrax.

The reduced problem is a semi-explicit index-1 DAE. Its differential states live at the
Gauss points of the evaluated elements (``fullfe/MODEL.md``'s continuous form, and the lag
of the fibre stretch rate):

.. math::
    \dot z_p = -(z_p + \tilde S(q))/\tau_p \quad (z_p = H_p - \tilde S,\ \text{deviatoric and
    volumetric}), \qquad \dot\ell = (\lambda(q) - \ell)/\varepsilon,

and the reduced coordinates :math:`q` are algebraic: :math:`R(q; z, v, a(t)) = 0` with
:math:`v = (\lambda - \ell)/\varepsilon` in :math:`f_V`. Differentiating the equilibrium
would need :math:`\dot q`, which :math:`f_V` depends on: that is why the lag is there
(fullfe/MODEL.md's note); :math:`\varepsilon` is ``[rom] rate_lag``.

:class:`QuasiStaticSolver` is a diffrax solver for this DAE, one step :math:`t_0 \to t_1`:
the equilibrium is solved at :math:`t_1` (reduced Newton, :func:`rom.galerkin.step`) with
:math:`z` advanced by the exponential integrator of its linear ODE, :math:`\tilde S`
interpolated linearly over the step (which is exactly the full model's Eq. 13, so Prony has
no error beyond the full model's), and :math:`\ell` by implicit Euler (L-stable:
:math:`v_1 = (\lambda_1 - \ell_0)/(\varepsilon + h)`, the full model's backward difference as
:math:`\varepsilon \to 0`). The DAE's error against the full model is therefore
:math:`O(\varepsilon/h)` in the fibre rate, measured in ``tests/test_rom_dynamics.py`` and
the README. diffrax drives the steps (``StepTo`` on the full model's time grid, ``SaveAt``
there), the activation is a ``LinearInterpolation`` of the samples, and a failed Newton
solve ends the solve with diffrax's ``nonlinear_divergence`` result instead of raising.

The state ``y`` carries, beside the internal variables, the algebraic :math:`q` and the
step's outputs (force, RoI fields, Newton evaluations, converged flag), so that ``SaveAt``
returns everything a query needs.
"""

from __future__ import annotations

from typing import ClassVar, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from fullfe.element import cbar
from fullfe.materials.kinematics import plane_strain_c
from fullfe.materials.laws import MuscleState

from . import galerkin
from .galerkin import DEFAULT_CONTROL, NewtonControl, ReducedOperator, StepState


class Y(NamedTuple):
    """The solver's state at one instant (all floating point, so it interpolates)."""

    states: tuple  # per group: internal states of the evaluated elements' Gauss points
    q: jax.Array  # (r,) reduced coordinates (the algebraic unknowns)
    force: jax.Array  # () N
    fields: tuple  # per group: (F-bar, S, S_vol) of the RoI elements
    iterations: jax.Array  # () Newton evaluations of the step
    converged: jax.Array  # () 1.0 when the step's Newton solve converged


def _y(st: StepState, states, force, fields, it, ok) -> Y:
    return Y(states, st.q, force, fields, jnp.asarray(it, float), jnp.asarray(ok, float))


def rates(op: ReducedOperator, y: Y) -> Y:
    r"""The continuous form at ``y``, in the structure of ``y``: in each muscle state's ``H``,
    ``L`` and ``lam`` slots :math:`\dot z_H`, :math:`\dot z_L` (with :math:`z = H - \tilde
    S`) and :math:`\dot\ell` at the evaluated Gauss points; zero for the algebraic parts.

    With :math:`\tilde S` the hyperelastic stress stored at the same instant,
    :math:`\dot z_p = -(z_p + \tilde S)/\tau_p = -H_p/\tau_p`; :math:`\dot\ell` needs
    :math:`\lambda(q)`. (The solver does not call this: it is the ODE the step integrates,
    and a test checks the step against it.)
    """
    out = []
    for mat, go, st in zip(op.materials, op.groups, y.states, strict=True):
        zero = jax.tree.map(jnp.zeros_like, st)
        if not isinstance(st, MuscleState):
            out.append(zero)
            continue
        c = jax.vmap(jax.vmap(plane_strain_c))(
            jax.vmap(cbar)(galerkin.element_u(go, y.q), go.dNdX, go.wdet))
        lam = jax.vmap(jax.vmap(mat.fibre_stretch))(c)
        tau = mat.tau[None, None, :, None]
        lag = jnp.where(mat.rate_lag > 0, mat.rate_lag, jnp.inf)  # eps = 0: no ODE for l
        out.append(zero._replace(H=-st.H / tau, L=-st.L / tau, lam=(lam - st.lam) / lag))
    zeros = jax.tree.map(jnp.zeros_like, y)
    return zeros._replace(states=tuple(out))


class QuasiStaticSolver(diffrax.AbstractSolver):
    """One step of the reduced DAE: equilibrium at the step's end, internal variables by the
    exponential integrator (Prony) and implicit Euler (the rate lag). Order 1 (the lag)."""

    op: ReducedOperator
    ctl: NewtonControl = eqx.field(static=True, default=DEFAULT_CONTROL)

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.LocalLinearInterpolation

    def order(self, terms):
        return 1

    def init(self, terms, t0, t1, y0, args):
        a1 = args.evaluate(t1)
        K = galerkin.residual_tangent(self.op, y0.q, y0.states, t1 - t0, a1)[1]
        return StepState(y0.q, y0.q, jnp.asarray(galerkin.SLOW, y0.q.dtype), K)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del terms, made_jump
        out = galerkin.step(self.op, solver_state, y0.states, t1 - t0, args.evaluate(t1),
                            self.ctl)
        y1 = _y(*out)
        result = diffrax.RESULTS.where(out[-1], diffrax.RESULTS.successful,
                                       diffrax.RESULTS.nonlinear_divergence)
        return y1, None, dict(y0=y0, y1=y1), out[0], result

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


def solve_history(op: ReducedOperator, times, activation, ctl: NewtonControl = DEFAULT_CONTROL):
    """Reduced solution through ``times`` (nt,) under ``activation`` (nt,) values, by
    :func:`diffrax.diffeqsolve`. Returns a dict of per-time arrays: ``q`` (nt, r), ``force``
    (nt,), ``fields`` (per group (F-bar, S, S_vol) of the RoI elements), ``iterations``
    (nt,) and ``converged`` (nt,) (False from a failed step on)."""
    y0 = _y(*galerkin.start(op, activation[0], ctl))
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: rates(op, y)), QuasiStaticSolver(op, ctl),
        t0=times[0], t1=times[-1], dt0=None, y0=y0,
        args=diffrax.LinearInterpolation(times, activation),
        saveat=diffrax.SaveAt(ts=times, fn=_saved), stepsize_controller=diffrax.StepTo(ts=times),
        max_steps=times.shape[0] - 1, adjoint=diffrax.ForwardMode(), throw=False)
    ys = sol.ys  # after a failed step diffrax stops: the rest is inf, so not converged
    ys["converged"] = jnp.cumprod(ys["converged"] == 1.0).astype(bool)
    return ys


def _saved(t, y: Y, args) -> dict:
    """What is saved at each output time: everything but the internal states."""
    return {"q": y.q, "force": y.force, "fields": y.fields, "iterations": y.iterations,
            "converged": y.converged}


solve = jax.jit(solve_history, static_argnames="ctl")
"""Jitted :func:`solve_history` (one history)."""


def _solve_many(op, times, activations, ctl=DEFAULT_CONTROL, batch_size=None):
    if batch_size is not None:
        batch_size = min(int(batch_size), activations.shape[0])
    return jax.lax.map(lambda a: solve_history(op, times, a, ctl), activations,
                       batch_size=batch_size)


solve_batch = jax.jit(_solve_many, static_argnames=("ctl", "batch_size"))
"""Jitted :func:`solve_history` over activation histories (n_profiles, nt): ``batch_size``
profiles at a time are vmapped (``None``: one at a time, a sequential loop in one call)."""
