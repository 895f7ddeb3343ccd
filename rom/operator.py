r"""The hyper-reduced operator: the reduced internal force and tangent as sums over a set of
Gauss points (an empirical cubature), evaluated with the full model's element code.

With :math:`u = \Phi q` on the free dofs (zero on the supports) and cubature points
:math:`p` with weights :math:`\omega_p`,

.. math::
    R(q) = t\sum_p \Phi_{e(p)}^T B_p^T\,\omega_p\, g_p(\bar c_p(\Phi_{e(p)} q)), \qquad
    K(q) = t\sum_p \Phi_{e(p)}^T K_p\,\Phi_{e(p)},

:math:`\Phi_e` (8, r) being the basis rows at the dofs of the point's element, :math:`t` the
thickness, :math:`K_p` the point's consistent tangent (:func:`fullfe.element.
point_residual_tangent`). With every point of every element at :math:`\omega_p = w_p\det J`
(``wdet``) this is the plain Galerkin projection. The F-bar dilatation of a point needs
:math:`J` at the four points of its element: that kinematics is cheap, the constitutive law is
evaluated at the selected points only.

The outputs come from real points (``fullfe/MODEL.md``, the reduced model's notes): the force
from the points of the bottom-support elements (every point, exact weights), the RoI
quantities from the RoI Gauss points, whose internal states are tracked too.

Within a step the history terms of every point are frozen (``material.freeze``): Newton
evaluates ``stress_frozen`` only, and the accepted evaluation's parts give the new states
(:func:`advance`), with no separate update pass.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from fullfe.element_point import (
    point_fbar,
    point_frozen_stress,
    point_kinematics,
    point_residual,
    point_residual_tangent,
)
from fullfe.materials.kinematics import plane_strain_c

_P = (None, 0, 0, 0, 0, 0, 0, None)  # vmap over points: material and activation shared


class Points(NamedTuple):
    """Gauss points of one material group, each with its element's data."""

    phi: jax.Array  # (P, 8, r): basis rows at the element's dofs (zero rows on supports)
    dNdX: jax.Array  # (P, 4, 4, 2): the element's shape-function gradients
    wdet: jax.Array  # (P, 4): the element's quadrature weights (F-bar mean dilatation)
    sel: jax.Array  # (P, 4): one-hot, which of the element's points this is
    weight: jax.Array  # (P,): cubature weight (area, cm^2) in the reduced residual

    @property
    def size(self) -> int:
        return int(self.weight.shape[0])


class CubatureOperator(eqx.Module):
    """Materials and point sets of every group.

    ``newton[g]``: the cubature points of group ``g`` (Newton evaluates these);
    ``force[g]`` and ``force_mask[g]``: the points of the bottom-support elements and, per
    point, 1 at the element dofs that are the support's y dofs (force = minus their reaction);
    ``roi``: the RoI Gauss points of the belly group ``roi_group``; ``indicator[g]``: the
    points of an independent second cubature whose basis rows carry extra modes (the error
    indicator's, :mod:`rom.indicator`), or ``()`` without one.
    """

    materials: tuple
    newton: tuple
    force: tuple
    force_mask: tuple
    roi: Points
    thickness: float
    roi_group: int = eqx.field(static=True)
    indicator: tuple = ()

    @property
    def n_modes(self) -> int:
        return int(self.newton[0].phi.shape[-1])

    @property
    def n_points(self) -> int:
        return sum(p.size for p in self.newton)


def point_u(pts: Points, q):
    """Nodal displacements (P, 4, 2) of the points' elements at reduced coordinates ``q``
    (one matrix-vector product: a broadcast product and sum measured 4x slower in XLA)."""
    return (pts.phi.reshape(-1, pts.phi.shape[-1]) @ q).reshape(-1, 4, 2)


def point_c(pts: Points, u_e):
    """The plane-strain Voigt C-bar (P, 6) at the points, given their elements' nodal
    displacements ``u_e`` (P, 4, 2)."""
    c3 = jax.vmap(lambda u, d, w, s: point_kinematics(u, d, w, s)[0])(
        u_e, pts.dNdX, pts.wdet, pts.sel)
    return jax.vmap(plane_strain_c)(c3)


def init_states(material, pts: Points, q):
    """History-free internal states (pytree, leading axis P) at the points at ``q``."""
    return jax.vmap(material.init_state)(point_c(pts, point_u(pts, q)))


def all_init_states(op: CubatureOperator, q) -> tuple:
    """``(newton states per group, force states per group, RoI states, indicator states per
    group)`` at ``q``."""
    mats = op.materials
    return (tuple(init_states(m, p, q) for m, p in zip(mats, op.newton, strict=True)),
            tuple(init_states(m, p, q) for m, p in zip(mats, op.force, strict=True)),
            init_states(mats[op.roi_group], op.roi, q),
            tuple(init_states(m, p, _pad(p, q)) for m, p in zip(mats, op.indicator,
                                                                 strict=True))
            if op.indicator else ())


def _pad(pts: Points, q):
    """``q`` with zeros for the extra modes of an indicator point set."""
    return jnp.concatenate([q, jnp.zeros(pts.phi.shape[-1] - q.shape[0], q.dtype)])


def indicator_residual(op: CubatureOperator, q, states, dt, a):
    """The second cubature's reduced residual in the enriched basis, (r + m,) (zeros (1,)
    without an indicator), and the indicator points' new states."""
    if not op.indicator:
        return jnp.zeros(1, q.dtype), ()
    R, new = 0.0, []
    for mat, pts, st in zip(op.materials, op.indicator, states, strict=True):
        r, ns, _, _ = _update(mat, pts, _pad(pts, q), st, dt, a)
        R = R + _project(pts, r)
        new.append(ns)
    return R * op.thickness, tuple(new)


