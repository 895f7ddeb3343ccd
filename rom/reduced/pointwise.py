r"""The Q1/P0 (F-bar) element at one Gauss point, written in two deformation gradients: the
point's and the element centre's. This is what the per-point reduced operator evaluates
(:mod:`rom.reduced.operator`).

For a bilinear quadrilateral the current area element :math:`\det(\partial x/\partial\xi)` is
linear in the reference coordinates, so the element's mean dilatation over its 2x2 Gauss points
is :math:`J` at the centre: :math:`\theta_e = \sum_q w_q J_q / \sum_q w_q = \det F_c`. With
:math:`f = (\mathrm{vec}\,F_p, \mathrm{vec}\,F_c)` (8,), row-major,

.. math::
    \bar c(f) = \frac{\det F_c}{\det F_p}\,(C_{11}, C_{22}, C_{12})(F_p), \qquad
    d = \Big(\frac{\partial\bar c}{\partial f}\Big)^T \omega\,g(\bar c), \qquad
    A = \frac{\partial d}{\partial f},

with :math:`g` the generalised stress of the constitutive law (the one energy the full model
uses, :func:`fullfe.fem.point.point_frozen_stress`) and :math:`\omega` the point's cubature
weight. The point's internal force at its element's dofs is :math:`D^T d`, :math:`D` (8, 8)
the constant map from those dofs to :math:`f`; the reduced operator stores :math:`G = D\Phi_e`
and never forms the element's dofs. :math:`A` is the material part
:math:`(\partial\bar c/\partial f)^T \omega\,\partial g/\partial\bar c\,(\partial\bar
c/\partial f)` plus the geometric part, the Hessian of :math:`\omega g\cdot\bar c(f)` at fixed
:math:`g`; both by autodiff of the eight-entry kinematics (tests hold them against the full
model's element and against finite differences).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from fullfe.fem.point import point_frozen_stress

IDENTITY = (1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0)
"""``f`` of the undeformed state: both gradients the identity."""


def dets(f):
    """``(det F_p, det F_c)`` of ``f`` (8,)."""
    return f[0] * f[3] - f[1] * f[2], f[4] * f[7] - f[5] * f[6]


def cbar(f):
    r"""In-plane :math:`\bar C` components ``(C11, C22, C12)`` (3,) of ``f`` (8,)."""
    Jp, th = dets(f)
    c = jnp.stack([f[0] ** 2 + f[2] ** 2, f[1] ** 2 + f[3] ** 2, f[0] * f[1] + f[2] * f[3]])
    return (th / Jp) * c


def fbar(f):
    r"""The in-plane :math:`\bar F = (\det F_c/\det F_p)^{1/2} F_p` (2, 2) of ``f`` (8,)."""
    Jp, th = dets(f)
    return jnp.sqrt(th / Jp) * f[:4].reshape(2, 2)


def point_force(material, f, weight, frozen, a):
    """``d`` (8,) of one point at ``f`` with cubature ``weight``, its ``(S, S_vol, parts)``
    and the smaller of its two determinants."""
    c, pull = jax.vjp(cbar, f)
    g, out = point_frozen_stress(material, c, frozen, a)
    return pull(weight * g)[0], out, jnp.minimum(*dets(f))


def point_force_tangent(material, f, weight, frozen, a):
    """As :func:`point_force`, with ``A`` (8, 8) = ∂d/∂f."""
    c = cbar(f)
    dc = jax.jacfwd(cbar)(f)  # (3, 8)

    def stress(cc):
        g, out = point_frozen_stress(material, cc, frozen, a)
        return g, (g, out)

    dg, (g, out) = jax.jacfwd(stress, has_aux=True)(c)
    wg = weight * g
    geometric = jax.hessian(lambda x: jnp.dot(wg, cbar(x)))(f)
    A = dc.T @ (weight * dg) @ dc + geometric
    return dc.T @ wg, A, out, jnp.minimum(*dets(f))
