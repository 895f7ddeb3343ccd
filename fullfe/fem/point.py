r"""The Q1/P0 (F-bar) element at one of its Gauss points, in the element's dofs: the point
forces that the reduced model's empirical cubature is trained on (:mod:`rom.reduction.cubature`; the
reduced model itself evaluates the same element in per-point form, :mod:`rom.reduced.pointwise`).

The point's internal force is :math:`r_p = B_p^T\,\omega_p\,g_p` with the cubature weight
:math:`\omega_p`, :math:`B_p = \partial\bar c_p/\partial u_e` and :math:`g_p` the point's
generalised stress (:mod:`fullfe.fem.element`). :math:`\bar c_p` depends on the element's mean
dilatation :math:`\theta_e`, so :math:`J` and :math:`\partial J` are needed at all four points
(cheap kinematics), but :math:`B` and the stress only at the point. Summed over the four
points with :math:`\omega = w\det J` this is exactly the element (a test checks it against
:func:`fullfe.fem.element.element_residual_tangent`).

The stress is evaluated with the step's history frozen (``material.stress_frozen``): within
one step of the reduced model's Newton, the Prony history term of every point is constant.
"""

from __future__ import annotations

import jax.numpy as jnp

from fullfe.fem.element import (
    _c_derivatives,
    _cofactor_grad,
    deformation_gradients,
    generalised,
)
from fullfe.materials.kinematics import det2, plane_strain_c


def _pick(sel, x):
    """The entry of ``x`` (leading axis: the element's 4 points) at the one-hot ``sel``."""
    return jnp.sum(sel.reshape((-1,) + (1,) * (x.ndim - 1)) * x, axis=0)


def point_kinematics(u_e, dNdX, wdet, sel):
    r""":math:`\bar c` (3,) and :math:`B` (3, 8) at the point ``sel`` (one-hot (4,)) of an
    element, and the element's smallest J."""
    F = deformation_gradients(u_e, dNdX)  # (4, 2, 2)
    J = det2(F)
    dJ = _cofactor_grad(F, dNdX)  # (4, 8)
    W = jnp.sum(wdet)
    theta = jnp.sum(wdet * J) / W
    dtheta = jnp.sum(wdet[:, None] * dJ, axis=0) / W
    Fq, Jq, dJq, dNq = _pick(sel, F), _pick(sel, J), _pick(sel, dJ), _pick(sel, dNdX)
    s = theta / Jq
    e = dtheta / theta - dJq / Jq  # (8,)
    c = jnp.stack([Fq[0, 0] ** 2 + Fq[1, 0] ** 2, Fq[0, 1] ** 2 + Fq[1, 1] ** 2,
                   Fq[0, 0] * Fq[0, 1] + Fq[1, 0] * Fq[1, 1]])
    dc = _c_derivatives(Fq[None], dNq[None])[0]  # (3, 8)
    B = s * (dc + c[:, None] * e[None, :])
    return s * c, B, jnp.min(J)


def point_frozen_stress(material, c3, frozen, a):
    """``g`` (3,) at in-plane ``c3`` within a step whose history terms are ``frozen``, plus
    ``(S, S_vol, parts)`` (``material.stress_frozen``)."""
    S, S_vol, parts = material.stress_frozen(plane_strain_c(c3), frozen, a)
    return generalised(S), (S, S_vol, parts)


def point_residual(material, u_e, dNdX, wdet, sel, weight, frozen, a):
    """The internal force (8,) of one Gauss point with cubature ``weight`` (per unit
    thickness), its ``(S, S_vol, parts)`` and the element's smallest J."""
    c, B, jmin = point_kinematics(u_e, dNdX, wdet, sel)
    g, out = point_frozen_stress(material, c, frozen, a)
    return jnp.sum(B * (weight * g)[:, None], axis=0), out, jmin
