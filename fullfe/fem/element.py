r"""The plane-strain hybrid Q1/P0 element: bilinear displacement, one dilatation per element.

Mean-dilatation (:math:`\bar F`) form of the three-field Q1/P0 element. In element :math:`e`
the pointwise dilatation is replaced by the element mean,

.. math::
    \theta_e = \frac{1}{V_e}\int_{\Omega_e} J\,dV, \qquad
    \bar F = (\theta_e/J)^{1/2} F \ \text{(in-plane block)},\quad \bar F_{33} = 1,

so :math:`\det\bar F = \theta_e`: the volumetric response and the element pressure are constant
per element (P0) while the isochoric part of :math:`F` is kept at each Gauss point. It is what
static condensation of the constant pressure and dilatation of the Hu-Washizu three-field
Q1/P0 element leaves (Simo, Taylor & Pister 1985; the plane-strain F-bar of de Souza Neto et al.
1996), written variationally: the residual is the variation of the internal work with
:math:`\delta\bar C`,

.. math::
    r_e = \sum_q w_q\, \tfrac12 S(\bar C_q) : \partial\bar C_q/\partial u_e
        = \sum_q w_q\, B_q^T g_q, \qquad g = (\tfrac12 S_{11}, \tfrac12 S_{22}, S_{12}),

(for a hyperelastic law exactly the gradient of :math:`\sum_q w_q W(\bar C_q)`), and the
consistent tangent is

.. math::
    K_e = \sum_q w_q B_q^T \frac{\partial g_q}{\partial \bar c_q} B_q
        + \frac{\partial^2}{\partial u_e^2}\Big[\sum_q w_q\, g_q\cdot\bar c_q(u_e)\Big]_{g\ fixed},

with the material tangent :math:`\partial g/\partial\bar c` the forward-mode derivative of the
whole stress update (Prony recursion and fibre rate included). :math:`B = \partial\bar
c/\partial u_e` and the geometric term are written in closed form (:func:`fbar_kinematics`,
:func:`fbar_geometric`; a test checks them against the autodiff of :func:`cbar`): the autodiff
(``jacfwd`` and ``hessian`` per element) cost more than the whole material tangent. Working
with the three in-plane components of :math:`\bar C` keeps the material autodiff cheap.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from fullfe.materials.kinematics import det2, plane_strain_c


def deformation_gradients(u_e, dNdX):
    """In-plane F at each Gauss point: ``u_e`` (4, 2) nodal displacements, ``dNdX`` (q, 4, 2)."""
    # broadcast-and-sum rather than einsum: XLA's batched small dots are slow on CPU
    return jnp.eye(2) + jnp.sum(u_e[None, :, :, None] * dNdX[:, :, None, :], axis=1)


def mean_dilatation(J, wdet):
    r""":math:`\theta_e = \sum_q w_q J_q / \sum_q w_q` (exact for Q1 with 2x2 Gauss)."""
    return jnp.sum(wdet * J) / jnp.sum(wdet)


def fbar2(u_e, dNdX, wdet):
    r"""In-plane modified deformation gradients :math:`\bar F` (q, 2, 2) of one element."""
    F2 = deformation_gradients(u_e, dNdX)
    J = det2(F2)
    return jnp.sqrt(mean_dilatation(J, wdet) / J)[:, None, None] * F2


def cbar(u_e, dNdX, wdet):
    r"""In-plane components ``(C11, C22, C12)`` of :math:`\bar C = \bar F^T\bar F`, (q, 3)."""
    F = fbar2(u_e, dNdX, wdet)
    c11 = F[:, 0, 0] ** 2 + F[:, 1, 0] ** 2
    c22 = F[:, 0, 1] ** 2 + F[:, 1, 1] ** 2
    c12 = F[:, 0, 0] * F[:, 0, 1] + F[:, 1, 0] * F[:, 1, 1]
    return jnp.stack([c11, c22, c12], axis=-1)


def generalised(S):
    """The generalised stress ``g`` (..., 3), conjugate to the in-plane ``(C11, C22, C12)``,
    of Voigt PK2 ``S`` (..., 6)."""
    return jnp.stack([0.5 * S[..., 0], 0.5 * S[..., 1], S[..., 3]], axis=-1)


def point_stress(material, c3, state, dt, a):
    """Generalised stress ``g`` (3,) at in-plane ``c3``, plus (S, S_vol, new state)."""
    S, S_vol, new = material.stress(plane_strain_c(c3), state, dt, a)
    return generalised(S), (S, S_vol, new)


def point_tangent(material, c3, state, dt, a):
    """``g`` (3,) and its derivative (3, 3) w.r.t. ``c3``: the consistent material tangent."""

    def f(c):
        g = point_stress(material, c, state, dt, a)[0]
        return g, g

    dg, g = jax.jacfwd(f, has_aux=True)(c3)
    return g, dg


def element_update(material, u_e, dNdX, wdet, state, dt, a):
    """One pass of the stress update: internal force (4, 2) per unit thickness, new internal
    state, F-bar (q, 2, 2), total and volumetric PK2 (Voigt, (q, 6)) at each Gauss point."""
    c, pullback = jax.vjp(lambda u: cbar(u, dNdX, wdet), u_e)
    g, (S, S_vol, new) = jax.vmap(point_stress, in_axes=(None, 0, 0, None, None))(
        material, c, state, dt, a)
    return pullback(g * wdet[:, None])[0], new, fbar2(u_e, dNdX, wdet), S, S_vol


def element_residual(material, u_e, dNdX, wdet, state, dt, a):
    """Internal force (4, 2) of one element, per unit thickness."""
    return element_update(material, u_e, dNdX, wdet, state, dt, a)[0]


def _cofactor_grad(F, dNdX):
    r""":math:`\partial J/\partial u_{ai} = \mathrm{cof}(F)_{ij}\,N_{a,j}` (q, 8), node-major,
    from :math:`\partial F_{ij}/\partial u_{ai} = N_{a,j}` and :math:`J = \det F`."""
    cof = jnp.stack([jnp.stack([F[:, 1, 1], -F[:, 1, 0]], -1),
                     jnp.stack([-F[:, 0, 1], F[:, 0, 0]], -1)], -2)
    return jnp.sum(cof[:, None, :, :] * dNdX[:, :, None, :], axis=-1).reshape(-1, 8)


def _c_derivatives(F, dNdX):
    r""":math:`\partial c/\partial u` (q, 3, 8) of the unmodified ``c = (C11, C22, C12)``:
    :math:`\partial C_{jl}/\partial u_{ai} = F_{ij}N_{a,l} + F_{il}N_{a,j}`."""
    dc11 = 2.0 * F[:, None, :, 0] * dNdX[:, :, None, 0]  # (q, a, i)
    dc22 = 2.0 * F[:, None, :, 1] * dNdX[:, :, None, 1]
    dc12 = F[:, None, :, 0] * dNdX[:, :, None, 1] + F[:, None, :, 1] * dNdX[:, :, None, 0]
    return jnp.stack([dc11, dc22, dc12], axis=1).reshape(F.shape[0], 3, 8)


def fbar_kinematics(u_e, dNdX, wdet):
    r"""The strain :math:`B = \partial\bar c/\partial u_e` (q, 3, 8) of the F-bar ``cbar``, in
    closed form, and the intermediate terms (a dict) that :func:`fbar_geometric` needs.

    :math:`\bar c = s\,c` with :math:`s = \theta_e/J`, so :math:`B = s\,(\partial c +
    c\otimes e)` with :math:`e = \partial\log s = \partial\theta/\theta - \partial J/J` and
    :math:`\partial\theta = \sum_q w_q\partial J_q/\sum_q w_q`. (A test checks it against the
    autodiff of :func:`cbar`.)
    """
    F = deformation_gradients(u_e, dNdX)
    J = det2(F)
    dJ = _cofactor_grad(F, dNdX)
    W = jnp.sum(wdet)
    theta = jnp.sum(wdet * J) / W
    dtheta = jnp.sum(wdet[:, None] * dJ, axis=0) / W
    s = theta / J
    e = dtheta[None, :] / theta - dJ / J[:, None]  # (q, 8)
    c = jnp.stack([F[:, 0, 0] ** 2 + F[:, 1, 0] ** 2, F[:, 0, 1] ** 2 + F[:, 1, 1] ** 2,
                   F[:, 0, 0] * F[:, 0, 1] + F[:, 1, 0] * F[:, 1, 1]], axis=-1)
    dc = _c_derivatives(F, dNdX)
    B = s[:, None, None] * (dc + c[:, :, None] * e[:, None, :])
    return B, dict(J=J, s=s, e=e, c=c, dc=dc, dJ=dJ, theta=theta, dtheta=dtheta, W=W)


def _kron2(A, M):
    """(4, 4) node blocks ``A`` times the (2, 2) component pattern ``M``: (8, 8), node-major."""
    return (A[:, None, :, None] * M[None, :, None, :]).reshape(8, 8)


def fbar_geometric(wg, dNdX, wdet, k):
    r"""Geometric tangent :math:`\partial^2/\partial u^2 \sum_q (wg)_q\cdot\bar c_q(u)` at fixed
    ``wg`` (q, 3), from the terms ``k`` of :func:`fbar_kinematics`: (8, 8).

    With :math:`h = wg\cdot c` and :math:`\bar c = s c`:
    :math:`\partial^2(sh) = s\,\partial^2 h + \partial s\otimes\partial h + \partial h\otimes
    \partial s + h\,\partial^2 s`, :math:`\partial s = s e`,

    .. math::
        \partial^2 s = s\,[e\otimes e + \partial^2\theta/\theta - \partial\theta\otimes
        \partial\theta/\theta^2 - \partial^2 J/J + \partial J\otimes\partial J/J^2].

    The second derivatives are node blocks times a component pattern:
    :math:`\partial^2 h_{ai,bk} = 2\delta_{ik}\,N_a\cdot G N_b`, :math:`G = [[g_1, g_3/2],
    [g_3/2, g_2]]`, and :math:`\partial^2 J_{ai,bk} = \epsilon_{ik}(N_{a,1}N_{b,2} -
    N_{a,2}N_{b,1})`, so they are summed over the points as (4, 4) blocks first.
    """
    s, e, J, dJ, th, dth = k["s"], k["e"], k["J"], k["dJ"], k["theta"], k["dtheta"]
    h = jnp.sum(wg * k["c"], axis=-1)  # (q,)
    hs = h * s
    GN0 = wg[:, None, 0] * dNdX[:, :, 0] + 0.5 * wg[:, None, 2] * dNdX[:, :, 1]  # (q, a)
    GN1 = 0.5 * wg[:, None, 2] * dNdX[:, :, 0] + wg[:, None, 1] * dNdX[:, :, 1]
    NGN = GN0[:, :, None] * dNdX[:, None, :, 0] + GN1[:, :, None] * dNdX[:, None, :, 1]
    cross = (dNdX[:, :, None, 0] * dNdX[:, None, :, 1]
             - dNdX[:, :, None, 1] * dNdX[:, None, :, 0])  # (q, a, b)
    sym = 2.0 * jnp.sum(s[:, None, None] * NGN, axis=0)
    skew = jnp.sum(((jnp.sum(hs) / th) * wdet / k["W"] - hs / J)[:, None, None] * cross, axis=0)
    eps = jnp.array([[0.0, 1.0], [-1.0, 0.0]])
    # s (e x dh + dh x e) + h s e x e = e x m + m x e with m = s (dh + h e / 2)
    m = s[:, None] * (jnp.sum(wg[:, :, None] * k["dc"], axis=1) + 0.5 * h[:, None] * e)
    em = jnp.sum(e[:, :, None] * m[:, None, :], axis=0)
    dJJ = jnp.sum((hs / J**2)[:, None, None] * dJ[:, :, None] * dJ[:, None, :], axis=0)
    return (_kron2(sym, jnp.eye(2)) + _kron2(skew, eps) + em + em.T + dJJ
            - (jnp.sum(hs) / th**2) * dth[:, None] * dth[None, :])


def element_residual_tangent(material, u_e, dNdX, wdet, state, dt, a):
    """Residual (8,), tangent (8, 8) and the smallest pointwise J of one element."""
    c = cbar(u_e, dNdX, wdet)
    B, parts = fbar_kinematics(u_e, dNdX, wdet)  # (q, 3, 8)
    g, dg = jax.vmap(point_tangent, in_axes=(None, 0, 0, None, None))(material, c, state, dt, a)
    wg = g * wdet[:, None]
    res = jnp.sum(B * wg[:, :, None], axis=(0, 1))
    DB = jnp.sum((dg * wdet[:, None, None])[:, :, :, None] * B[:, None, :, :], axis=2)
    K_mat = jnp.sum(B[:, :, :, None] * DB[:, :, None, :], axis=(0, 1))
    K_geo = fbar_geometric(wg, dNdX, wdet, parts)
    return res, K_mat + K_geo, jnp.min(parts["J"])


def element_state(material, u_e, dNdX, wdet, state, dt, a):
    """At a converged state: new internal state, F-bar (q, 2, 2), total and volumetric
    PK2 (Voigt, (q, 6)) at each Gauss point."""
    return element_update(material, u_e, dNdX, wdet, state, dt, a)[1:]


def element_init_state(material, u_e, dNdX, wdet):
    c = jax.vmap(plane_strain_c)(cbar(u_e, dNdX, wdet))
    return jax.vmap(material.init_state)(c)


_batch = (None, 0, 0, 0, 0, None, None)


# Elements per vmapped chunk of the residual-tangent kernel. One vmap over all elements makes
# every intermediate an (n_elem, ...) array that falls out of the CPU caches: on 2,000 elements
# the kernels ran up to 2-3x slower than the same work done as a loop over chunks (500 was the
# best of 64-2000 for the muscle; noisy 2-core machine).
CHUNK = 500


@jax.jit
def batch_residual_tangent(material, u_e, dNdX, wdet, state, dt, a):
    """:func:`element_residual_tangent` of every element (leading axis), in chunks of
    :data:`CHUNK` elements (a sequential loop of vmaps, :func:`jax.lax.map`)."""
    kernel = lambda x: element_residual_tangent(material, *x, dt, a)  # noqa: E731
    return jax.lax.map(kernel, (u_e, dNdX, wdet, state), batch_size=CHUNK)


batch_residual = jax.jit(jax.vmap(element_residual, in_axes=_batch))
batch_min_jacobian = jax.jit(
    lambda u_e, dNdX: jnp.min(det2(jax.vmap(deformation_gradients)(u_e, dNdX))))
batch_state = jax.jit(jax.vmap(element_state, in_axes=_batch))
batch_init_state = jax.jit(jax.vmap(element_init_state, in_axes=(None, 0, 0, 0)))
