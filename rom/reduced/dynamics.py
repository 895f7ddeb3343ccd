r"""The reduced model in time: the internal variables as ODE states, integrated by diffrax.

The reduced problem is a semi-explicit index-1 DAE. Its differential states live at the
evaluated Gauss points (``fullfe/MODEL.md``'s continuous form, and the lag of the fibre
stretch rate):

.. math::
    \dot z_p = -(z_p + \tilde S(q))/\tau_p \quad (z_p = H_p - \tilde S,\ \text{deviatoric and
    volumetric}), \qquad \dot\ell = (\lambda(q) - \ell)/\varepsilon,

and the reduced coordinates :math:`q` are algebraic: :math:`R(q; z, v, a(t)) = 0` with
:math:`v = (\lambda - \ell)/\varepsilon` in :math:`f_V` (``[rom] rate_lag``).

:class:`QuasiStaticSolver` is a diffrax solver for this DAE, one step :math:`t_0 \to t_1`:
the equilibrium is solved at :math:`t_1` by Newton (:mod:`rom.reduced.newton`) with :math:`z`
advanced by the exponential integrator of its linear ODE, :math:`\tilde S` interpolated
linearly over the step (exactly the full model's Eq. 13), and :math:`\ell` by implicit Euler
(L-stable: :math:`v_1 = (\lambda_1 - \ell_0)/(\varepsilon + h)`, the full model's backward
difference as :math:`\varepsilon \to 0`). Its ``robust`` form cuts a step it cannot solve
back into halves (as the full model does, the sub-steps being real shorter steps) before it
gives up; its ``fixed`` form makes a fixed number of Newton evaluations per step, for
batches under ``vmap``. diffrax drives the steps (``StepTo`` on the full model's time grid,
``SaveAt`` there); the activation is a ``LinearInterpolation`` of its samples; a failed step
ends the solve with diffrax's ``nonlinear_divergence`` instead of raising.
"""

from __future__ import annotations

from typing import ClassVar, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from fullfe.fem.quasistatic import SLOW
from fullfe.materials.laws import MuscleState
from rom.reduced import newton, predictor
from rom.reduced import operator as opr
from rom.reduced.newton import Factors, NewtonControl
from rom.reduced.observers import SUBSTEPS, observe_through
from rom.reduced.predictor import Past


class States(NamedTuple):
    """Internal states at the points the loop evaluates: Newton's, per group. (The force,
    RoI and indicator points observe the solution without acting on it: they are evaluated
    after the loop, :mod:`rom.reduced.observers`.)"""

    newton: tuple


class Y(NamedTuple):
    """The solver's state at one instant (all floating point, so it interpolates)."""

    states: States
    q: jax.Array  # (r,) reduced coordinates (the algebraic unknowns)
    iterations: jax.Array  # () Newton evaluations of the step
    tangents: jax.Array  # () of which with a tangent
    cutbacks: jax.Array  # () step halvings the step needed
    converged: jax.Array  # () 1.0 when the step converged


class Carry(NamedTuple):
    """What a step carries to the next: the latest accepted point (the reduced coordinates,
    the activation, the time and the grip's ΔL, zero in an isometric solve) and the points
    before it (the predictor's data, :class:`rom.reduced.predictor.Past`), the last tangent's
    LU factors (Newton's chord keeps them), whether the next step is the start, and the
    intermediate sub-steps of the cut-back steps so far: their end coordinates and times (the
    first :data:`SUBSTEPS`; unused times are inf) and their number."""

    q: jax.Array
    a: jax.Array
    t: jax.Array
    L: jax.Array  # () ΔL_n
    past: Past
    factors: Factors
    first: jax.Array  # () True before the start (:func:`rest`): the next step is the start
    sub_q: jax.Array  # (SUBSTEPS, r)
    sub_t: jax.Array  # (SUBSTEPS,)
    sub_n: jax.Array  # () int

    def advanced(self, q, a, t, factors: Factors, L, guesses) -> Carry:
        """The carry after a step accepted at ``(q, a, t, L)`` (``L`` None: isometric);
        ``guesses``: the step's :func:`predict` candidates, whose errors there are the
        predictor's record."""
        L = self.L if L is None else L
        rec = predictor.record(*guesses, q)
        return self._replace(q=q, a=a, t=t, L=L, factors=factors,
                             past=self.past.pushed(self.q, self.a, self.t, self.L, rec),
                             first=jnp.zeros((), bool))

    def substep(self, q, t, on) -> Carry:
        """With ``q`` at ``t`` kept as an intermediate sub-step where ``on``."""
        k = jnp.minimum(self.sub_n, SUBSTEPS - 1)
        keep = on & (self.sub_n < SUBSTEPS)
        return self._replace(sub_q=jnp.where(keep, self.sub_q.at[k].set(q), self.sub_q),
                             sub_t=jnp.where(keep, self.sub_t.at[k].set(t), self.sub_t),
                             sub_n=self.sub_n + on.astype(self.sub_n.dtype))


