r"""The active Hill-type fibre (Eqs. 5-8): force-length, passive and force-velocity curves.

.. math::
    \sigma_{FB} = \sigma_{max}\frac{\lambda}{\lambda_0}\,[a\, f_L(\lambda^*) f_V(\dot\lambda)
    + f_P(\lambda^*)],\qquad \lambda^* = \lambda/\lambda_0,\qquad
    S_{FB} = \sigma_{FB}\,\lambda^{-2}\, N\otimes N
"""

from __future__ import annotations

import jax.numpy as jnp

from fullfe.materials.kinematics import fibre_tensor


def force_length(ls, lo=0.4, hi=1.6):
    r"""Eq. 6, :math:`f_L(\lambda^*)`, taken as 0 outside ``[lo, hi]`` (Blemker et al. 2005)."""
    f = jnp.where(ls <= 0.6, 9.0 * (ls - 0.4) ** 2, 1.0 - 4.0 * (1.0 - ls) ** 2)
    f = jnp.where(ls > 1.4, 9.0 * (ls - 1.6) ** 2, f)
    return jnp.where((ls < lo) | (ls > hi), 0.0, f)


def force_passive(ls, gamma1, gamma2):
    r"""Eq. 7, :math:`f_P(\lambda^*)`: zero below 1, exponential to 1.4, linear beyond."""
    safe = jnp.minimum(ls, 1.4)  # keeps exp finite (and its gradient) on the unused branch
    expo = gamma1 * (jnp.exp(gamma2 * (safe - 1.0)) - 1.0)
    e04 = jnp.exp(0.4 * gamma2)
    lin = gamma1 * gamma2 * e04 * ls + gamma1 * ((1.0 - 1.4 * gamma2) * e04 - 1.0)
    return jnp.where(ls <= 1.0, 0.0, jnp.where(ls <= 1.4, expo, lin))


def force_velocity(rate, rate_min, k_c, k_e, d):
    r"""Eq. 8, :math:`f_V(\dot\lambda)` with :math:`r = \dot\lambda/\dot\lambda_{min}`.

    Shortening (:math:`\dot\lambda \le 0`): :math:`(1-r)/(1+k_c r)`, floored at 0 beyond the
    maximum shortening rate (r > 1). Lengthening: :math:`d-(d-1)(1+r)/(1-k_c k_e r)`.
    """
    r = rate / rate_min
    rs = jnp.clip(r, 0.0, 1.0)
    shortening = (1.0 - rs) / (1.0 + k_c * rs)
    rl = jnp.minimum(r, 0.0)
    lengthening = d - (d - 1.0) * (1.0 + rl) / (1.0 - k_c * k_e * rl)
    return jnp.where(rate <= 0.0, shortening, lengthening)


def fibre_cauchy(lam, rate, a, p):
    r"""Eq. 5, the fibre stress :math:`\sigma_{FB}` for fibre parameters ``p`` (FibreParams)."""
    ls = lam / p.lambda_opt
    fl = force_length(ls, p.fl_lo, p.fl_hi)
    fv = force_velocity(rate, p.rate_min, p.k_c, p.k_e, p.d)
    fv = jnp.where(p.velocity > 0, fv, 1.0)
    return p.sigma_max * ls * (a * fl * fv + force_passive(ls, p.gamma1, p.gamma2))


def fibre_pk2(lam, rate, a, p):
    r""":math:`S_{FB} = \sigma_{FB}\lambda^{-2} N\otimes N`, in Voigt order (6,)."""
    return fibre_cauchy(lam, rate, a, p) / lam**2 * fibre_tensor(p.N)
