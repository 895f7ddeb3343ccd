r"""Material-point driver: stress histories of a homogeneous deformation history.

This is what a user calibrating or inspecting a material calls, and it runs the very same
``update`` as the finite element model::

    from fullfe.materials import drive, simple_shear, load_materials
    muscle = load_materials()["muscle"]
    t = np.linspace(0, 1, 101)
    out = drive(muscle, simple_shear(0.2 * t), t, activation=t)
    out.sigma[-1], out.p[-1]
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fullfe.materials.kinematics import cauchy, from_voigt, right_cauchy_green


class PointHistory(NamedTuple):
    """Histories at the ``n`` times of a material-point run."""

    times: np.ndarray  # (n,)
    F: np.ndarray  # (n, 3, 3)
    S: np.ndarray  # total second Piola-Kirchhoff stress (n, 3, 3)
    S_vol: np.ndarray  # its volumetric (visco-)hyperelastic part (n, 3, 3)
    sigma: np.ndarray  # Cauchy stress (n, 3, 3)
    p: np.ndarray  # pressure of the volumetric (visco-)hyperelastic stress, + in compression
    p_hyd: np.ndarray  # hydrostatic pressure of the whole stress, -tr(sigma)/3
    states: Any  # internal states (pytree of arrays with leading axis n); () for no state


def _check_history(F, times, activation):
    F = np.asarray(F, dtype=float)
    times = np.asarray(times, dtype=float)
    if F.ndim != 3 or F.shape[1:] != (3, 3):
        raise ValueError(f"F must have shape (n, 3, 3), got {F.shape}")
    if times.shape != (F.shape[0],):
        raise ValueError(f"times must have shape ({F.shape[0]},), got {times.shape}")
    if not (np.all(np.isfinite(F)) and np.all(np.isfinite(times))):
        raise ValueError("F and times must be finite")
    J = np.linalg.det(F)
    if np.any(J <= 0):
        k = int(np.argmax(J <= 0))
        raise ValueError(f"det F must be > 0 (no inversion); det F = {J[k]:.4g} at index {k}")
    if np.any(np.diff(times) <= 0):
        k = int(np.argmax(np.diff(times) <= 0))
        raise ValueError(f"times must increase strictly; time step {k} -> {k + 1} is "
                         f"{times[k + 1] - times[k]:.4g} s")
    a = np.zeros_like(times) if activation is None else np.asarray(activation, dtype=float)
    if a.ndim > 1 or (a.ndim == 1 and a.shape != times.shape):
        raise ValueError(f"activation must be a scalar or have shape {times.shape} like the "
                         f"times, got shape {a.shape}")
    a = np.broadcast_to(a, times.shape)
    if not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > 1):
        raise ValueError(f"activation must lie in [0, 1]; got range [{a.min()}, {a.max()}]")
    return F, times, a


@jax.jit
def _run(material, F, times, a):
    c = jax.vmap(right_cauchy_green)(F)

    def step(carry, inp):
        state, t_prev = carry
        c_n, t_n, a_n = inp
        S, S_vol, new = material.stress(c_n, state, t_n - t_prev, a_n)
        return (new, t_n), (S, S_vol, new)

    state0 = material.init_state(c[0])
    S0, S_vol0, _ = material.stress(c[0], state0, 1.0, a[0])  # rate 0 and no history at t0
    _, (S, S_vol, states) = jax.lax.scan(step, (state0, times[0]), (c[1:], times[1:], a[1:]))
    S = jnp.concatenate([S0[None], S])
    S_vol = jnp.concatenate([S_vol0[None], S_vol])
    states = jax.tree.map(lambda s0, s: jnp.concatenate([s0[None], s]), state0, states)
    return S, S_vol, states


def drive(material, F, times, activation=None) -> PointHistory:
    """Run ``material`` through the deformation history ``F`` (n, 3, 3) at ``times`` (n,).

    The first entry is the initial state (no history, zero fibre rate); each later one is a step
    of length ``times[k] - times[k-1]`` with the backward-difference fibre rate. ``activation``
    is a scalar or an (n,) array in [0, 1] (default 0).
    """
    F, times, a = _check_history(F, times, activation)
    S, S_vol, states = _run(material, jnp.asarray(F), jnp.asarray(times), jnp.asarray(a))
    S, S_vol = from_voigt(S), from_voigt(S_vol)
    sig = jax.vmap(cauchy)(F, S)
    sig_vol = jax.vmap(cauchy)(F, S_vol)
    p = -jnp.trace(sig_vol, axis1=1, axis2=2) / 3.0
    p_hyd = -jnp.trace(sig, axis1=1, axis2=2) / 3.0
    as_np = lambda x: np.asarray(x)  # noqa: E731
    return PointHistory(times, F, as_np(S), as_np(S_vol), as_np(sig), as_np(p), as_np(p_hyd),
                        jax.tree.map(as_np, states))


def simple_shear(gamma) -> np.ndarray:
    """Deformation gradients of in-plane simple shear, F = I + gamma e1 x e2, for each gamma."""
    gamma = np.atleast_1d(np.asarray(gamma, dtype=float))
    F = np.tile(np.eye(3), (gamma.size, 1, 1))
    F[:, 0, 1] = gamma
    return F


def plane_strain_stretch(stretch, lateral=None) -> np.ndarray:
    """F = diag(stretch, lateral, 1); ``lateral`` defaults to 1/stretch (isochoric)."""
    stretch = np.atleast_1d(np.asarray(stretch, dtype=float))
    lateral = 1.0 / stretch if lateral is None else np.broadcast_to(lateral, stretch.shape)
    F = np.tile(np.eye(3), (stretch.size, 1, 1))
    F[:, 0, 0], F[:, 1, 1] = stretch, lateral
    return F


def uniaxial_plane_strain(material, stretch, times, activation=None, iters=30):
    """Plane-strain uniaxial tension/compression: F = diag(stretch, l2, 1) with the lateral
    stretch ``l2`` solved at every step (history included) so that sigma_22 = 0.

    Returns the :class:`PointHistory` of the solved history.
    """
    stretch = np.asarray(stretch, dtype=float)
    F, times, a = _check_history(plane_strain_stretch(stretch), times, activation)
    l2 = _lateral(material, jnp.asarray(stretch), jnp.asarray(times), jnp.asarray(a), iters)
    return drive(material, plane_strain_stretch(stretch, np.asarray(l2)), times, a)


@jax.jit
def _lateral(material, stretch, times, a, iters):
    def c_of(l1, l2):
        return jnp.stack([l1**2, l2**2, 1.0, 0.0, 0.0, 0.0])

    def s22(l2, l1, state, dt, a_n):
        # state None: the first entry, evaluated with the history-free state of its own c
        c = c_of(l1, l2)
        st = material.init_state(c) if state is None else state
        S, _, new = material.stress(c, st, dt, a_n)
        return S[1], new

    def solve(l1, state, dt, a_n):
        def body(_, l2):
            r, drdl = jax.value_and_grad(lambda x: s22(x, l1, state, dt, a_n)[0])(l2)
            return l2 - r / drdl
        l2 = jax.lax.fori_loop(0, iters, body, 1.0 / l1)
        return l2, s22(l2, l1, state, dt, a_n)[1]

    l20, _ = solve(stretch[0], None, 1.0, a[0])
    state0 = material.init_state(c_of(stretch[0], l20))

    def step(carry, inp):
        state, t_prev = carry
        l1, t_n, a_n = inp
        l2, new = solve(l1, state, t_n - t_prev, a_n)
        return (new, t_n), l2

    _, l2 = jax.lax.scan(step, (state0, times[0]), (stretch[1:], times[1:], a[1:]))
    return jnp.concatenate([l20[None], l2])


def relaxation_step(stretch: float, t_ramp: float, t_end: float, n: int = 201):
    """Times and stretches of a ramp-and-hold test: linear ramp 1 -> ``stretch`` over
    ``t_ramp`` s, then hold to ``t_end``. Returns ``(times, stretches)`` for
    :func:`plane_strain_stretch` or :func:`uniaxial_plane_strain`.
    """
    if not 0 < t_ramp < t_end:
        raise ValueError(f"need 0 < t_ramp < t_end, got t_ramp={t_ramp}, t_end={t_end}")
    times = np.unique(np.concatenate([np.linspace(0, t_ramp, max(n // 10, 2)),
                                      np.linspace(t_ramp, t_end, n)]))
    return times, 1.0 + (stretch - 1.0) * np.minimum(times / t_ramp, 1.0)