def predict(c: Carry, t, a, ctl: NewtonControl):
    """The initial guess of a step to time ``t`` and activation ``a``, by the extrapolation
    ``ctl.predictor`` chooses (:mod:`rom.reduced.predictor`): ``(q, ΔL, guesses)``, the grip's
    ΔL extrapolated as q is (what the guess of q assumes of it), and ``guesses`` every
    candidate's guess of q with its validity (:meth:`Carry.advanced` keeps their errors)."""
    W, valid = predictor.weights(c.past, c.a, c.t, a, t)
    P = predictor.extrapolate(W, c.q, c.past.q)
    miss = jnp.abs(predictor.extrapolate(W, c.a, c.past.a) - a)
    i = predictor.choose(valid, c.past.record, ctl.predictor, miss, a - c.a)
    L = predictor.pick(predictor.extrapolate(W, c.L, c.past.L), i, c.L)
    return predictor.pick(P, i, c.q), L, (P, valid)


UNEXPLAINED = 1e-6
"""A step's grip increment that the guess of q does not follow, as a fraction of the step's
increment, above which the step starts with the consistent predictor
(:func:`rom.reduced.newton.consistent`): at a ramp's onset, end or turn (the whole increment)
and where the extrapolation of a curved ΔL(t) misses; not through a constant-velocity ramp,
which the extrapolation follows to round-off."""


def _guess(op, s, h, a, frozen, ctl, length):
    """The step's Newton guess, the factors it starts from and whether they are to be
    evaluated afresh, the evaluations it cost, the grip's ΔL at its end (None: isometric) and
    the predictor's candidates: the predictor's guess (``q`` at a retry and at the start),
    then, under a length history, the consistent predictor where the grip's increment is not
    what the predictor assumed of it."""
    c = s.carry
    cold = s.retry | c.first
    q1, Lg, guesses = predict(c, s.t + h, a, ctl)
    guess = jnp.where(cold, c.q, q1)
    if length is None:
        return guess, c.factors, cold, 0, None, guesses
    L1 = length(s.t + h)
    Lg = jnp.where(cold, c.L, Lg)
    miss = jnp.abs(L1 - Lg) > UNEXPLAINED * jnp.abs(L1 - c.L)

    def corrected(_):
        q, fac, sane = newton.consistent(op, guess, frozen, a, Lg, L1)
        return q, fac, cold & ~sane, jnp.array(1)

    def kept(_):
        return guess, c.factors, cold, jnp.array(0)

    q, fac, fresh, n = jax.lax.cond(miss, corrected, kept, None)
    return q, fac, fresh, n, L1, guesses


def accept(op, st: States, parts, h) -> States:
    """The Newton points' states after an accepted (sub)step."""
    return States(tuple(opr.advance(m, s, p, h) for m, s, p in
                        zip(op.materials, st.newton, parts, strict=True)))


def _frozen(op, st: States, h):
    return tuple(opr.freeze(m, s, h) for m, s in zip(op.materials, st.newton, strict=True))


class _Sub(NamedTuple):
    t: jax.Array
    h: jax.Array
    carry: Carry
    states: States
    evaluations: jax.Array
    tangents: jax.Array
    cuts: jax.Array
    retry: jax.Array  # the next attempt starts from the last state, not the predictor
    failed: jax.Array


