r"""Newton for the reduced equilibrium of one step, with the step's history frozen.

Converged when the Newton correction of the current iterate is small,
:math:`\|K^{-1}R(q)\| \le` ``xtol`` :math:`\|q\|` + ``xatol``: the reduced residual measured
in displacement units through the tangent; or when the residual itself is below the full
model's absolute floor ``ratol`` (N: round-off, where a near-zero state cannot meet a relative
test). It is checked at an iterate that was evaluated, so that the accepted iterate's internal
states are those of that evaluation (no update pass).

Two variants, one step each:

- :func:`robust`: a chord iteration (simplified Newton) in a ``while_loop``. The tangent's LU
  factors are kept across iterations and across steps, and refreshed only where the chord
  contracts too slowly (:data:`RATE`), where it does not contract (the tangent is then
  evaluated at the same iterate before stepping on), after a trial that inverts an element
  (halved), and at a step that has none (the start, a retry). With ``secant``, each
  residual-only iteration first updates the kept factors by Broyden's rule over the step just
  taken (:meth:`Factors.learned`): where the tangent has changed since it was evaluated (the
  fibres' rate term turns it within a few steps), the update learns the change along the
  directions the iteration explores, at the cost of a rank-one product. Each iteration
  evaluates the residual alone; the convergence test is the one above, with the kept
  factors. It is damped where a trial inverts an element, has the full model's divergence
  guard (sooner on a guess whose failure is retried: :data:`EARLY_DIVERGENCE`) and returns
  ``converged = False`` instead of raising; :mod:`rom.reduced.dynamics`
  then cuts the step back.
- :func:`fixed`: a fixed number of full Newton evaluations, no ``while_loop`` and no
  ``cond``, so that ``vmap`` over many histories computes only what each needs; a member
  that it flags as unconverged is solved again by the robust path.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.linalg import lu_factor, lu_solve

from rom.reduced import operator as opr

DIVERGENCE = 1e4
"""Give up (and cut back) when |R| exceeds this multiple of its smallest value in the step."""

EARLY_DIVERGENCE = 1e2
"""The same, for an attempt whose failure is retried (the predictor's guess: a retry from the
last state follows, :func:`rom.reduced.dynamics.robust_step`). A diverging guess costs 6-25
evaluations before it fails at :data:`DIVERGENCE`; at this multiple it fails sooner, and the
retry, with the full guard, converges as before (counted in ``rom/ROM.md``, Speed: the same
cut-backs, 8-18 % fewer evaluations and 11-22 % fewer tangents on the slowest
histories)."""

RATE = 0.25
"""The chord iteration refreshes its tangent when a correction is more than this fraction of
the one before (a contraction rate this slow costs more residuals than a tangent saves);
with a rate below it, the convergence test's correction is within 1/(1 - RATE) of the
error of the iterate."""


NEAR = 1e-4
"""Where the correction is more than this fraction of ``|q|`` the next evaluation has a fresh
tangent (quadratic convergence from there); nearer, the kept factors iterate on."""


class NewtonControl(NamedTuple):
    """Newton's control (hashable: a static argument of the jitted solves).

    ``xtol``/``xatol``/``ratol``: the convergence tests above; ``max_iter``: evaluations per step;
    ``max_halvings``: damping halvings of one trial; ``max_cutbacks``: halvings of a step
    (:mod:`rom.reduced.dynamics`); ``fixed_evaluations``: of the batched path; ``predictor``:
    the step's initial guess (:mod:`rom.reduced.predictor`); ``chord``: keep the tangent's
    factors across iterations and steps (:func:`robust`), else a fresh tangent at every
    evaluation that is not within :data:`NEAR` of convergence; ``secant`` (with ``chord``):
    the kept factors updated by Broyden's rule at each iteration.
    """

    xtol: float
    xatol: float = 1e-10  # cm: far below any displacement of interest, above round-off
    ratol: float = 1e-9  # N: the full model's absolute residual floor
    max_iter: int = 25
    max_halvings: int = 8
    max_cutbacks: int = 6
    fixed_evaluations: int = 3
    predictor: str = "activation"
    chord: bool = False
    secant: bool = False


UPDATES = 16
"""The most secant updates one tangent's factors keep; past them the chord iterates on
without learning until a tangent is refreshed."""


class Factors(NamedTuple):
    r"""A reduced tangent's LU factors (:func:`jax.scipy.linalg.lu_factor`) and the secant
    updates since it was evaluated: the inverse they stand for is
    :math:`H = E_m\cdots E_1 K^{-1}`, :math:`E_i = I + w_i s_i^T` (Broyden's good update in
    product form, :meth:`learned`), applied with one LU solve and :math:`m` rank-one
    products."""

    lu: jax.Array  # (r, r)
    piv: jax.Array  # (r,)
    w: jax.Array  # (UPDATES, r)
    s: jax.Array  # (UPDATES, r)
    m: jax.Array  # () int: updates kept

    @staticmethod
    def none(r: int, dtype) -> Factors:
        z = jnp.zeros((UPDATES, r), dtype)
        return Factors(jnp.eye(r, dtype=dtype), jnp.arange(r, dtype=jnp.int32), z, z,
                       jnp.array(0, jnp.int32))

    @staticmethod
    def of(K) -> Factors:
        z = jnp.zeros((UPDATES, K.shape[0]), K.dtype)
        return Factors(*lu_factor(K), z, z, jnp.array(0, jnp.int32))

    def solve(self, R):
        """:math:`H R`."""
        v = lu_solve((self.lu, self.piv), R)
        return jax.lax.fori_loop(0, self.m, lambda i, v: v + self.w[i] * (self.s[i] @ v), v)

    def learned(self, s, v, dq):
        r"""The factors with Broyden's update by the step ``s`` just taken, and the new
        correction's :math:`H'R`. ``v`` is :math:`HR` at the step's end, ``dq`` the correction
        :math:`-HR_0` at its start, so :math:`Hy = v + dq` for the change :math:`y = R - R_0`
        of the residual without another solve; the update
        :math:`H' = (I + w s^T) H`, :math:`w = (s - Hy)/(s^T H y)`, makes :math:`H' y = s`
        and leaves :math:`H` unchanged on the vectors :math:`u` with :math:`s^T H u = 0`.
        Unchanged where :math:`s^T H y` vanishes or the updates are full
        (:data:`UPDATES`)."""
        Hy = v + dq
        den = s @ Hy
        ok = (jnp.abs(den) > 1e-12 * jnp.linalg.norm(s) * jnp.linalg.norm(Hy)) \
            & (self.m < UPDATES)
        w = (s - Hy) / jnp.where(ok, den, 1.0)
        k = jnp.minimum(self.m, UPDATES - 1)
        new = self._replace(w=self.w.at[k].set(w), s=self.s.at[k].set(s), m=self.m + 1)
        out = jax.tree.map(lambda a, b: jnp.where(ok, a, b), new, self)
        return out, jnp.where(ok, v + w * (s @ v), v)


class _It(NamedTuple):
    q: jax.Array  # last accepted iterate
    rmin: jax.Array  # the smallest |R| so far (divergence guard)
    factors: Factors  # the tangent's, kept
    dq: jax.Array  # the correction from q
    alpha: jax.Array  # the trial is q + alpha dq
    fresh: jax.Array  # the trial's evaluation computes (and factors) the tangent
    last: jax.Array  # |dq| of the last correction with these factors (inf: none yet)
    seen: jax.Array  # q was evaluated in this step
    parts: tuple  # the accepted evaluation's parts
    evaluations: jax.Array
    tangents: jax.Array
    halvings: jax.Array
    done: jax.Array
    failed: jax.Array


def _small(q, dq, ctl, rn=jnp.inf):
    return (jnp.linalg.norm(dq) <= ctl.xtol * jnp.linalg.norm(q) + ctl.xatol) | (rn <= ctl.ratol)


def _evaluate(op, x, frozen, a, factors: Factors, fresh):
    def with_tangent(_):
        R, K, parts, jmin = opr.residual_tangent(op, x, frozen, a)
        return R, Factors.of(K), parts, jmin

    def without(_):
        R, parts, jmin = opr.residual(op, x, frozen, a)
        return R, factors, parts, jmin

    return jax.lax.cond(fresh, with_tangent, without, None)


def robust(op, q0, frozen, a, ctl: NewtonControl, factors: Factors, fresh,
           divergence=DIVERGENCE):
    """The chord iteration from ``q0`` with the tangent ``factors`` (``fresh``: evaluate a
    tangent at ``q0`` instead), giving up where |R| exceeds ``divergence`` times its smallest
    value. Returns ``(q, factors, parts, evaluations, tangents, converged)``."""
    it = _It(q0, jnp.array(jnp.inf, q0.dtype), factors, jnp.zeros_like(q0),
             jnp.array(0.0, q0.dtype), jnp.asarray(fresh) | (not ctl.chord),
             jnp.array(jnp.inf, q0.dtype), jnp.array(False),
             opr.parts_like(op, frozen, a), jnp.array(0), jnp.array(0), jnp.array(0),
             jnp.array(False), jnp.array(False))

    def cond(c: _It):
        return ~c.done & ~c.failed

    def body(c: _It):
        x = c.q + c.alpha * c.dq
        R, fac, parts, jmin = _evaluate(op, x, frozen, a, c.factors, c.fresh)
        rn = jnp.linalg.norm(R)
        v = fac.solve(R)
        if ctl.chord and ctl.secant:  # the kept factors learn from the step just taken
            learn = ~c.fresh & c.seen & jnp.isfinite(rn) & (jmin > 0)
            fac, v = jax.tree.map(lambda u, w: jnp.where(learn, u, w),
                                  fac.learned(x - c.q, v, c.dq), (fac, v))
        dq = -v
        dn = jnp.linalg.norm(dq)
        sane = jnp.isfinite(rn) & jnp.all(jnp.isfinite(dq)) & (jmin > 0)
        done = sane & _small(x, dq, ctl, rn)
        far = dn > NEAR * jnp.linalg.norm(x)  # far from converged: Newton's quadratic steps
        # kept factors whose correction is far or did not shrink (without the chord: a
        # residual-only check that did not converge): the tangent here, before stepping on
        shrunk = (dn < c.last) if ctl.chord else jnp.array(False)
        again = sane & ~done & ~c.fresh & (far | ~shrunk)
        ok = sane & ~again
        slow = ~c.fresh & (dn > RATE * c.last)  # the kept factors contract slowly
        renew = ok & ~done & (far | slow)
        halvings = jnp.where(sane, 0, c.halvings + 1)
        n = c.evaluations + 1
        pick = lambda u, v: jax.tree.map(lambda s, t: jnp.where(ok | done, s, t), u, v)  # noqa
        return _It(q=jnp.where(sane, x, c.q),
                   rmin=jnp.where(sane, jnp.minimum(c.rmin, rn), c.rmin),
                   factors=jax.tree.map(lambda s, t: jnp.where(sane, s, t), fac, c.factors),
                   dq=jnp.where(ok, dq, c.dq),
                   alpha=jnp.where(again, 0.0, jnp.where(sane, 1.0, 0.5 * c.alpha)),
                   fresh=again | ~sane | renew,
                   last=jnp.where(ok, dn, jnp.where(again, jnp.inf, c.last)),
                   seen=sane | c.seen,
                   parts=pick(parts, c.parts), evaluations=n,
                   tangents=c.tangents + c.fresh.astype(c.tangents.dtype), halvings=halvings,
                   done=done,
                   failed=((n >= ctl.max_iter) | (halvings > ctl.max_halvings)
                           | (sane & (rn > divergence * c.rmin))))

    # under vmap, JAX's while_loop itself leaves a member whose cond is false unchanged
    out = jax.lax.while_loop(cond, body, it)
    return out.q, out.factors, out.parts, out.evaluations, out.tangents, out.done


def consistent(op, q, frozen, a, L, L1):
    r"""The full model's consistent predictor of a moving support, in the reduced space: one
    Newton correction linearised at ``q`` with the grip at ``L``, to the grip at ``L1``,
    :math:`K\,\delta q = -(R(q; L) + \partial R/\partial\Delta L\,(L_1 - L))`. Without it the
    trial puts the whole grip increment into the elements next to the grip (the lifting moves
    the grip's dofs alone), and at the onset of a fast lengthening it inverts them. Returns
    ``(q + δq, factors, sane)`` (``q`` where the correction is not finite or ``q`` itself
    inverts an element)."""
    R, K, RL, _, jmin = opr.residual_tangent(op, q, frozen, (a, L), lift=True)
    factors = Factors.of(K)
    dq = -factors.solve(R + RL * (L1 - L))
    sane = jnp.all(jnp.isfinite(dq)) & (jmin > 0)
    return jnp.where(sane, q + dq, q), factors, sane


def fixed(op, q0, frozen, a, ctl: NewtonControl):
    """``ctl.fixed_evaluations`` full Newton evaluations from ``q0`` (a tangent at each), the
    last only checking convergence; no ``while_loop``, no ``cond``. Returns ``(q, factors,
    parts, evaluations, tangents, converged)``."""
    q = q0
    R, K, parts, jmin = opr.residual_tangent(op, q, frozen, a)
    ok, dq = jmin > 0, -jnp.linalg.solve(K, R)
    for _ in range(ctl.fixed_evaluations - 1):
        q = q + dq
        R, K, parts, jmin = opr.residual_tangent(op, q, frozen, a)
        dq = -jnp.linalg.solve(K, R)
        ok = ok & (jmin > 0)
    converged = ok & jnp.all(jnp.isfinite(dq)) & _small(q, dq, ctl, jnp.linalg.norm(R))
    n = jnp.asarray(ctl.fixed_evaluations)
    return q, Factors.of(K), parts, n, n, converged
