r"""Strain energies of the passive tissues (Eqs. 1-4), as functions of the invariants.

The PK2 stress of an energy is :math:`S = 2\,\partial W/\partial C` (:func:`pk2`): the
energy's derivatives with respect to its four invariants by :func:`jax.grad`, chained with
the invariants' derivatives with respect to C in closed form
(:func:`fullfe.materials.kinematics.invariant_stress`). The laws are written once, as
energies.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from fullfe.materials.kinematics import invariant_stress, invariants

# exponents (i, j) of the generalized Rivlin matrix law, in the order of Muscle.c
RIVLIN_EXPONENTS = ((1, 0), (0, 1), (2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3))


def tendon_dev(i1, c):
    r"""Eq. 1, deviatoric: :math:`\sum_{i=1}^3 C_{i0} (\bar I_1 - 3)^i`; ``c = (C10, C20, C30)``."""
    x = i1 - 3.0
    return c[0] * x + c[1] * x**2 + c[2] * x**3


def tendon_vol(J, bulk):
    r"""Eq. 1, volumetric: :math:`\tfrac{K}{2}(J-1)^2`."""
    return 0.5 * bulk * (J - 1.0) ** 2


def matrix_dev(i1, i2, i4, c, k0, k1, exp_in_compression):
    r"""Eq. 3: :math:`\sum_{1\le i+j\le 3} C_{ij}(\bar I_1-3)^i(\bar I_2-3)^j
    + k_0\{\exp[k_1(\bar I_4-1)^2]-1\}`.

    ``exp_in_compression`` (0 or 1) keeps the exponential term for :math:`\bar I_4 < 1`.
    """
    x, y = i1 - 3.0, i2 - 3.0
    rivlin = sum(c[n] * x**i * y**j for n, (i, j) in enumerate(RIVLIN_EXPONENTS))
    fibre = k0 * (jnp.exp(k1 * (i4 - 1.0) ** 2) - 1.0)
    return rivlin + jnp.where(i4 >= 1.0, 1.0, exp_in_compression) * fibre


def matrix_vol(J, bulk):
    r"""Eq. 4: :math:`\tfrac{K}{2}(\ln J)^2`."""
    return 0.5 * bulk * jnp.log(J) ** 2


def pk2(energy, c, N):
    r"""Voigt PK2 stress :math:`S = 2\,\partial W/\partial C` of ``energy(I1bar, I2bar, I4bar, J)``
    at Voigt ``c`` (6,); ``N`` is the fibre direction used by :math:`\bar I_4`.

    ``jax.grad`` differentiates the energy in its four scalar invariants only; their
    derivatives with respect to C are closed forms (a test holds the result against
    ``jax.grad`` of the energy over the six components of C, to round-off). Through the
    six components themselves, reverse mode cost thirty times the energy (570 ns a point
    against 13-20 ns: rom/ROM.md, Speed), and forward-over-reverse for the tangent more."""
    inv = invariants(c, N)
    dW = jax.grad(energy, argnums=(0, 1, 2, 3))(*inv)
    return invariant_stress(dW, inv, c, N)