def robust_step(op, c: Carry, st: States, t0, t1, activation, ctl: NewtonControl,
                length=None):
    """From ``t0`` to ``t1`` with cut-back: on a failed Newton solve the (sub)step is halved,
    up to ``ctl.max_cutbacks`` times in a row. Returns ``(Carry, States, (evaluations,
    tangents), cutbacks, converged)``; the carry keeps the intermediate sub-steps' ends.
    Newton starts from the carried tangent factors, except at the start and at a retry (a
    fresh tangent there).

    From :func:`rest` (``c.first``) the step is the start, to the activation at ``t1``: its
    physical length is :data:`~fullfe.fem.quasistatic.SLOW` whatever ``t1 - t0``, and it is not
    cut back (a shorter start has no meaning). ``length``: the grip's ΔL(t) (None:
    isometric), which Newton sees through the lifting."""
    init = _Sub(t0, t1 - t0, c, st, jnp.array(0), jnp.array(0), jnp.array(0),
                jnp.array(False), jnp.array(False))
    end = t1 - 1e-12 * (t1 - t0)

    def cond(s: _Sub):
        return (s.t < end) & ~s.failed

    def body(s: _Sub):
        h = jnp.minimum(s.h, t1 - s.t)
        a = activation(s.t + h)
        load = a if length is None else (a, length(s.t + h))
        first = s.carry.first
        hp = jnp.where(first, jnp.asarray(SLOW, h.dtype), h)  # the physical length
        # the start (cold, as a retry) starts from q: the predictor has no point before it
        frozen = _frozen(op, s.states, hp)
        guess, fac0, fresh, n0, L1, guesses = _guess(op, s, h, a, frozen, ctl, length)
        retried = ~s.retry & ~first  # a failure here is retried from the last state
        guard = jnp.where(retried, newton.EARLY_DIVERGENCE, newton.DIVERGENCE)
        q, fac, parts, n, nt, ok = newton.robust(op, guess, frozen, load, ctl, fac0, fresh,
                                                 guard)
        n, nt = n + n0, nt + n0
        new_st = accept(op, s.states, parts, hp)
        nc = s.carry.advanced(q, a, s.t + h, fac, L1, guesses).substep(
            q, s.t + h, ok & (s.t + h < end))
        pick = lambda u, v: jax.tree.map(lambda x, y: jnp.where(ok, x, y), u, v)  # noqa: E731
        # as the full model: a failure from the extrapolated guess is retried once from the
        # last state, then the step is halved (the start, from rest, is neither)
        halve = ~ok & (s.retry | first)
        cuts = jnp.where(halve, s.cuts + 1, s.cuts)
        return _Sub(jnp.where(ok, s.t + h, s.t), jnp.where(halve, 0.5 * h, s.h),
                    pick(nc, s.carry), pick(new_st, s.states), s.evaluations + n,
                    s.tangents + nt, cuts, ~ok & retried,
                    halve & ((cuts > ctl.max_cutbacks) | first))

    out = jax.lax.while_loop(cond, body, init)
    return out.carry, out.states, (out.evaluations, out.tangents), out.cuts, ~out.failed


def fixed_step(op, c: Carry, st: States, t0, t1, activation, ctl: NewtonControl,
               length=None):
    """From ``t0`` to ``t1`` in one step of :func:`rom.reduced.newton.fixed` (no cut-back)."""
    h = t1 - t0
    a = activation(t1)
    L1 = None if length is None else length(t1)
    load = a if length is None else (a, L1)
    guess, _, guesses = predict(c, t1, a, ctl)
    q, fac, parts, n, nt, ok = newton.fixed(op, guess, _frozen(op, st, h), load, ctl)
    return (c.advanced(q, a, t1, fac, L1, guesses), accept(op, st, parts, h), (n, nt),
            jnp.array(0), ok)


def rest(op, a0) -> tuple[Carry, States]:
    """Before the first instant: ``q = 0``, the states history-free there, and the carry of
    a step that is the start (``first``), at the activation ``a0``."""
    q0 = jnp.zeros(op.n_modes, op.newton[0].G.dtype)
    zero = jnp.zeros((), q0.dtype)
    carry = Carry(q0, jnp.asarray(a0, q0.dtype), zero, zero, Past.empty(q0.size, q0.dtype),
                  Factors.none(q0.size, q0.dtype), jnp.ones((), bool),
                  jnp.zeros((SUBSTEPS, q0.size), q0.dtype),
                  jnp.full(SUBSTEPS, jnp.inf, q0.dtype), jnp.array(0))
    return carry, States(opr.newton_states(op, q0))


