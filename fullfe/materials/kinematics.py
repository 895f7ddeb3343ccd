r"""Kinematics of one material point, written with scalar components (fast under ``vmap``).

Symmetric tensors are stored in Voigt order ``(11, 22, 33, 12, 13, 23)``. The right
Cauchy-Green tensor :math:`C = F^T F` enters the constitutive law as ``c`` (6,), where the
off-diagonal entry ``c[3] = C12`` stands for both C12 and C21. Then the PK2 stress of an energy
:math:`W(C)` is ``S = VOIGT_SCALE * dW/dc``: :math:`S_{11} = 2\,\partial W/\partial c_{11}`,
:math:`S_{12} = \partial W/\partial c_{12}`. Plane strain is ``c = (C11, C22, 1, C12, 0, 0)``.
"""

from __future__ import annotations

import jax.numpy as jnp

VOIGT = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
VOIGT_SCALE = (2.0, 2.0, 2.0, 1.0, 1.0, 1.0)  # Python floats: the stress keeps c's precision


def to_voigt(A):
    """(..., 3, 3) symmetric -> (..., 6)."""
    return jnp.stack([A[..., i, j] for i, j in VOIGT], axis=-1)


def from_voigt(v):
    """(..., 6) -> (..., 3, 3) symmetric."""
    rows = [[v[..., 0], v[..., 3], v[..., 4]],
            [v[..., 3], v[..., 1], v[..., 5]],
            [v[..., 4], v[..., 5], v[..., 2]]]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def plane_strain_c(c3):
    """Voigt ``c`` (6,) of an in-plane ``(C11, C22, C12)`` with C33 = 1."""
    z = jnp.zeros_like(c3[0])
    return jnp.stack([c3[0], c3[1], z + 1.0, c3[2], z, z])


def det_c(c):
    r""":math:`\det C` of Voigt ``c``."""
    c11, c22, c33, c12, c13, c23 = c[0], c[1], c[2], c[3], c[4], c[5]
    return (c11 * (c22 * c33 - c23**2) - c12 * (c12 * c33 - c23 * c13)
            + c13 * (c12 * c23 - c22 * c13))


def fibre_tensor(N):
    r""":math:`N\otimes N` of a direction ``N`` (3,), in Voigt order."""
    return jnp.stack([N[0] ** 2, N[1] ** 2, N[2] ** 2, N[0] * N[1], N[0] * N[2], N[1] * N[2]])


def fibre_invariant(c, N):
    r""":math:`I_4 = N\cdot C N = \lambda^2` (not isochoric)."""
    return (N[0] ** 2 * c[0] + N[1] ** 2 * c[1] + N[2] ** 2 * c[2]
            + 2.0 * (N[0] * N[1] * c[3] + N[0] * N[2] * c[4] + N[1] * N[2] * c[5]))


def invariants(c, N):
    r"""Isochoric invariants of :math:`C` and the dilatation.

    .. math::
        J = \sqrt{\det C},\quad \bar I_1 = J^{-2/3}\,\mathrm{tr}\,C,\quad
        \bar I_2 = J^{-4/3}\,\tfrac12[(\mathrm{tr}\,C)^2 - \mathrm{tr}\,C^2],\quad
        \bar I_4 = J^{-2/3}\, N\cdot C N

    ``c``: Voigt (6,), or its six components as a sequence of scalars (what
    :func:`~fullfe.materials.energies.pk2` differentiates). Returns ``(I1bar, I2bar, I4bar,
    J)``.
    """
    i1 = c[0] + c[1] + c[2]
    trc2 = c[0] ** 2 + c[1] ** 2 + c[2] ** 2 + 2.0 * (c[3] ** 2 + c[4] ** 2 + c[5] ** 2)
    i2 = 0.5 * (i1**2 - trc2)
    J = jnp.sqrt(det_c(c))
    j23 = J ** (-2.0 / 3.0)
    return j23 * i1, j23**2 * i2, j23 * fibre_invariant(c, N), J


def cofactor_c(c):
    r"""The cofactor :math:`\det C\,C^{-1}` of Voigt ``c``, in Voigt order."""
    c11, c22, c33, c12, c13, c23 = c[0], c[1], c[2], c[3], c[4], c[5]
    return jnp.stack([c22 * c33 - c23**2, c11 * c33 - c13**2, c11 * c22 - c12**2,
                      c13 * c23 - c12 * c33, c12 * c23 - c13 * c22, c12 * c13 - c11 * c23])


