r"""What a reduced solve reports besides its coordinates, evaluated after the solve from them.

Three point sets observe the solution without acting on it: the force points (the bottom
support's elements), the RoI points, and the error indicator's second cubature
(:mod:`rom.reduced.operator`). Their stresses depend on the reduced coordinates :math:`q_n`
and on their own internal states, which depend on the :math:`q` of the earlier steps alone;
nothing of theirs enters Newton. So the solve's loop carries the Newton points only, and
once it has every :math:`q_n` these sets are evaluated for the whole history at once:

1. :math:`f_{n,p} = f_0 + G_p q_n` for all steps in one matrix product;
2. at every step and point, what the law takes from :math:`\bar C` alone (the hyperelastic
   stresses and the fibre stretch, ``material.parts``), vectorised over both;
3. every step's history terms (what ``freeze`` takes from the state that ``advance`` left),
   from the rest state and the solve's start (the infinitely slow first step,
   :data:`~fullfe.fem.quasistatic.SLOW`), by the law's closed form of its linear recurrences
   (``material.frozen_history``: one matrix product over the steps instead of a loop
   through them);
4. the stresses from those parts and states (``material.stress_parts``), the point forces,
   and the force, the RoI fields and the indicator's residual (one matrix product).

Each step's values are those a step-by-step evaluation in the loop gives, to round-off. A
step that the loop cut back is integrated over its sub-steps, as the loop integrated the
Newton points: the loop keeps the first :data:`SUBSTEPS` intermediate sub-steps' coordinates
and times, and :func:`rom.reduced.dynamics.observed` places them in time order among the
steps before calling :func:`observe`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from fullfe.fem.element import generalised
from fullfe.fem.quasistatic import SLOW
from fullfe.materials.kinematics import plane_strain_c
from rom.reduced import operator as opr
from rom.reduced.pointwise import cbar, fbar

SUBSTEPS = 16
"""The intermediate sub-steps of cut-back steps whose coordinates a solve keeps, for these
sets to integrate their history over them (:func:`rom.reduced.dynamics.observed`); a solve
that makes more is not trusted (:meth:`rom.reduced.model.ReducedModel.estimate`). On the
main model, 4 of 192 validation, candidate and random histories cut back (1 to 4 halvings
in all); the two with the most, `pulses:A0=0.5,n=3` and `sine:A0=0.6,f=12`, made 4
intermediate sub-steps each. A step halved k times in a row makes at least 2^k - 1 (the
sub-step does not grow back within the step): five halvings of one step exceed the cap."""

_TWICE = lambda f: jax.vmap(jax.vmap(f))  # noqa: E731  over steps, then points


def point_history(material, pts: opr.Points, Q, a, h, dL=None):
    """At every step ``n`` and point ``p``: the point forces ``d`` (nt, P, 8) (cubature
    weights folded in), the total and volumetric PK2 ``S``, ``S_vol`` (nt, P, 6) and ``f``
    (nt, P, 8), of the coordinates ``Q`` (nt, r) under the activation ``a`` (nt,) through
    steps of length ``h`` (nt,) (the first from the rest state: the start)."""
    f = jax.vmap(opr.point_f, in_axes=(None, 0, None if dL is None else 0))(pts, Q, dL)
    c, pull = jax.vjp(_TWICE(cbar), f)
    C = _TWICE(plane_strain_c)(c)
    rest = opr.init_states(material, pts, jnp.zeros(pts.G.shape[-1], Q.dtype))
    if not jax.tree.leaves(rest):  # no internal state: the stress of c and a alone
        S, S_vol, _ = jax.vmap(lambda Cn, an: jax.vmap(
            lambda x: material.stress_frozen(x, (), an))(Cn))(C, a)
    else:
        parts = _TWICE(material.parts)(C)
        frozen = material.frozen_history(rest, parts, h)  # every step's history terms at once
        S, S_vol = jax.vmap(lambda p, fz, an: jax.vmap(
            lambda pp, zz: material.stress_parts(pp, zz, an))(p, fz))(parts, frozen, a)
    d = pull(pts.weight[None, :, None] * generalised(S))[0]
    return d, S, S_vol, f


def observe(op: opr.CubatureOperator, times, activation, Q, dL=None) -> dict:
    """The force (nt,), the RoI points' fields ``(F-bar (nt, m, 2, 2), S, S_vol (nt, m, 6))``
    and the indicator's residual (nt, r + m) (zeros (nt, 1) without an indicator) of the
    solution ``Q`` (nt, r) on ``times`` under ``activation`` (nt,) and the grip's ``dL``
    (nt,; None: isometric)."""
    h = jnp.concatenate([jnp.asarray([SLOW], Q.dtype), jnp.diff(times)])
    force = jnp.zeros(Q.shape[0], Q.dtype)
    for mat, pts, rows in zip(op.materials, op.force, op.force_rows, strict=True):
        if not pts.size:  # a group with no element on the support (the belly): nothing to trace
            continue
        d = point_history(mat, pts, Q, activation, h, dL)[0]
        force = force - op.thickness * jnp.einsum("npi,pi->n", d, rows)
    _, S, S_vol, f = point_history(op.materials[op.roi_group], op.roi, Q, activation, h, dL)
    fields = (_TWICE(fbar)(f), S, S_vol)
    if not op.indicator:
        return {"force": force, "fields": fields, "indicator": jnp.zeros((Q.shape[0], 1),
                                                                         Q.dtype)}
    R = 0.0
    for mat, pts in zip(op.materials, op.indicator, strict=True):
        d = point_history(mat, pts, Q, activation, h, dL)[0]
        R = R + d.reshape(Q.shape[0], -1) @ pts.G.reshape(-1, pts.G.shape[-1])
    return {"force": force, "fields": fields, "indicator": R * op.thickness}


def observe_through(op: opr.CubatureOperator, times, activation, Q, sub_t, sub_q,
                    dL=None) -> dict:
    """:func:`observe` at ``times``, the points' history integrated through the steps and
    through intermediate sub-steps at ``sub_t`` (k,) (inf: an unused slot) with coordinates
    ``sub_q`` (k, r), placed in time order among the steps (what a solve evaluates:
    :func:`rom.reduced.dynamics.observed`). The activation and ``dL`` are their samples at
    ``times`` and linear between them at the sub-steps, as the solve's loop reads them.
    (The unused slots cost about a seventh of the observers; a ``cond`` that skips them where
    no step was cut back cost 3-4 s more compilation of each solve: not worth it.)"""
    nt, kept = times.shape[0], sub_t.shape[0]
    t_all = jnp.concatenate([times, sub_t])
    order = jnp.argsort(t_all)  # a sub-step lies strictly inside a step: no ties
    t = t_all[order]
    spare = times[-1] + 1.0 + jnp.arange(nt + kept, dtype=t.dtype)  # unused slots: after all
    t = jnp.where(jnp.isfinite(t), t, spare)

    def at(x):
        return jnp.concatenate([x, jnp.interp(sub_t, times, x)])[order]

    out = observe(op, t, at(activation), jnp.concatenate([Q, sub_q])[order],
                  None if dL is None else at(dL))
    at_times = jnp.argsort(order)[:nt]  # where each time went
    return jax.tree.map(lambda x: x[at_times], out)
