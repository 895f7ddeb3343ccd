r"""The two materials of the muscle-tendon complex, as pure stress updates.

A material is an immutable :class:`equinox.Module` (a pytree, so it passes through ``jit``)
with two methods, used by every caller (material-point driver, FE element, reduced model):

- ``init_state(c)``: the internal state at the start of a history, at Voigt ``c`` of C;
- ``stress(c, state, dt, a) -> (S, S_vol, new_state)``: the total PK2 stress (Voigt), its
  volumetric part (for the pressure), and the state at the end of a step of length ``dt``
  under activation ``a``. The consistent tangent is the autodiff of this map.

``stress`` is the composition of three steps, which a caller that evaluates one step many
times (Newton) uses apart: ``freeze(state, dt)`` collects what the step takes from the
history (for the muscle the Prony history term, constant within a step),
``stress_frozen(c, frozen, a) -> (S, S_vol, parts)`` is the stress at ``c`` given it, and
``advance(state, parts, dt)`` is the state at the step's end.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from fullfe.materials.energies import matrix_dev, matrix_vol, pk2, tendon_dev, tendon_vol
from fullfe.materials.fibre import fibre_pk2
from fullfe.materials.kinematics import fibre_invariant
from fullfe.materials.prony import prony_factors, prony_update

_NONE = (1.0, 0.0, 0.0)  # a placeholder fibre direction for laws without I4


class FibreParams(NamedTuple):
    """Constants of the active fibre (Eqs. 5-8) and its reference direction ``N`` (3,)."""

    sigma_max: float
    lambda_opt: float
    gamma1: float
    gamma2: float
    rate_min: float
    k_c: float
    k_e: float
    d: float
    fl_lo: float
    fl_hi: float
    velocity: float  # 1: f_V as Eq. 8; 0: f_V = 1 (rate-independent fibre)
    N: jax.Array


class Frozen(NamedTuple):
    r"""What a muscle point's stress over one step takes from its history: with Eq. 13,

    .. math::
        S_{dev} = \tilde S_{dev} + \sum_p \bar g_p H_p^{n+1}
                = \alpha\,\tilde S_{dev} + h_{dev},\qquad
        \alpha = 1 + \sum_p \bar g_p\gamma_p,\quad
        h_{dev} = \sum_p \bar g_p\,(e^{-\Delta t/\tau_p} H_p^n - \gamma_p \tilde S^n_{dev}),

    and likewise for the volumetric part: ``alpha`` and the history terms are constant within
    the step."""

    alpha: jax.Array  # ()
    h_dev: jax.Array  # (6,)
    h_vol: jax.Array  # (6,)
    lam: jax.Array  # () the (lagged) fibre stretch at the step's start
    dt: jax.Array  # () the step


class MuscleState(NamedTuple):
    """Internal state of a muscle point at the end of a step (Voigt tensors)."""

    S_dev: jax.Array  # hyperelastic deviatoric PK2 (6,) at the last step
    S_vol: jax.Array  # hyperelastic volumetric PK2 (6,)
    H: jax.Array  # deviatoric Prony variables (n_terms, 6)
    L: jax.Array  # volumetric Prony variables (n_terms, 6)
    lam: jax.Array  # fibre stretch at the last step (lagged stretch if rate_lag > 0)


class Tendon(eqx.Module):
    """Tendon and aponeurosis: hyperelastic, Eq. 1; no internal state."""

    c: jax.Array  # (C10, C20, C30)
    bulk: float

    def split(self, c):
        """Deviatoric and volumetric PK2 stresses (Voigt)."""
        S_dev = pk2(lambda i1, i2, i4, J: tendon_dev(i1, self.c), c, _NONE)
        S_vol = pk2(lambda i1, i2, i4, J: tendon_vol(J, self.bulk), c, _NONE)
        return S_dev, S_vol

    def init_state(self, c):
        return ()

    def freeze(self, state, dt):
        return ()

    def stress_frozen(self, c, frozen, a):
        S_dev, S_vol = self.split(c)
        return S_dev + S_vol, S_vol, ()

    def advance(self, state, parts, dt):
        return ()

    def stress(self, c, state, dt, a):
        return self.stress_frozen(c, (), a)


class Muscle(eqx.Module):
    """Muscle belly: visco-hyperelastic matrix (Eqs. 2-4, 11-14) plus active fibre (Eqs. 5-8)."""

    c: jax.Array  # (C10, C01, C20, C11, C02, C30, C21, C12, C03)
    k0: float
    k1: float
    bulk: float
    exp_in_compression: float
    fibre: FibreParams
    g: jax.Array  # Prony gains (n_terms,), the same for deviatoric and volumetric parts
    tau: jax.Array  # Prony times (n_terms,), s
    # Lag eps (s) of the fibre stretch rate: the state's ``lam`` is a lagged stretch l with
    # dl/dt = (lambda - l)/eps, advanced by implicit Euler, and f_V sees v = (lambda - l)/eps
    # = (lambda_{n+1} - l_n)/(eps + dt). eps = 0 (the full model) is the backward difference
    # of fullfe/MODEL.md; the reduced model's ODE form uses eps > 0 (rom/reduced/dynamics.py).
    rate_lag: float = 0.0

    def split(self, c):
        """Hyperelastic deviatoric (Eq. 3) and volumetric (Eq. 4) PK2 stresses (Voigt)."""
        dev = lambda i1, i2, i4, J: matrix_dev(i1, i2, i4, self.c, self.k0, self.k1,  # noqa: E731
                                               self.exp_in_compression)
        S_dev = pk2(dev, c, self.fibre.N)
        S_vol = pk2(lambda i1, i2, i4, J: matrix_vol(J, self.bulk), c, self.fibre.N)
        return S_dev, S_vol

    def fibre_stretch(self, c):
        return jnp.sqrt(fibre_invariant(c, self.fibre.N))

    def init_state(self, c):
        S_dev, S_vol = self.split(c)
        H = jnp.zeros((self.g.shape[0], 6), dtype=c.dtype)
        return MuscleState(S_dev, S_vol, H, H, self.fibre_stretch(c))

    def freeze(self, state, dt) -> Frozen:
        """The step's history terms (:class:`Frozen`) from the state at its start."""
        decay, gain = prony_factors(dt, self.tau)
        alpha = 1.0 + jnp.sum(self.g * gain)
        h_dev = jnp.sum((self.g * decay)[:, None] * state.H, axis=0) - (
            jnp.sum(self.g * gain) * state.S_dev)
        h_vol = jnp.sum((self.g * decay)[:, None] * state.L, axis=0) - (
            jnp.sum(self.g * gain) * state.S_vol)
        return Frozen(alpha, h_dev, h_vol, state.lam, jnp.asarray(dt, dtype=alpha.dtype))

    def frozen_history(self, rest: MuscleState, parts, dt) -> Frozen:
        r"""The :meth:`freeze` terms of every step of a history at once: what advancing the
        state ``rest`` through the steps before each one gives, from the :meth:`parts` of
        every step (leading axis ``nt``, then any point axes) and the steps ``dt`` (nt,).

        Every recurrence of :meth:`advance` is linear, its coefficients shared by all points:
        :math:`H^n_p = d^n_p H^{n-1}_p + \gamma^n_p\,\Delta\tilde S^n` (Eq. 13) and
        :math:`\ell^n = (1 - c^n)\,\ell^{n-1} + c^n\lambda^n`, :math:`c^n = \Delta t_n/(\Delta
        t_n + \varepsilon)`. So with :math:`E^{nj}_p = \prod_{k=j+1}^n d^k_p`,

        .. math::
            h^n_{dev} = \sum_{j<n}\Big(\sum_p \bar g_p E^{nj}_p\gamma^j_p\Big)\Delta\tilde
            S^j_{dev} + \sum_p \bar g_p E^{n,-1}_p H^{-1}_p - \Big(\sum_p\bar g_p
            \gamma^n_p\Big)\tilde S^{n-1}_{dev},

        one matrix product over the steps for all points (likewise the volumetric part and
        the lagged stretch) instead of a loop through them; equal to the loop to round-off
        (a test holds them together). From a step whose parts are not finite on (a failed
        solve), a point's terms are NaN, and no step before it sees it, as in the loop."""
        S_dev, S_vol, lam = parts
        nt = dt.shape[0]
        # causal as the loop is: a non-finite step (a failed solve) reaches no step before it
        bad = jnp.cumsum(~(jnp.all(jnp.isfinite(S_dev), -1) & jnp.all(jnp.isfinite(S_vol), -1)
                           & jnp.isfinite(lam)), axis=0) > 0  # (nt, points...)
        S_dev, S_vol = (jnp.where(bad[..., None], 0.0, x) for x in (S_dev, S_vol))
        lam = jnp.where(bad, 1.0, lam)
        decay, gain = prony_factors(dt[:, None], self.tau)  # (nt, terms)
        later = jnp.arange(nt)[:, None] > jnp.arange(nt)[None, :]  # k > j

        def products(f):  # (nt, nt, ...): prod_{k=j+1..n} f_k at [n, j]; 1 where n <= j
            f = f.reshape((nt, 1) + f.shape[1:])
            mask = later.reshape(later.shape + (1,) * (f.ndim - 2))
            return jnp.cumprod(jnp.where(mask, f, 1.0), axis=0)

        E = products(decay)  # (nt, nt, terms)
        M = jnp.where(later, jnp.einsum("njp,jp,p->nj", E, gain, self.g), 0.0)
        down = jnp.cumprod(decay, axis=0) * self.g  # (nt, terms): the rest state's decay
        gamma = gain @ self.g  # (nt,)

        def history(S, S0, H0):  # S (nt, ..., 6) from S0 (..., 6), H0 (..., terms, 6)
            before = jnp.concatenate([S0[None], S[:-1]])
            steps = (M @ (S - before).reshape(nt, -1)).reshape(S.shape)
            rest_part = jnp.einsum("np,...pk->n...k", down, H0)
            return steps + rest_part - gamma.reshape((nt,) + (1,) * (S.ndim - 1)) * before

        c = dt / (dt + self.rate_lag)
        A = products(1.0 - c)  # (nt, nt)
        ell = (jnp.where(~later.T, A, 0.0) @ (c[:, None] * lam.reshape(nt, -1))).reshape(
            lam.shape) + jnp.cumprod(1.0 - c).reshape((nt,) + (1,) * (lam.ndim - 1)) * rest.lam
        lam_start = jnp.concatenate([rest.lam[None], ell[:-1]])
        shape = (nt,) + (1,) * (lam.ndim - 1)
        nan = lambda x: jnp.where(bad.reshape(bad.shape + (1,) * (x.ndim - bad.ndim)),  # noqa
                                  jnp.nan, x)
        return Frozen(nan(jnp.broadcast_to((1.0 + gamma).reshape(shape), lam.shape)),
                      nan(history(S_dev, rest.S_dev, rest.H)),
                      nan(history(S_vol, rest.S_vol, rest.L)), nan(lam_start),
                      nan(jnp.broadcast_to(dt.reshape(shape), lam.shape)))

    def parts(self, c):
        """What the stress takes from ``c`` alone, whatever the history: the hyperelastic
        stresses and the fibre stretch (the parts :meth:`advance` needs)."""
        S_dev_t, S_vol_t = self.split(c)
        return S_dev_t, S_vol_t, self.fibre_stretch(c)

    def stress_parts(self, parts, fz: Frozen, a):
        """Total and volumetric PK2 from the :meth:`parts` of ``c`` within the step of
        ``fz`` (a caller that has the parts of a whole history evaluates the rest after
        them, :mod:`rom.reduced.observers`)."""
        S_dev_t, S_vol_t, lam = parts
        rate = (lam - fz.lam) / (fz.dt + self.rate_lag)
        S_vol = fz.alpha * S_vol_t + fz.h_vol
        S = fz.alpha * S_dev_t + fz.h_dev + S_vol + fibre_pk2(lam, rate, a, self.fibre)
        return S, S_vol

    def stress_frozen(self, c, fz: Frozen, a):
        """Total and volumetric PK2 at ``c`` within the step of ``fz``, and the parts that
        :meth:`advance` needs (the hyperelastic stresses and the fibre stretch)."""
        parts = self.parts(c)
        return (*self.stress_parts(parts, fz, a), parts)

    def advance(self, state, parts, dt):
        """The state at the end of the step (Eq. 13; the lagged stretch by implicit Euler)."""
        S_dev_t, S_vol_t, lam = parts
        H = prony_update(state.H, S_dev_t - state.S_dev, dt, self.tau)
        L = prony_update(state.L, S_vol_t - state.S_vol, dt, self.tau)
        ell = state.lam + dt * (lam - state.lam) / (dt + self.rate_lag)
        return MuscleState(S_dev_t, S_vol_t, H, L, ell)

    def stress(self, c, state, dt, a):
        S, S_vol, parts = self.stress_frozen(c, self.freeze(state, dt), a)
        return S, S_vol, self.advance(state, parts, dt)