def invariant_stress(dW, inv, c, N):
    r"""Voigt :math:`S = 2\,\partial W/\partial C` of an energy of the :func:`invariants`
    ``inv`` = :math:`(\bar I_1, \bar I_2, \bar I_4, J)` at Voigt ``c``, from its
    derivatives ``dW`` = :math:`(W_1, W_2, W_4, W_J)` with respect to them:

    .. math::
        S = 2W_1 J^{-2/3} I + 2W_2 J^{-4/3}(I_1 I - C) + 2W_4 J^{-2/3} N\otimes N
            + \big[J W_J - \tfrac23(W_1\bar I_1 + 2W_2\bar I_2 + W_4\bar I_4)\big]C^{-1},

    from :math:`\partial\bar I_1/\partial C = J^{-2/3}I - \tfrac13\bar I_1 C^{-1}`,
    :math:`\partial\bar I_2/\partial C = J^{-4/3}(I_1 I - C) - \tfrac23\bar I_2 C^{-1}`,
    :math:`\partial\bar I_4/\partial C = J^{-2/3} N\otimes N - \tfrac13\bar I_4 C^{-1}`
    and :math:`\partial J/\partial C = \tfrac12 J C^{-1}`."""
    W1, W2, W4, WJ = dW
    i1b, i2b, i4b, J = inv
    c = jnp.asarray(c)
    j23 = J ** (-2.0 / 3.0)
    i1 = c[0] + c[1] + c[2]
    eye = jnp.asarray((1.0, 1.0, 1.0, 0.0, 0.0, 0.0), c.dtype)
    spherical = J * WJ - (2.0 / 3.0) * (W1 * i1b + 2.0 * W2 * i2b + W4 * i4b)
    return (2.0 * W1 * j23 * eye + 2.0 * W2 * j23**2 * (i1 * eye - c)
            + 2.0 * W4 * j23 * fibre_tensor(N).astype(c.dtype) + spherical / J**2 * cofactor_c(c))


def right_cauchy_green(F):
    """Voigt ``c`` (6,) of :math:`C = F^T F` for a (3, 3) ``F``."""
    return to_voigt(F.T @ F)


def embed_plane_strain(F2):
    r"""The 3-D deformation gradient of in-plane ones (..., 2, 2), :math:`F_{33} = 1`."""
    F3 = jnp.zeros(F2.shape[:-2] + (3, 3), dtype=F2.dtype)
    return F3.at[..., :2, :2].set(F2).at[..., 2, 2].set(1.0)


def det2(A):
    """Determinant of (..., 2, 2) matrices."""
    return A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]


def cauchy(F, S):
    r""":math:`\sigma = J^{-1} F S F^T` for (3, 3) ``F`` and (3, 3) ``S``."""
    return F @ S @ F.T / jnp.linalg.det(F)


def strain_measures(F):
    r"""The paper's strain outputs (Eqs. 19-20) from the nominal strain
    :math:`\varepsilon^N = \sqrt{F F^T} - I` of a (3, 3) ``F``.

    .. math::
        \varepsilon_{vol} = \mathrm{tr}\,\varepsilon^N,\quad
        \varepsilon_1, \varepsilon_3 = \max, \min \mathrm{eig}\,\varepsilon^N,\quad
        \gamma_{max} = (\varepsilon_1 - \varepsilon_3)/2

    Returns ``(e1, e3, gmax, evol)``.
    """
    vals = jnp.sqrt(jnp.linalg.eigvalsh(F @ F.T)) - 1.0
    return vals[-1], vals[0], 0.5 * (vals[-1] - vals[0]), jnp.sum(vals)


def strain_measures_plane(F2):
    r"""As :func:`strain_measures` for plane strain (``F33 = 1``), in closed form for
    (..., 2, 2) ``F2``: principal stretches from the eigenvalues of the 2x2 block of
    :math:`FF^T`, the out-of-plane one being 1."""
    b11 = F2[..., 0, 0] ** 2 + F2[..., 0, 1] ** 2
    b22 = F2[..., 1, 0] ** 2 + F2[..., 1, 1] ** 2
    b12 = F2[..., 0, 0] * F2[..., 1, 0] + F2[..., 0, 1] * F2[..., 1, 1]
    mean, rad = 0.5 * (b11 + b22), jnp.sqrt(0.25 * (b11 - b22) ** 2 + b12**2)
    e_hi, e_lo = jnp.sqrt(mean + rad) - 1.0, jnp.sqrt(jnp.maximum(mean - rad, 0.0)) - 1.0
    e1, e3 = jnp.maximum(e_hi, 0.0), jnp.minimum(e_lo, 0.0)
    return e1, e3, 0.5 * (e1 - e3), e_hi + e_lo