def start(op, a0, ctl: NewtonControl):
    r"""The first instant: from :func:`rest`, an infinitely slow step
    (:data:`~fullfe.fem.quasistatic.SLOW`: the Prony gains and the fibre rate vanish), as the
    full model starts; :func:`robust_step` from rest, returning what it returns.

    The full model then re-initialises the states history-free at the solution; the states
    that the slow step leaves are those (the Prony terms :math:`\tau/\text{SLOW}` of the
    stress change, about 1e-30 of it, the lagged stretch its stretch to round-off), so the
    start is one more step of the same loop: :func:`solve_history` makes it the first step of
    its diffrax loop, which compiles one Newton instead of two."""
    carry, st = rest(op, a0)
    t0, t1 = jnp.asarray(-1.0, carry.q.dtype), jnp.asarray(0.0, carry.q.dtype)
    return robust_step(op, carry, st, t0, t1, lambda t: a0, ctl)


def _y(st: States, c: Carry, n, cuts, ok) -> Y:
    """``n``: the step's (evaluations, tangents)."""
    f = lambda x: jnp.asarray(x, c.q.dtype)  # noqa: E731
    return Y(st, c.q, f(n[0]), f(n[1]), f(cuts), f(ok))


def rates(op, y: Y) -> Y:
    r"""The continuous form at ``y``, in the structure of ``y``: in each muscle state's ``H``,
    ``L`` and ``lam`` slots :math:`\dot z_H`, :math:`\dot z_L` (with :math:`z = H - \tilde
    S`) and :math:`\dot\ell` at the evaluated points; zero for the algebraic parts.

    With :math:`\tilde S` the hyperelastic stress stored at the same instant,
    :math:`\dot z_p = -(z_p + \tilde S)/\tau_p = -H_p/\tau_p`; :math:`\dot\ell` needs
    :math:`\lambda(q)`. (The solver does not call this: it is the ODE the step integrates,
    and a test checks the step against it.)
    """
    def one(mat, pts, st):
        zero = jax.tree.map(jnp.zeros_like, st)
        if not isinstance(st, MuscleState):
            return zero
        lam = jax.vmap(mat.fibre_stretch)(opr.point_c(pts, y.q))
        tau = mat.tau[None, :, None]
        lag = jnp.where(mat.rate_lag > 0, mat.rate_lag, jnp.inf)  # eps = 0: no ODE for l
        return zero._replace(H=-st.H / tau, L=-st.L / tau, lam=(lam - st.lam) / lag)

    out = States(tuple(one(m, p, x) for m, p, x in zip(op.materials, op.newton,
                                                       y.states.newton, strict=True)))
    return jax.tree.map(jnp.zeros_like, y)._replace(states=out)


class QuasiStaticSolver(diffrax.AbstractSolver):
    """One step of the reduced DAE: equilibrium at the step's end, internal variables by the
    exponential integrator (Prony) and implicit Euler (the rate lag). Order 1 (the lag).
    ``fixed``: the batched form (:func:`fixed_step`), else :func:`robust_step`."""

    op: opr.CubatureOperator
    carry: Carry  # the first step's (from :func:`rest`)
    ctl: NewtonControl = eqx.field(static=True)
    fixed: bool = eqx.field(static=True, default=False)

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.LocalLinearInterpolation

    def order(self, terms):
        return 1

    def init(self, terms, t0, t1, y0, args):
        return self.carry

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del terms, made_jump
        step = fixed_step if self.fixed else robust_step
        act, length = args if isinstance(args, tuple) else (args, None)
        c, st, n, cuts, ok = step(self.op, solver_state, y0.states, t0, t1, act.evaluate,
                                  self.ctl, None if length is None else length.evaluate)
        y1 = _y(st, c, n, cuts, ok)
        result = diffrax.RESULTS.where(ok, diffrax.RESULTS.successful,
                                       diffrax.RESULTS.nonlinear_divergence)
        return y1, None, dict(y0=y0, y1=y1), c, result

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


FIXED_AFTER = 2
"""The batched (fixed) path solves the first steps robustly: measured, the fixed path's
Newton failed at step 2 of NL10_A1.0 and NL5_A0.7 with 4 evaluations, at no later step."""


