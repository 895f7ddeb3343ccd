r"""Element fields of a reduced solution: the full model's outputs on every element.

The reduced model evaluates the stresses only at its sampled Gauss points. A map of the belly
needs them everywhere: :func:`element_fields` replays the full model's element kernels along
a displacement history (e.g. ``reductor.reconstruct(sol.q)``), advancing the internal states
(the Prony variables, the fibre's last stretch) step by step exactly as the FE's solver does
after each converged step, and averages the Gauss-point outputs per element as the FE's
recorder does (:func:`fullfe.muscle.outputs.element_means`).

The strains follow from the displacement alone; the pressure :math:`p = -\mathrm{tr}\,
\sigma_{vol}/3` includes the volumetric Prony terms, so it needs the whole stress history up
to the time asked for: the replay always starts at the first time.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from fullfe.fem.element import batch_state
from fullfe.fem.quasistatic import SLOW
from fullfe.muscle.model import MuscleModel
from fullfe.muscle.outputs import element_means, point_quantities

FIELD_QUANTITIES = ("p", "p_hyd", "evol", "e1", "e3", "gmax", "stretch")
"""The element outputs of the full model (``snapshots.npz``), in its order."""
BELLY_ONLY = ("stretch",)
"""Outputs defined in the belly only (fibre stretch); NaN on the other elements."""


def _check(u_hist, activation, times, n_nodes: int):
    u = np.asarray(u_hist, dtype=float)
    a, t = np.asarray(activation, dtype=float), np.asarray(times, dtype=float)
    if u.ndim != 3 or u.shape[1:] != (n_nodes, 2):
        raise ValueError(f"u_hist must be (nt, n_nodes={n_nodes}, 2) displacements, "
                         f"got {u.shape}")
    if a.shape != (u.shape[0],) or t.shape != (u.shape[0],):
        raise ValueError(f"activation and times must be ({u.shape[0]},) like u_hist, got "
                         f"{a.shape} and {t.shape}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("times must be strictly increasing")
    return u.reshape(u.shape[0], -1), a, t


@jax.jit
def _replay(material, u_e, dNdX, wdet, state0, dts, a):
    """F-bar, PK2 and volumetric PK2 of one group at every time (a scan over the steps of the
    FE's state update): ``u_e`` (nt, ne, 4, 2), ``dts`` and ``a`` (nt,); ``dts[0]`` unused."""
    first = batch_state(material, u_e[0], dNdX, wdet, state0, SLOW, a[0])[1:]

    def step(state, x):
        u_k, dt, a_k = x
        new, Fb, S, S_vol = batch_state(material, u_k, dNdX, wdet, state, dt, a_k)
        return new, (Fb, S, S_vol)

    _, rest = jax.lax.scan(step, state0, (u_e[1:], dts[1:], a[1:]))
    return tuple(jnp.concatenate([f[None], r]) for f, r in zip(first, rest, strict=True))


@partial(jax.jit, static_argnames="quantities")
def _means(fields, N, wdet, quantities: tuple[str, ...]) -> dict:
    """The element means (nt, ne) of ``quantities`` from :func:`_replay`'s Gauss-point
    fields, as the FE's recorder takes them (:func:`~fullfe.muscle.outputs.point_quantities`
    and :func:`~fullfe.muscle.outputs.element_means`, here in JAX: only what is asked is
    computed)."""
    qp = point_quantities(*fields, N, xp=jnp)
    return element_means({q: qp[q] for q in quantities}, wdet, xp=jnp)


def element_fields(fom: MuscleModel, u_hist: np.ndarray, activation: np.ndarray,
                   times: np.ndarray, quantities: tuple[str, ...] = FIELD_QUANTITIES,
                   subdomain: str | None = None) -> dict[str, np.ndarray]:
    r"""Element means of ``quantities`` at every time: ``q -> (nt, n_elements)``.

    Parameters
    ----------
    fom
        The full model whose kernels are replayed.
    u_hist
        Nodal displacements (nt, n_nodes, 2), e.g. a reduced solution reconstructed.
    activation, times
        The activation and the times (nt,), the first the initial instant.
    quantities
        Which of :data:`FIELD_QUANTITIES` to return.
    subdomain
        Only the material group of this subdomain (e.g. ``'belly'``; cheaper); None: all.

    Returns
    -------
    dict
        Per quantity an (nt, n_elements) array, NaN outside the groups evaluated, outside
        the belly for :data:`BELLY_ONLY` quantities and from the first time whose
        displacement is not finite (a reduced solve that failed there) on.

    Notes
    -----
    The first time is a history-free equilibrium (step length ``SLOW``: relaxed stress, zero
    fibre rate) from fresh states; each later step :math:`k` advances the states over
    :math:`\Delta t = t_k - t_{k-1}`, as :func:`fullfe.fem.quasistatic.solve_quasistatic` does.
    """
    unknown = [q for q in quantities if q not in FIELD_QUANTITIES]
    if unknown:
        raise ValueError(f"unknown quantity {unknown[0]!r}; allowed: {', '.join(FIELD_QUANTITIES)}")
    u, a, t = _check(u_hist, activation, times, fom.mesh.p.shape[1])
    bad = ~np.all(np.isfinite(u), axis=1)
    n_ok = int(np.argmax(bad)) if bad.any() else t.size  # the steps before the first failure
    out = {q: np.full((t.size, fom.mesh.t.shape[1]), np.nan) for q in quantities}
    if n_ok == 0:
        return out
    asm = fom.problem.assembler()
    N = fom.geometry.fibre_direction()
    u, a = u.copy(), a.copy()
    u[n_ok:], a[n_ok:] = u[n_ok - 1], a[n_ok - 1]  # the full grid (one compiled shape), masked
    dts = np.concatenate([[SLOW], np.diff(t)])
    for g, grp in enumerate(asm.groups):
        if subdomain is not None and subdomain not in grp.name.split("+"):
            continue
        u_e = u.reshape(t.size, -1, 2)[:, fom.mesh.t[:, grp.elements].T]  # (nt, ne, 4, 2)
        fields = _replay(grp.material, jnp.asarray(u_e), *asm.geo[g],
                         asm.init_states(u[0])[g], jnp.asarray(dts), jnp.asarray(a))
        means = _means(fields, jnp.asarray(N), jnp.asarray(asm.wdet[grp.elements]),
                       tuple(quantities))
        for q in quantities:
            if q not in BELLY_ONLY or grp.name == "belly":
                out[q][:n_ok, grp.elements] = np.asarray(means[q])[:n_ok]
    return out