def freeze(material, states, dt):
    """The step's frozen history terms at every point (pytree, leading axis P); ``()`` for a
    material without internal state."""
    if not jax.tree.leaves(states):
        return ()
    return jax.vmap(material.freeze, in_axes=(0, None))(states, dt)


def advance(material, states, parts, dt):
    """The points' states at the end of the step from the accepted evaluation's ``parts``."""
    if not jax.tree.leaves(states):
        return ()
    return jax.vmap(material.advance, in_axes=(0, 0, None))(states, parts, dt)


def _project(pts: Points, r):
    """:math:`\\sum_p \\Phi_p^T r_p` (r,) of point forces ``r`` (P, 8), one product."""
    return r.reshape(-1) @ pts.phi.reshape(-1, pts.phi.shape[-1])


def residual(op: CubatureOperator, q, frozen, a):
    """Reduced residual (r,), per group the evaluation's parts, and the smallest J."""
    R, parts, jmin = 0.0, [], jnp.inf
    for mat, pts, fz in zip(op.materials, op.newton, frozen, strict=True):
        r, (_, _, pp), jm = jax.vmap(point_residual, in_axes=_P)(
            mat, point_u(pts, q), pts.dNdX, pts.wdet, pts.sel, pts.weight, fz, a)
        R = R + _project(pts, r)
        parts.append(pp)
        jmin = jnp.minimum(jmin, jnp.min(jm))
    return R * op.thickness, tuple(parts), jmin


def residual_tangent(op: CubatureOperator, q, frozen, a):
    """Reduced residual (r,), tangent (r, r), the parts and the smallest J. The tangent's
    projection is one matrix product: :math:`[\\Phi_p]^T [K_p\\Phi_p]` over all points."""
    R, K, parts, jmin = 0.0, 0.0, [], jnp.inf
    for mat, pts, fz in zip(op.materials, op.newton, frozen, strict=True):
        r, Kp, (_, _, pp), jm = jax.vmap(point_residual_tangent, in_axes=_P)(
            mat, point_u(pts, q), pts.dNdX, pts.wdet, pts.sel, pts.weight, fz, a)
        R = R + _project(pts, r)
        Y = jnp.matmul(Kp, pts.phi)  # (P, 8, r)
        n = pts.phi.shape[-1]
        K = K + pts.phi.reshape(-1, n).T @ Y.reshape(-1, n)
        parts.append(pp)
        jmin = jnp.minimum(jmin, jnp.min(jm))
    return R * op.thickness, K * op.thickness, tuple(parts), jmin


def _point_shapes(material, frozen, a):
    """The shapes of one point's ``(S, S_vol, parts)``, traced for that point alone (the
    solver's loops need zeros of them: tracing a whole residual for its shapes was a large
    part of the compilation time)."""
    one = jax.tree.map(lambda x: x[0], frozen)
    return jax.eval_shape(lambda: point_frozen_stress(material, jnp.ones(3), one, a)[1])


def _zeros(shapes, n: int):
    return jax.tree.map(lambda s: jnp.zeros((n,) + s.shape, s.dtype), shapes)


def parts_like(op: CubatureOperator, frozen, a) -> tuple:
    """Zeros in the structure of :func:`residual`'s parts (per group, leading axis P)."""
    return tuple(_zeros(_point_shapes(m, fz, a)[2], p.size)
                 for m, p, fz in zip(op.materials, op.newton, frozen, strict=True))


def outputs_like(op: CubatureOperator, roi_states, q):
    """Zeros in the structure of a step's outputs: ``(force, ((F-bar, S, S_vol) at the RoI
    points, indicator residual))`` (:func:`outputs`, :func:`indicator_residual`)."""
    m = op.roi.size
    mat = op.materials[op.roi_group]
    S, S_vol, _ = _point_shapes(mat, freeze(mat, roi_states, 1.0), 0.0)
    n_ind = op.indicator[0].phi.shape[-1] if op.indicator else 1
    fields = (jnp.zeros((m, 2, 2), q.dtype), _zeros(S, m), _zeros(S_vol, m))
    return jnp.zeros((), q.dtype), (fields, jnp.zeros(n_ind, q.dtype))


def _update(material, pts: Points, q, states, dt, a):
    """One stress update at the points: (point forces (P, 8), new states, S, S_vol)."""
    fz = freeze(material, states, dt)
    r, (S, S_vol, parts), _ = jax.vmap(point_residual, in_axes=_P)(
        material, point_u(pts, q), pts.dNdX, pts.wdet, pts.sel, pts.weight, fz, a)
    return r, advance(material, states, parts, dt), S, S_vol


def outputs(op: CubatureOperator, q, force_states, roi_states, dt, a):
    """At an accepted ``q``: the force (N), the new force-point and RoI states, and the RoI
    points' (F-bar (m, 2, 2), S, S_vol (m, 6))."""
    force, new_force = 0.0, []
    for mat, pts, mask, st in zip(op.materials, op.force, op.force_mask, force_states,
                                  strict=True):
        r, new, _, _ = _update(mat, pts, q, st, dt, a)
        force = force - op.thickness * jnp.sum(mask * r)
        new_force.append(new)
    mat, pts = op.materials[op.roi_group], op.roi
    _, new_roi, S, S_vol = _update(mat, pts, q, roi_states, dt, a)
    Fb = jax.vmap(point_fbar)(point_u(pts, q), pts.dNdX, pts.wdet, pts.sel)
    return force, tuple(new_force), new_roi, (Fb, S, S_vol)
