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
import numpy as np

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


def _hessians():
    """Constant second derivatives over ``f``: of det F_p, of det F_c and the three in-plane
    C components' (8, 8) each."""
    H = np.zeros((5, 8, 8))
    for i, j, v in ((0, 3, 1.0), (1, 2, -1.0)):
        H[0, i, j] = H[0, j, i] = v  # J_p = f0 f3 - f1 f2
        H[1, i + 4, j + 4] = H[1, j + 4, i + 4] = v  # theta = f4 f7 - f5 f6
    for i in (0, 2):
        H[2, i, i] = 2.0  # C11 = f0^2 + f2^2
    for i in (1, 3):
        H[3, i, i] = 2.0  # C22 = f1^2 + f3^2
    for i, j in ((0, 1), (2, 3)):
        H[4, i, j] = H[4, j, i] = 1.0  # C12 = f0 f1 + f2 f3
    return H


_H_JP, _H_TH, *_H_C = _hessians()


def cbar_derivatives(f, w):
    r""":math:`\bar c` (3,), :math:`\partial\bar c/\partial f` (3, 8) and the Hessian of
    :math:`w\cdot\bar c(f)` (8, 8) at ``f`` (8,), in closed form.

    With :math:`\bar c = s\,c(F_p)`, :math:`s = \theta/J_p`, :math:`e = \nabla s/s =
    \nabla\theta/\theta - \nabla J_p/J_p`: :math:`\partial\bar c_i = s(\nabla c_i + c_i
    e)` and

    .. math::
        \nabla^2(w\cdot\bar c) = s\big[(w\cdot c)(e e^T + \nabla^2\theta/\theta
        - a a^T - \nabla^2 J_p/J_p + b b^T) + e v^T + v e^T + \textstyle\sum_i w_i
        \nabla^2 c_i\big],

    :math:`a = \nabla\theta/\theta`, :math:`b = \nabla J_p/J_p`, :math:`v = \sum_i w_i
    \nabla c_i`; the second derivatives of :math:`J_p`, :math:`\theta` and :math:`c` are
    constants. (What ``jax.jacfwd`` and ``jax.hessian`` of :func:`cbar` give, without their
    passes: a test holds them to round-off.)"""
    Jp, th = dets(f)
    z = jnp.zeros_like(f[0])
    dJ = jnp.stack([f[3], -f[2], -f[1], f[0], z, z, z, z])
    dth = jnp.stack([z, z, z, z, f[7], -f[6], -f[5], f[4]])
    c = jnp.stack([f[0] ** 2 + f[2] ** 2, f[1] ** 2 + f[3] ** 2, f[0] * f[1] + f[2] * f[3]])
    dc = jnp.stack([jnp.stack([2 * f[0], z, 2 * f[2], z, z, z, z, z]),
                    jnp.stack([z, 2 * f[1], z, 2 * f[3], z, z, z, z]),
                    jnp.stack([f[1], f[0], f[3], f[2], z, z, z, z])])  # (3, 8)
    s = th / Jp
    a, b = dth / th, dJ / Jp
    e = a - b
    v = w @ dc
    H_jp, H_th, *H_c = (jnp.asarray(h, f.dtype) for h in (_H_JP, _H_TH, *_H_C))
    Hc = w[0] * H_c[0] + w[1] * H_c[1] + w[2] * H_c[2]
    u = jnp.dot(w, c)
    Hs = (jnp.outer(e, e) + H_th / th - jnp.outer(a, a) - H_jp / Jp + jnp.outer(b, b))
    H = s * (u * Hs + jnp.outer(e, v) + jnp.outer(v, e) + Hc)
    return s * c, s * (dc + c[:, None] * e[None, :]), H


def point_force_tangent(material, f, weight, frozen, a):
    """As :func:`point_force`, with ``A`` (8, 8) = ∂d/∂f: the material part through
    ``jax.jacfwd`` of the law's stress, the kinematic parts in closed form
    (:func:`cbar_derivatives`)."""
    c = cbar(f)

    def stress(cc):
        g, out = point_frozen_stress(material, cc, frozen, a)
        return g, (g, out)

    dg, (g, out) = jax.jacfwd(stress, has_aux=True)(c)
    wg = weight * g
    _, dc, geometric = cbar_derivatives(f, wg)
    A = dc.T @ (weight * dg) @ dc + geometric
    return dc.T @ wg, A, out, jnp.minimum(*dets(f))
