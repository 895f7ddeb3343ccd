r"""The hyper-reduced operator: the reduced internal force and tangent as sums over a set of
Gauss points (an empirical cubature), each point carrying its own reduced operator.

At a point :math:`p` of element :math:`e` the reduced model stores :math:`G_p = D_p\Phi_e`
(8, r): the rows of the point's and the element centre's deformation gradients in the reduced
coordinates (:mod:`rom.reduced.pointwise`; :math:`\Phi_e` the basis rows at the element's dofs, zero
on the supports). Then :math:`f_p = f_0 + G_p q`, with no element gather and no full-space
vector, and

.. math::
    R(q) = t\sum_p G_p^T d_p(f_p), \qquad K(q) = t\sum_p G_p^T A_p(f_p)\,G_p,

:math:`t` the thickness, :math:`d_p` the point's force in ``f`` with its cubature weight
:math:`\omega_p` folded in, :math:`A_p = \partial d_p/\partial f`. With every point of every
element at :math:`\omega_p = w_p\det J` this is exactly the plain Galerkin projection of the
full model (the mean dilatation of a bilinear element is :math:`J` at its centre); a test holds
it against the full model's assembly.

The outputs come from real points (``fullfe/MODEL.md``, the reduced model's notes): the force
from the points of the bottom-support elements (every point, exact weights: :math:`-t\sum_p
h_p\cdot d_p`, :math:`h_p = D_p m_p` of the mask :math:`m_p` of the support's y dofs), the RoI
quantities from the RoI Gauss points, with internal states of their own: both evaluated
after the solve, with the error indicator's points (:mod:`rom.reduced.observers`).

Within a step the history terms of every point are frozen (``material.freeze``): Newton
evaluates ``stress_frozen`` only, and the accepted evaluation's parts give the new states
(:func:`advance`), with no separate update pass.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from fullfe.fem.point import point_frozen_stress
from fullfe.materials.kinematics import plane_strain_c
from rom.reduced.pointwise import IDENTITY, cbar, point_force, point_force_tangent

_P = (None, 0, 0, 0, None)  # vmap over points: material and activation shared


class Points(NamedTuple):
    """Gauss points of one material group, each with its reduced operator, and (a model
    built for length histories) the rows of ``f`` that a unit grip displacement moves."""

    G: jax.Array  # (P, 8, r): rows of (vec F at the point, vec F at the element centre)
    weight: jax.Array  # (P,): cubature weight (area, cm^2) in the reduced residual
    lift: jax.Array | None = None  # (P, 8): f's rows of the lifting (u_y = 1 on the grip)

    @property
    def size(self) -> int:
        return int(self.weight.shape[0])


def point_operators(phi_e, dN_point, dN_centre) -> np.ndarray:
    r""":math:`G = D\Phi_e` (P, 8, r) of points whose elements have basis rows ``phi_e``
    (P, 8, r) (node-major dofs) and shape-function gradients ``dN_point``, ``dN_centre``
    (P, 4, 2) at the point and at the element centre: :math:`F_{ij} = \delta_{ij} + \sum_a
    u_{a,i}\,\partial N_a/\partial X_j`."""
    phi_e = np.asarray(phi_e)
    phi = phi_e.reshape(phi_e.shape[:1] + (4, 2) + phi_e.shape[2:])  # (P, node, i, r)
    rows = [np.einsum("paj,pair->pijr", dN, phi).reshape(phi.shape[:1] + (4,) + phi.shape[3:])
            for dN in (dN_point, dN_centre)]
    return np.concatenate(rows, axis=1)


def force_rows(mask, dN_point, dN_centre) -> np.ndarray:
    """:math:`h = D m` (P, 8) of each point's mask ``m`` (P, 8) of element dofs."""
    m = np.asarray(mask).reshape(-1, 4, 2)
    return np.concatenate([np.einsum("paj,pai->pij", dN, m).reshape(m.shape[0], 4)
                           for dN in (dN_point, dN_centre)], axis=1)


class CubatureOperator(eqx.Module):
    """Materials and point sets of every group.

    ``newton[g]``: the cubature points of group ``g`` (Newton evaluates these);
    ``force[g]`` and ``force_rows[g]``: the points of the bottom-support elements and, per
    point, :math:`h_p` (P, 8) (force = :math:`-t\\sum_p h_p\\cdot d_p`, minus the support's
    reaction); ``roi``: the RoI Gauss points of the belly group ``roi_group``;
    ``indicator[g]``: the points of an independent second cubature whose operators carry
    extra modes (the error indicator's, :mod:`rom.estimate.indicator`), or ``()`` without one.
    ``idle``: (r,) 1 at the modes that are zero padding (the basis padded to a larger one's
    size, so that the two share a compiled solve: their tangent rows are zero, and the
    tangent carries 1 on their diagonal instead), 0 elsewhere; None: a model not built to
    share a compilation (a query's).
    """

    materials: tuple
    newton: tuple
    force: tuple
    force_rows: tuple
    roi: Points
    thickness: float
    roi_group: int = eqx.field(static=True)
    indicator: tuple = ()
    idle: jax.Array | None = None

    @property
    def n_modes(self) -> int:
        return int(self.newton[0].G.shape[-1])

    @property
    def n_points(self) -> int:
        return sum(p.size for p in self.newton)


def cast(op: CubatureOperator, dtype) -> CubatureOperator:
    """``op`` with every floating-point array (operators, weights, the materials' constants)
    in ``dtype``: an online stage in that precision (the offline stage stays float64)."""
    def one(x):
        return x.astype(dtype) if eqx.is_array(x) and jnp.issubdtype(x.dtype, jnp.floating) \
            else x
    return jax.tree.map(one, op)


