r"""Energy-conserving sampling and weighting (ECSW, Farhat et al. 2015) of the elements.

Weights :math:`w \ge 0` with few non-zeros such that, at training states :math:`k`,

.. math::
    \sum_e w_e\,\Phi_e^T r^b_e(u_k) \approx \sum_e \Phi_e^T r^b_e(u_k), \qquad
    b \in \{\text{fibre}, \text{rest}\}.

The two blocks are fitted separately (``fullfe/MODEL.md``): with no external load the total
reduced force is zero at every equilibrium, so a fit of the sum alone is degenerate; the
active-fibre contribution and the rest (matrix, tendon) cancel only in sum. The fibre block is
the total minus the contribution of the same muscle with :math:`\sigma_{max} = 0`. Training
states are the projected full-model snapshots :math:`\Phi q_k` with internal states replayed
along them. Each (state, block) group of rows is scaled by its own target norm so that all
states count alike. The weights come from a greedy non-negative least squares (Lawson-Hanson
active set, stopped at the tolerance, Chapman et al. 2017).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from fullfe.element import element_residual, element_state
from fullfe.materials.laws import Muscle
from fullfe.progress import Progress
from fullfe.quasistatic import SLOW

from .galerkin import _EL, ReducedOperator, element_u, init_states


def without_fibre(material):
    """The material with the active and passive fibre stress switched off."""
    if not isinstance(material, Muscle):
        return material
    return eqx.tree_at(lambda m: m.fibre, material, material.fibre._replace(sigma_max=0.0))


def _contributions(op: ReducedOperator, q, states, dt, a):
    """Per group: projected element forces (n, r) of the fibre block and of the rest."""
    out = []
    for mat, go, st in zip(op.materials, op.groups, states, strict=True):
        args = (element_u(go, q), go.dNdX, go.wdet, st, dt, a)
        total = jax.vmap(element_residual, in_axes=_EL)(mat, *args).reshape(-1, 8)
        rest = jax.vmap(element_residual, in_axes=_EL)(without_fibre(mat), *args).reshape(-1, 8)
        fibre = op.thickness * jnp.einsum("eir,ei->er", go.phi, total - rest)
        out.append((fibre, op.thickness * jnp.einsum("eir,ei->er", go.phi, rest)))
    return tuple(out)


@jax.jit
def replay_contributions(op: ReducedOperator, times, activation, qs):
    """Element contributions (per group, (nt, n, r) fibre and rest) along the reduced
    coordinates ``qs`` (nt, r), internal states updated as the reduced model would."""

    def step(states, x):
        q, dt, a = x
        c = _contributions(op, q, states, dt, a)
        new = tuple(jax.vmap(element_state, in_axes=_EL)(mat, element_u(go, q), go.dNdX,
                                                         go.wdet, st, dt, a)[0]
                    for mat, go, st in zip(op.materials, op.groups, states, strict=True))
        return new, c

    dts = jnp.concatenate([jnp.array([SLOW]), jnp.diff(times)])
    return jax.lax.scan(step, init_states(op, qs[0] * 0), (qs, dts, activation))[1]


def ecsw_system(blocks: list[np.ndarray], floor: float = 1e-12):
    """Rows of the fit from element contributions ``blocks`` (each (n_rows, n_elem), one
    per state and block): ``G`` and target ``b = G 1``, each block scaled by its target norm;
    blocks with a target below ``floor`` times the largest are dropped."""
    targets = [B.sum(axis=1) for B in blocks]
    big = max(np.linalg.norm(t) for t in targets)
    keep = [(B, t) for B, t in zip(blocks, targets, strict=True) if np.linalg.norm(t) > floor * big]
    G = np.concatenate([B / np.linalg.norm(t) for B, t in keep])
    return G, np.concatenate([t / np.linalg.norm(t) for B, t in keep])


def greedy_nnls(G: np.ndarray, b: np.ndarray, rtol: float, max_nonzero: int | None = None):
    r"""Sparse :math:`w \ge 0` with :math:`\|Gw - b\| \le \mathrm{rtol}\,\|b\|`: Lawson-Hanson
    active-set NNLS that adds one column at a time and stops at the tolerance.

    The iterations work on the Gram matrix :math:`G^TG` and :math:`G^Tb` (one matrix product
    of the tall ``G``, then only (n, n) work per iteration); the returned residual is
    recomputed from ``G``. Returns ``(w, relative_residual)``.
    """
    G, b = np.asarray(G, dtype=float), np.asarray(b, dtype=float)
    n = G.shape[1]
    max_nonzero = n if max_nonzero is None else int(max_nonzero)
    gram, c, bb = G.T @ G, G.T @ b, float(b @ b)
    w, active = np.zeros(n), np.zeros(n, dtype=bool)
    stalled = np.zeros(n, dtype=bool)

    def res2(w):
        return max(bb - 2.0 * w @ c + w @ gram @ w, 0.0)

    for _ in range(3 * n):  # each pass adds a column; drops are rare
        if res2(w) <= rtol**2 * bb or active.sum() >= max_nonzero:
            break
        grad = c - gram @ w
        grad[active | stalled] = -np.inf
        j = int(np.argmax(grad))
        if grad[j] <= 0:
            break
        active[j] = True
        w = _nnls_inner(gram, c, w, active)
        stalled[j] = not active[j]  # round-off refused it: do not try it again at once
        if active[j]:
            stalled[:] = False
    return w, float(np.linalg.norm(G @ w - b) / np.sqrt(bb))


def _nnls_inner(gram, c, w, active):
    """Least squares on the active columns (normal equations), stepping back (and dropping
    columns) until the solution is positive (the inner loop of Lawson-Hanson); updates
    ``active`` in place."""
    while True:
        idx = np.flatnonzero(active)
        z = np.zeros_like(w)
        z[idx] = np.linalg.lstsq(gram[np.ix_(idx, idx)], c[idx], rcond=None)[0]
        if np.all(z[idx] > 0):
            return z
        neg = idx[z[idx] <= 0]
        alpha = np.min(w[neg] / (w[neg] - z[neg]))
        w = w + alpha * (z - w)
        active &= w > 1e-14 * max(1.0, w.max())
        w[~active] = 0.0
        if not active.any():
            return w


def ecsw_weights(reductor, snapshots, rtol: float, max_nonzero: int | None = None,
                 progress: bool = False):
    """ECSW weights per mesh element (n_elements,) for ``reductor``'s basis, trained on the
    full-model ``snapshots`` (a list of :class:`rom.snapshots.Snapshots`).

    Returns ``(weights, info)``; ``info``: ``sampled`` (element indices), ``residual`` (the
    relative training residual of the fit), ``rows`` and ``rtol``.
    """
    from .reductor import GalerkinReductor

    full = GalerkinReductor(reductor.fom, reductor.basis)  # every element, weight 1
    op = full.reduce(bucket=1).op  # no padding: the rows are the evaluated elements
    cols = [g.elements[full.evaluated(i)[0]] for i, g in enumerate(full.groups)]
    order = np.concatenate(cols)
    blocks = []
    with Progress(len(snapshots), "hyper-reduction fit", bar=None if progress else False) as bar:
        for s in snapshots:
            qs = full.project(s.u)
            c = replay_contributions(op, jnp.asarray(s.times), jnp.asarray(s.activation),
                                     jnp.asarray(qs))
            for b in range(2):  # fibre, rest
                per_elem = np.concatenate([np.asarray(g[b]) for g in c], axis=1)  # (nt, n, r)
                blocks.extend(np.transpose(per_elem, (0, 2, 1)))  # nt blocks of (r, n)
            if progress:
                bar.advance(f"replayed {s.name}")
    G, target = ecsw_system(blocks)
    w_local, residual = greedy_nnls(G, target, rtol, max_nonzero)
    weights = np.zeros(reductor.problem.mesh.t.shape[1])
    weights[order] = w_local
    info = {"sampled": np.flatnonzero(weights > 0), "residual": residual,
            "rows": int(G.shape[0]), "rtol": rtol}
    return weights, info
