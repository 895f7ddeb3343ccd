r"""Prony-series viscosity of the matrix (Eqs. 11-14, Appendix A), discrete and continuous.

Internal stress variables :math:`H_p = \int_0^t e^{-(t-s)/\tau_p}\,\dot{\tilde S}(s)\,ds`,
so :math:`S = \tilde S + \sum_p \bar g_p H_p`.
"""

from __future__ import annotations

import jax.numpy as jnp


def prony_factors(dt, tau):
    r"""Per-term decay :math:`e^{-\Delta t/\tau_p}` and gain
    :math:`\gamma_p = (1-e^{-\Delta t/\tau_p})/(\Delta t/\tau_p)` of Eq. 13."""
    x = dt / tau
    decay = jnp.exp(-x)
    return decay, -jnp.expm1(-x) / x


def prony_update(H, dS, dt, tau):
    r"""Eq. 13: :math:`H^{n+1}_p = e^{-\Delta t/\tau_p} H^n_p
    + \gamma_p\,(\tilde S_{n+1}-\tilde S_n)`.

    ``H`` has shape (n_terms, 6), ``dS`` (6,) (Voigt). Exact when :math:`\tilde S` is linear
    in time over the step.
    """
    decay, gain = prony_factors(dt, tau)
    return decay[:, None] * H + gain[:, None] * dS


def prony_rate(z, S_tilde, tau):
    r"""Continuous form for an ODE solver, in :math:`z_p = H_p - \tilde S`:

    .. math:: \dot z_p = -(z_p + \tilde S)/\tau_p

    which needs no time derivative of :math:`\tilde S`. ``z`` is (n_terms, ...).
    """
    shape = (-1,) + (1,) * (z.ndim - 1)
    return -(z + S_tilde[None]) / tau.reshape(shape)