def point_f(pts: Points, q, dL=None):
    """``f`` (P, 8) at the points at reduced coordinates ``q`` (one matrix-vector product;
    an indicator set's extra modes at zero), with the grip moved by ``dL`` (cm; None: not
    moved, isometric): the lifting :math:`u = \\Phi q + \\Delta L\\, e_{grip}`."""
    r = pts.G.shape[-1]
    if q.shape[0] < r:
        q = jnp.concatenate([q, jnp.zeros(r - q.shape[0], q.dtype)])
    f = (pts.G.reshape(-1, r) @ q).reshape(-1, 8) + jnp.asarray(IDENTITY, q.dtype)
    if dL is None:
        return f
    if pts.lift is None:
        raise ValueError("this reduced model has no lifting of the grip: it was built for "
                         "isometric contractions")
    return f + dL * pts.lift


def loads(a):
    """``(activation, dL)`` of a step's loads: the activation alone (isometric: dL None) or
    the pair."""
    return (a[0], a[1]) if isinstance(a, tuple) else (a, None)


def point_c(pts: Points, q):
    """The plane-strain Voigt C-bar (P, 6) at the points at ``q``."""
    return jax.vmap(lambda f: plane_strain_c(cbar(f)))(point_f(pts, q))


def init_states(material, pts: Points, q):
    """History-free internal states (pytree, leading axis P) at the points at ``q``."""
    return jax.vmap(material.init_state)(point_c(pts, q))


def newton_states(op: CubatureOperator, q) -> tuple:
    """History-free internal states of the Newton points at ``q``, per group."""
    return tuple(init_states(m, p, q) for m, p in zip(op.materials, op.newton, strict=True))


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


def _project(pts: Points, d):
    """:math:`\\sum_p G_p^T d_p` (r,) of point forces ``d`` (P, 8), one product."""
    return d.reshape(-1) @ pts.G.reshape(-1, pts.G.shape[-1])


def residual(op: CubatureOperator, q, frozen, a):
    """Reduced residual (r,), per group the evaluation's parts, and the smallest J (``a``:
    the step's loads, :func:`loads`)."""
    a, dL = loads(a)
    R, parts, jmin = 0.0, [], jnp.inf
    for mat, pts, fz in zip(op.materials, op.newton, frozen, strict=True):
        d, (_, _, pp), jm = jax.vmap(point_force, in_axes=_P)(
            mat, point_f(pts, q, dL), pts.weight, fz, a)
        R = R + _project(pts, d)
        parts.append(pp)
        jmin = jnp.minimum(jmin, jnp.min(jm))
    return R * op.thickness, tuple(parts), jmin


def residual_tangent(op: CubatureOperator, q, frozen, a, lift: bool = False):
    r"""Reduced residual (r,), tangent (r, r), the parts and the smallest J. The tangent's
    projection is one matrix product: :math:`[G_p]^T [A_p G_p]` over all points. With
    ``lift``, after the tangent also :math:`\partial R/\partial\Delta L` (r,) :math:`=
    t\sum_p G_p^T A_p l_p` of the lifting's rows :math:`l_p` (the load's derivative that the
    consistent predictor of a moving grip needs, :func:`rom.reduced.newton.consistent`)."""
    a, dL = loads(a)
    R, K, RL, parts, jmin = 0.0, 0.0, 0.0, [], jnp.inf
    for mat, pts, fz in zip(op.materials, op.newton, frozen, strict=True):
        d, A, (_, _, pp), jm = jax.vmap(point_force_tangent, in_axes=_P)(
            mat, point_f(pts, q, dL), pts.weight, fz, a)
        R = R + _project(pts, d)
        n = pts.G.shape[-1]
        Y = jnp.matmul(A, pts.G)  # (P, 8, r)
        K = K + pts.G.reshape(-1, n).T @ Y.reshape(-1, n)
        if lift:
            RL = RL + _project(pts, jnp.einsum("pij,pj->pi", A, pts.lift))
        parts.append(pp)
        jmin = jnp.minimum(jmin, jnp.min(jm))
    K = K * op.thickness
    if op.idle is not None:  # the padded modes decoupled: q stays 0 there
        K = K + jnp.diag(op.idle)
    out = (R * op.thickness, K)
    return (*out, RL * op.thickness, tuple(parts), jmin) if lift else (*out, tuple(parts),
                                                                        jmin)


def _point_shapes(material, frozen, a, dtype):
    """The shapes of one point's ``(S, S_vol, parts)``, traced for that point alone (the
    solver's loops need zeros of them: tracing a whole residual for its shapes was a large
    part of the compilation time)."""
    one = jax.tree.map(lambda x: x[0], frozen)
    a = loads(a)[0]
    return jax.eval_shape(lambda: point_frozen_stress(material, jnp.ones(3, dtype), one, a)[1])


def _zeros(shapes, n: int):
    return jax.tree.map(lambda s: jnp.zeros((n,) + s.shape, s.dtype), shapes)


def parts_like(op: CubatureOperator, frozen, a) -> tuple:
    """Zeros in the structure of :func:`residual`'s parts (per group, leading axis P)."""
    dtype = op.newton[0].G.dtype
    return tuple(_zeros(_point_shapes(m, fz, a, dtype)[2], p.size)
                 for m, p, fz in zip(op.materials, op.newton, frozen, strict=True))
