r"""The two materials of the muscle-tendon complex, as pure stress updates.

A material is an immutable :class:`equinox.Module` (a pytree, so it passes through ``jit``)
with two methods, used by every caller (material-point driver, FE element, reduced model):

- ``init_state(c)``: the internal state at the start of a history, at Voigt ``c`` of C;
- ``stress(c, state, dt, a) -> (S, S_vol, new_state)``: the total PK2 stress (Voigt), its
  volumetric part (for the pressure), and the state at the end of a step of length ``dt``
  under activation ``a``. The consistent tangent is the autodiff of this map.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .energies import matrix_dev, matrix_vol, pk2, tendon_dev, tendon_vol
from .fibre import fibre_pk2
from .kinematics import fibre_invariant
from .prony import prony_stress, prony_update

_NONE = jnp.array([1.0, 0.0, 0.0])  # a placeholder fibre direction for laws without I4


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

    def stress(self, c, state, dt, a):
        S_dev, S_vol = self.split(c)
        return S_dev + S_vol, S_vol, ()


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
    # of fullfe/MODEL.md; the reduced model's ODE form uses eps > 0 (rom/dynamics.py).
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

    def stress(self, c, state, dt, a):
        S_dev_t, S_vol_t = self.split(c)
        H = prony_update(state.H, S_dev_t - state.S_dev, dt, self.tau)
        L = prony_update(state.L, S_vol_t - state.S_vol, dt, self.tau)
        lam = self.fibre_stretch(c)
        rate = (lam - state.lam) / (dt + self.rate_lag)
        S_fb = fibre_pk2(lam, rate, a, self.fibre)
        S_vol = prony_stress(S_vol_t, L, self.g)
        S = prony_stress(S_dev_t, H, self.g) + S_vol + S_fb
        return S, S_vol, MuscleState(S_dev_t, S_vol_t, H, L, state.lam + dt * rate)
