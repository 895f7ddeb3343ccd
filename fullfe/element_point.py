r"""The Q1/P0 (F-bar) element at one of its Gauss points: what an empirical cubature of the
reduced model evaluates.

The point's internal force is :math:`r_p = B_p^T\,\omega_p\,g_p` with the cubature weight
:math:`\omega_p`, :math:`B_p = \partial\bar c_p/\partial u_e` and :math:`g_p` the point's
generalised stress (:mod:`fullfe.element`). :math:`\bar c_p` depends on the element's mean
dilatation :math:`\theta_e`, so :math:`J` and :math:`\partial J` are needed at all four points
(cheap kinematics), but :math:`B`, the stress, its tangent and the geometric term only at the
point. Summed over the four points with :math:`\omega = w\det J` this is exactly the element
(a test checks it against :func:`fullfe.element.element_residual_tangent`).

The stress is evaluated with the step's history frozen (``material.stress_frozen``): within
one step of the reduced model's Newton, the Prony history term of every point is constant.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .element import _c_derivatives, _cofactor_grad, _kron2, deformation_gradients, fbar2
from .materials.kinematics import det2, plane_strain_c


def _pick(sel, x):
    """The entry of ``x`` (leading axis: the element's 4 points) at the one-hot ``sel``."""
    return jnp.sum(sel.reshape((-1,) + (1,) * (x.ndim - 1)) * x, axis=0)


def point_kinematics(u_e, dNdX, wdet, sel):
    r""":math:`\bar c` (3,) and :math:`B` (3, 8) at the point ``sel`` (one-hot (4,)) of an
    element, the terms the geometric tangent needs, and the element's smallest J."""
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
    k = dict(s=s, e=e, c=c, dc=dc, J=Jq, dJ=dJq, theta=theta, dtheta=dtheta, W=W, dN=dNq)
    return s * c, B, k, jnp.min(J)


def point_geometric(wg, dNdX, wdet, k):
    r"""The geometric tangent (8, 8) of :math:`w g\cdot\bar c_p(u)` at fixed ``wg`` (3,): the
    one-point form of :func:`fullfe.element.fbar_geometric` (same derivation)."""
    s, e, J, dJ, th, dth, dN = k["s"], k["e"], k["J"], k["dJ"], k["theta"], k["dtheta"], k["dN"]
    h = jnp.sum(wg * k["c"])
    hs = h * s
    GN0 = wg[0] * dN[:, 0] + 0.5 * wg[2] * dN[:, 1]  # (a,)
    GN1 = 0.5 * wg[2] * dN[:, 0] + wg[1] * dN[:, 1]
    sym = 2.0 * s * (GN0[:, None] * dN[None, :, 0] + GN1[:, None] * dN[None, :, 1])
    cross = dNdX[:, :, None, 0] * dNdX[:, None, :, 1] - dNdX[:, :, None, 1] * dNdX[:, None, :, 0]
    cq = dN[:, None, 0] * dN[None, :, 1] - dN[:, None, 1] * dN[None, :, 0]
    skew = jnp.sum(((hs / th) * wdet / k["W"])[:, None, None] * cross, axis=0) - (hs / J) * cq
    eps = jnp.array([[0.0, 1.0], [-1.0, 0.0]])
    m = s * (jnp.sum(wg[:, None] * k["dc"], axis=0) + 0.5 * h * e)
    em = e[:, None] * m[None, :]
    return (_kron2(sym, jnp.eye(2)) + _kron2(skew, eps) + em + em.T
            + (hs / J**2) * dJ[:, None] * dJ[None, :] - (hs / th**2) * dth[:, None] * dth[None, :])


def point_frozen_stress(material, c3, frozen, a):
    """``g`` (3,) at in-plane ``c3`` within a step whose history terms are ``frozen``, plus
    ``(S, S_vol, parts)`` (``material.stress_frozen``)."""
    S, S_vol, parts = material.stress_frozen(plane_strain_c(c3), frozen, a)
    return jnp.stack([0.5 * S[0], 0.5 * S[1], S[3]]), (S, S_vol, parts)


def point_residual(material, u_e, dNdX, wdet, sel, weight, frozen, a):
    """The internal force (8,) of one Gauss point with cubature ``weight`` (per unit
    thickness), its ``(S, S_vol, parts)`` and the element's smallest J."""
    c, B, _, jmin = point_kinematics(u_e, dNdX, wdet, sel)
    g, out = point_frozen_stress(material, c, frozen, a)
    return jnp.sum(B * (weight * g)[:, None], axis=0), out, jmin


def point_residual_tangent(material, u_e, dNdX, wdet, sel, weight, frozen, a):
    r"""As :func:`point_residual`, with the consistent tangent (8, 8): the material part
    :math:`B^T (\omega\,\partial g/\partial\bar c) B` and the geometric part."""
    c, B, k, jmin = point_kinematics(u_e, dNdX, wdet, sel)

    def f(cc):
        g, out = point_frozen_stress(material, cc, frozen, a)
        return g, (g, out)

    dg, (g, out) = jax.jacfwd(f, has_aux=True)(c)
    wg = weight * g
    DB = jnp.sum((weight * dg)[:, :, None] * B[None, :, :], axis=1)  # (3, 8)
    K = jnp.sum(B[:, :, None] * DB[:, None, :], axis=0) + point_geometric(wg, dNdX, wdet, k)
    return jnp.sum(B * wg[:, None], axis=0), K, out, jmin


def point_fbar(u_e, dNdX, wdet, sel):
    r"""The in-plane :math:`\bar F` (2, 2) at the Gauss point ``sel`` of an element."""
    return _pick(sel, fbar2(u_e, dNdX, wdet))
