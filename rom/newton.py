r"""Newton for the reduced equilibrium of one step, with the step's history frozen.

Converged when the Newton correction of the current iterate is small,
:math:`\|K^{-1}R(q)\| \le` ``xtol`` :math:`\|q\|` + ``xatol``: the reduced residual measured
in displacement units through the tangent; or when the residual itself is below the full
model's absolute floor ``ratol`` (N: round-off, where a near-zero state cannot meet a relative
test). It is checked at an iterate that was evaluated, so that the accepted iterate's internal
states are those of that evaluation (no update pass).

Two variants, one step each:

- :func:`robust`: full Newton in a ``while_loop``, damped where a trial inverts an element,
  with the full model's divergence guard. It returns ``converged = False`` instead of
  raising; :mod:`rom.dynamics` then cuts the step back.
- :func:`fixed`: a fixed number of full Newton evaluations, no ``while_loop`` and no
  ``cond``, so that ``vmap`` over many histories computes only what each needs; a member
  that it flags as unconverged is solved again by the robust path.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from . import operator as opr

DIVERGENCE = 1e4
"""Give up (and cut back) when |R| exceeds this multiple of its smallest value in the step."""


class NewtonControl(NamedTuple):
    """Newton's control (hashable: a static argument of the jitted solves).

    ``xtol``/``xatol``/``ratol``: the convergence tests above; ``max_iter``: evaluations per step;
    ``max_halvings``: damping halvings of one trial; ``max_cutbacks``: halvings of a step
    (:mod:`rom.dynamics`); ``fixed_evaluations``: of the batched path; ``predictor``:
    ``'activation'`` (the last increment scaled by the activation's) or ``'time'``.
    """

    xtol: float
    xatol: float = 1e-10  # cm: far below any displacement of interest, above round-off
    ratol: float = 1e-9  # N: the full model's absolute residual floor
    max_iter: int = 25
    max_halvings: int = 8
    max_cutbacks: int = 6
    fixed_evaluations: int = 3
    predictor: str = "activation"


class _It(NamedTuple):
    q: jax.Array  # last accepted iterate
    rmin: jax.Array  # the smallest |R| so far (divergence guard)
    K: jax.Array  # the tangent there
    dq: jax.Array  # the Newton correction from q
    alpha: jax.Array  # the trial is q + alpha dq
    fresh: jax.Array  # the trial's evaluation computes the tangent
    parts: tuple  # the accepted evaluation's parts
    evaluations: jax.Array
    halvings: jax.Array
    done: jax.Array
    failed: jax.Array


def _small(q, dq, ctl, rn=jnp.inf):
    return (jnp.linalg.norm(dq) <= ctl.xtol * jnp.linalg.norm(q) + ctl.xatol) | (rn <= ctl.ratol)


LAST = 1e-4
"""A Newton correction below this fraction of ``|q|`` makes the next iterate, by quadratic
convergence, very likely the last: it is checked with the residual alone (no tangent),
as the full model's Newton does."""


def _evaluate(op, x, frozen, a, K, fresh):
    def with_tangent(_):
        return opr.residual_tangent(op, x, frozen, a)

    def without(_):
        R, parts, jmin = opr.residual(op, x, frozen, a)
        return R, K, parts, jmin

    return jax.lax.cond(fresh, with_tangent, without, None)


def robust(op, q0, frozen, a, ctl: NewtonControl):
    """Newton from ``q0``: a tangent at every evaluation but those that quadratic convergence
    predicts to be the last (checked with the residual alone, the last tangent giving the
    correction); a trial that inverts an element or gives a non-finite residual is halved, a
    residual 1e4 times its smallest is divergence. Returns ``(q, K, parts, evaluations,
    converged)``."""
    it = _It(q0, jnp.array(jnp.inf), jnp.zeros((q0.size, q0.size), q0.dtype),
             jnp.zeros_like(q0), jnp.array(0.0), jnp.array(True),
             opr.parts_like(op, frozen, a), jnp.array(0), jnp.array(0), jnp.array(False),
             jnp.array(False))

    def cond(c: _It):
        return ~c.done & ~c.failed

    def body(c: _It):
        x = c.q + c.alpha * c.dq
        R, K, parts, jmin = _evaluate(op, x, frozen, a, c.K, c.fresh)
        rn = jnp.linalg.norm(R)
        dq = -jnp.linalg.solve(K, R)
        sane = jnp.isfinite(rn) & jnp.all(jnp.isfinite(dq)) & (jmin > 0)
        done = sane & _small(x, dq, ctl, rn)
        # a residual-only check that did not converge: the tangent there, before stepping on
        again = sane & ~done & ~c.fresh
        ok = sane & ~again
        halvings = jnp.where(sane, 0, c.halvings + 1)
        n = c.evaluations + 1
        pick = lambda u, v: jax.tree.map(lambda s, t: jnp.where(ok | done, s, t), u, v)  # noqa
        nearly = jnp.linalg.norm(dq) <= LAST * jnp.linalg.norm(x)
        return _It(q=jnp.where(sane, x, c.q),
                   rmin=jnp.where(sane, jnp.minimum(c.rmin, rn), c.rmin),
                   K=pick(K, c.K), dq=jnp.where(ok, dq, c.dq),
                   alpha=jnp.where(again, 0.0, jnp.where(sane, 1.0, 0.5 * c.alpha)),
                   fresh=again | ~sane | (ok & ~nearly), parts=pick(parts, c.parts),
                   evaluations=n, halvings=halvings, done=done,
                   failed=((n >= ctl.max_iter) | (halvings > ctl.max_halvings)
                           | (sane & (rn > DIVERGENCE * c.rmin))))

    out = jax.lax.while_loop(cond, guarded(cond, body), it)
    return out.q, out.K, out.parts, out.evaluations, out.done


def guarded(cond, body):
    """``body`` that leaves a finished member unchanged: under ``vmap`` a ``while_loop`` runs
    until every member's ``cond`` is false, applying the body to those already done."""
    def run(c):
        new = body(c)
        go = cond(c)
        return jax.tree.map(lambda n, o: jnp.where(go, n, o), new, c)

    return run


def fixed(op, q0, frozen, a, ctl: NewtonControl):
    """``ctl.fixed_evaluations`` full Newton evaluations from ``q0`` (a tangent at each), the
    last only checking convergence; no ``while_loop``, no ``cond``. Returns ``(q, K, parts,
    evaluations, converged)``."""
    q = q0
    R, K, parts, jmin = opr.residual_tangent(op, q, frozen, a)
    ok, dq = jmin > 0, -jnp.linalg.solve(K, R)
    for _ in range(ctl.fixed_evaluations - 1):
        q = q + dq
        R, K, parts, jmin = opr.residual_tangent(op, q, frozen, a)
        dq = -jnp.linalg.solve(K, R)
        ok = ok & (jmin > 0)
    converged = ok & jnp.all(jnp.isfinite(dq)) & _small(q, dq, ctl, jnp.linalg.norm(R))
    return q, K, parts, jnp.asarray(ctl.fixed_evaluations), converged