def solve_history(op, times, activation, ctl: NewtonControl, fixed: bool = False,
                  length=None):
    """Reduced solution through ``times`` (nt,) under ``activation`` (nt,) values, by
    :func:`diffrax.diffeqsolve`. Returns a dict of per-time arrays: ``q`` (nt, r), ``force``,
    ``fields`` (the RoI points' (F-bar, S, S_vol)), ``indicator`` (the second cubature's
    residual), ``iterations`` (Newton evaluations), ``tangents`` (of them with a tangent),
    ``cutbacks`` and ``converged`` (False from a failed step on; the outputs inf there), and
    ``substeps`` (), the intermediate sub-steps its cut-back steps made (and
    ``substep_times``, the first :data:`SUBSTEPS` of them). The loop solves for
    ``q`` at the Newton points; the force, the RoI fields and the indicator are evaluated
    after it, for the whole history at once (:func:`observed`).

    The loop starts at :func:`rest`, one step before ``times[0]`` (not saved): its first step
    is the start (:func:`start`). ``fixed``: every step with a fixed number of Newton
    evaluations, except the start and the first :data:`FIXED_AFTER`, whose predictor has too
    little history (the first leaves the rest state), which take the robust form.
    ``length``: the grip's ΔL (cm) at ``times`` (None: isometric, the program as before); the
    operator must carry the lifting (:attr:`rom.reduced.operator.Points.lift`)."""
    interp = diffrax.LinearInterpolation(times, activation)
    moved = None if length is None else diffrax.LinearInterpolation(times, length)
    carry, st = rest(op, activation[0])
    grid = jnp.concatenate([(2 * times[0] - times[1])[None], times])  # rest, then times
    k0 = FIXED_AFTER + 1 if fixed else 0  # robust steps before the loop (grid[k0] its start)
    ok, first = jnp.array(True), []
    for k in range(k0):
        carry, st, n, cuts, ok_k = robust_step(op, carry, st, grid[k], grid[k + 1],
                                               interp.evaluate, ctl,
                                               None if moved is None else moved.evaluate)
        ok = ok & ok_k
        first.append(_saved(0, _y(st, carry, n, cuts, ok), None))
    y0 = _y(st, carry, (0, 0), 0, ok)  # not saved: at rest, or first[-1] saved instead
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: rates(op, y)), QuasiStaticSolver(op, carry, ctl, fixed),
        t0=grid[k0], t1=times[-1], dt0=None, y0=y0,
        args=interp if moved is None else (interp, moved),
        saveat=diffrax.SaveAt(ts=grid[max(k0, 1):], fn=_saved, solver_state=True),
        stepsize_controller=diffrax.StepTo(ts=grid[k0:]),
        max_steps=grid.shape[0] - 1 - k0, adjoint=diffrax.ForwardMode(), throw=False)
    ys = sol.ys  # after a failed step diffrax stops: the rest is inf, so not converged
    if fixed:
        ys = jax.tree.map(lambda *a: jnp.concatenate([jnp.stack(a[:-1]), a[-1][1:]]),
                          *first, ys)
    ys["converged"] = jnp.cumprod(ys["converged"] == 1.0).astype(bool)
    return observed(op, times, activation, length, ys, sol.solver_state)


def observed(op, times, activation, length, ys: dict, c: Carry) -> dict:
    """``ys`` with the force, the RoI fields and the indicator's residual at each time
    (:func:`rom.reduced.observers.observe_through`), their points' history integrated
    through the steps and the intermediate sub-steps the final carry ``c`` kept;
    inf from a failed step on; and ``substeps``, how many intermediate sub-steps the solve
    made, with ``substep_times`` (:data:`SUBSTEPS`,), those kept (inf: unused)."""
    out = observe_through(op, times, activation, ys["q"], c.sub_t, c.sub_q, length)
    ok = ys["converged"]
    failed = lambda x: jnp.where(ok.reshape(ok.shape + (1,) * (x.ndim - 1)), x, jnp.inf)  # noqa
    ys.update(jax.tree.map(failed, out))
    ys["substeps"], ys["substep_times"] = c.sub_n, c.sub_t
    return ys


def _saved(t, y: Y, args) -> dict:
    """What is saved at each output time: everything but the internal states."""
    return {"q": y.q, "iterations": y.iterations, "tangents": y.tangents,
            "cutbacks": y.cutbacks, "converged": y.converged}


solve = jax.jit(solve_history, static_argnames=("ctl", "fixed"))
"""Jitted :func:`solve_history` (one history)."""


def _solve_vmap(op, times, activations, ctl: NewtonControl):
    return jax.vmap(lambda a: solve_history(op, times, a, ctl, True))(activations)


solve_vmap = jax.jit(_solve_vmap, static_argnames="ctl")
"""Jitted :func:`solve_history` of the fixed path, vmapped over activation histories
(n_profiles, nt): the batched path (for an accelerator)."""

