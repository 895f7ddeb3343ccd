r"""Empirical cubature of the reduced internal force at the Gauss points (Hernández, Caicedo
& Ferrer, CMAME 2017), fitted as ECSW over point columns.

Weights :math:`x_p \ge 0`, few of them non-zero, such that for the training states :math:`k`
and blocks :math:`b`

.. math::
    \sum_p x_p\,\Phi_{e(p)}^T f^b_{kp} \approx \sum_p \Phi_{e(p)}^T f^b_{kp},

:math:`f^b_{kp}` being the internal force (8,) of Gauss point :math:`p` with its exact
quadrature weight; the cubature weight of a point is :math:`\omega_p = x_p\,w_p\det J_p`.
The number of points it needs is bounded by the rank of the integrand snapshots, of the order
of the modes.

The blocks (``fullfe/MODEL.md``, the reduced model's notes): with no external load the
reduced internal force is zero at every equilibrium, so a fit of the total is degenerate. The
fibre and the rest cancel only in sum; and since the fibre stress is affine in the
activation, :math:`f = f_{rest} + f_{passive} + a\,f_{active}`, fitting the three blocks
apart makes the cubature exact for *any* activation at a training displacement, a
non-equilibrium state (what Newton sees at the start of a step). The blocks are the point
forces of the matrix and tendon alone (:math:`\sigma_{max} = 0`), of the passive fibre
(:math:`a = 0` minus that) and of the active fibre per unit activation (:math:`a = 1` minus
:math:`a = 0`).

The training states are the full model's snapshots (every ``stride``-th step), the internal
states replayed along them with the full model's kernels: the point forces are independent
of the basis (:func:`point_forces`, computed once per history), and a new basis only needs
their projection. Each (state, block) group of rows is scaled by its own target norm (floored:
:data:`STATE_FLOOR`) so that all states count alike; the weights come from the greedy
NNLS of :mod:`rom.reduction.nnls`.
"""

from __future__ import annotations

import logging
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from scipy.linalg.blas import dsyrk

from fullfe.base.progress import Progress
from fullfe.fem.assembly import element_dofs, quad_geometry
from fullfe.fem.point import point_kinematics, point_residual
from fullfe.fem.quasistatic import SLOW
from fullfe.materials.kinematics import plane_strain_c
from fullfe.materials.laws import Muscle
from rom.reduced import operator as opr
from rom.reduction.nnls import greedy_nnls

log = logging.getLogger(__name__)

BLOCKS = ("rest", "passive fibre", "active fibre")


def without_fibre(material):
    """The material with the active and passive fibre stress switched off."""
    if not isinstance(material, Muscle):
        return material
    return eqx.tree_at(lambda m: m.fibre, material, material.fibre._replace(sigma_max=0.0))


class ElementPoints(NamedTuple):
    """Gauss points with their elements' data, evaluated with the full model's element code
    (the training forces are computed in the elements' dofs, before any basis exists)."""

    dNdX: jax.Array  # (P, 4, 4, 2): the element's shape-function gradients
    wdet: jax.Array  # (P, 4): the element's quadrature weights (F-bar mean dilatation)
    sel: jax.Array  # (P, 4): one-hot, which of the element's points this is
    weight: jax.Array  # (P,): the point's exact weight


_ALONG = (None, 0, 0, 0, 0, 0, 0, None)  # vmap over points: material and activation shared


def _point_c(pts: ElementPoints, u_e):
    """The plane-strain Voigt C-bar (P, 6) at the points, given their elements' nodal
    displacements ``u_e`` (P, 4, 2)."""
    c3 = jax.vmap(lambda u, d, w, s: point_kinematics(u, d, w, s)[0])(
        u_e, pts.dNdX, pts.wdet, pts.sel)
    return jax.vmap(plane_strain_c)(c3)


def point_order(fom) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per group the (element, local point) of its Gauss points: the order of the fit's
    point columns."""
    return [(np.repeat(g.elements, 4), np.tile(np.arange(4), g.elements.size))
            for g in fom.problem.groups()]


def all_points(fom):
    """Every Gauss point of every group, as ``(group, ElementPoints)`` with the exact
    weights; and, per group, the points' (element, local point) (:func:`point_order`)."""
    dNdX, wdet = quad_geometry(fom.mesh)
    out = []
    for g, (e, q) in zip(fom.problem.groups(), point_order(fom), strict=True):
        pts = ElementPoints(jnp.asarray(dNdX[e]), jnp.asarray(wdet[e]),
                            jnp.asarray(np.eye(4)[q]), jnp.asarray(wdet[e, q]))
        out.append((g, pts, e, q))
    return out


def _block_forces(material, pts, u_e, frozen, a):
    """Point forces (3, P, 8) of the three blocks at one state, and the parts at ``a``."""
    args = (u_e, pts.dNdX, pts.wdet, pts.sel, pts.weight, frozen)
    f = jax.vmap(point_residual, in_axes=_ALONG)
    rest = f(without_fibre(material), *args, a)[0]
    f0, (_, _, parts), _ = f(material, *args, 0.0)
    f1 = f(material, *args, 1.0)[0]
    return jnp.stack([rest, f0 - rest, f1 - f0]), parts


@jax.jit
def _replay(materials, points, u_hist, times, activation):
    """Per group the point forces (nt, 3, P, 8) along a displacement history ``u_hist``
    (nt, n_nodes, 2), internal states advanced as the full model's."""
    states0 = tuple(jax.vmap(m.init_state)(_point_c(p, u_hist[0][nodes]))
                    for m, (p, nodes) in zip(materials, points, strict=True))

    def step(states, x):
        u, dt, a = x
        out, new = [], []
        for mat, (pts, nodes), st in zip(materials, points, states, strict=True):
            fz = opr.freeze(mat, st, dt)
            forces, parts = _block_forces(mat, pts, u[nodes], fz, a)
            out.append(forces)
            new.append(opr.advance(mat, st, parts, dt))
        return tuple(new), tuple(out)

    dts = jnp.concatenate([jnp.array([SLOW]), jnp.diff(times)])
    return jax.lax.scan(step, states0, (u_hist, dts, activation))[1]


def point_forces(fom, snapshot, stride: int) -> list[np.ndarray]:
    """Per group the block point forces (n_states, 3, P, 8) (float32) of one full-model
    history at every ``stride``-th step (and the last): basis-independent training data."""
    groups = all_points(fom)
    mesh_t = fom.mesh.t.T
    points = tuple((pts, jnp.asarray(mesh_t[e])) for _, pts, e, _ in groups)
    materials = tuple(g.material for g, *_ in groups)
    f = _replay(materials, points, jnp.asarray(snapshot.u), jnp.asarray(snapshot.times),
                jnp.asarray(snapshot.activation))
    keep = np.unique(np.r_[np.arange(1, snapshot.times.size, stride), snapshot.times.size - 1])
    return [np.asarray(x[keep], dtype=np.float32) for x in f]


MAX_STATES = 480
"""The fit uses at most this many training states in all (each history's evenly thinned):
the Gram's cost grows with them, its accuracy hardly (the states of a history are close).
240 was tried (the Gram at half the cost, about 2 s less per fit of a fold): three
leave-one-out folds were as accurate (RoI pressure 0.36, 0.26, 0.05 % against 0.42,
0.14, 0.07 %), but the greedy then picked other what-if histories, and the error model
calibrated on them flagged 10 of the 40 validation histories that were within their targets
(its strain bounds 2-16 % for true errors of 0.04 %): kept at 480."""


STATE_FLOOR = 1e-2
"""A (state, block) group of rows is scaled by its target norm, but by no less than this
fraction of the block's largest along the history: near a rest state the totals cancel
(the reduced force of each block is almost zero while its points' forces are not), and a
unit scale there would ask the fit for the round-off."""


def _point_rows(f, phi):
    """The projected point forces (P, s 3 r) of point forces ``f`` (s, 3, P, 8) on the basis
    rows ``phi`` (P, 8, r): per point one matrix product (``einsum`` would loop); a point's
    row holds its (state, block, mode) components."""
    s, b, p, j = f.shape
    return np.matmul(f.transpose(2, 0, 1, 3).reshape(p, s * b, j), phi).reshape(p, -1)


TRANSPOSE_BLOCK = 256  # points per block of the cast-and-transpose (cache-sized)


def fit_system(fom, basis_full: np.ndarray, forces: list[list[np.ndarray]],
               columns: np.ndarray | None = None):
    """The normal equations of the fit: the Gram of the scaled point columns (its upper
    triangle: what :func:`rom.reduction.nnls.greedy_nnls` reads) and the right side (both over every
    point of every group, in :func:`all_points` order; ``columns``: over these points alone,
    increasing indices in that order, while the target is still every point's sum; each
    group's rows of them are gathered before the transposition).

    Per history the point rows (state, block, mode) are cast to float64 (the sums need it)
    and transposed into one buffer block by block, scaled in place by each (state, block)'s
    norm, and added to the Gram by BLAS ``syrk``."""
    dofs = element_dofs(fom.mesh)
    phis = [basis_full[dofs[e]].astype(np.float32) for e, _ in point_order(fom)]  # (P, 8, r)
    n, r = sum(p.shape[0] for p in phis), phis[0].shape[2]
    picks = None  # per group, its points among ``columns`` (in order: the Gram's)
    if columns is not None:
        cols = np.asarray(columns)
        if not np.all(np.diff(cols) > 0):
            raise ValueError("columns must be increasing point indices")
        starts = np.cumsum([0] + [p.shape[0] for p in phis[:-1]])
        picks = [c - s for c, s in zip(np.split(cols, np.searchsorted(cols, starts[1:])),
                                       starts, strict=True)]
        n = cols.size
    gram, rhs, bb = np.zeros((n, n), order="F"), np.zeros(n), 0.0
    total = sum(f[0].shape[0] for f in forces)
    thin = max(1, int(np.ceil(total / MAX_STATES)))
    buf = np.empty(0)
    for per_group in forces:  # one history
        keep = np.unique(np.r_[np.arange(0, per_group[0].shape[0], thin),
                               per_group[0].shape[0] - 1])
        blocks = [_point_rows(f[keep], phi) for f, phi in zip(per_group, phis, strict=True)]
        target = sum(x.sum(axis=0, dtype=np.float64) for x in blocks)  # exact weights: x = 1
        norms = np.linalg.norm(target.reshape(keep.size, len(BLOCKS), r), axis=-1)  # (s, 3)
        norms = np.maximum(norms, STATE_FLOOR * norms.max(axis=0)).ravel()
        used = np.flatnonzero(np.repeat(norms > 0, r))  # rows of a zero block: none
        scale = 1.0 / np.repeat(norms, r)[used]
        if buf.size < used.size * n:  # one buffer for all histories: no new pages each
            buf = np.empty(used.size * n)
        G = buf[:used.size * n].reshape(used.size, n)
        if picks is not None:  # the rows of the points the Gram is over alone
            blocks = [x[i] for x, i in zip(blocks, picks, strict=True)]
        k = 0
        for x in blocks:
            x = x if used.size == x.shape[1] else x[:, used]
            for i in range(0, x.shape[0], TRANSPOSE_BLOCK):
                part = x[i:i + TRANSPOSE_BLOCK]
                G[:, k + i:k + i + part.shape[0]] = part.T
            k += x.shape[0]
        G *= scale[:, None]
        t = target[used] * scale
        gram = dsyrk(1.0, G.T, c=gram, beta=1.0, overwrite_c=True)  # the upper triangle
        rhs += G.T @ t
        bb += float(t @ t)
    return gram, rhs, bb


def cubature_weights(reductor, forces: list[list[np.ndarray]], rtol: float,
                     max_points: int | None = None, exclude: np.ndarray | None = None,
                     candidates: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Cubature weights (n_elements, 4) for ``reductor``'s basis from the training point
    forces (:func:`point_forces` of each history); ``exclude`` (n_elements, 4) marks points
    it may not use (an independent second rule); ``candidates`` (n_elements, 4) the only
    points it may use (a fit that starts from another fit's points). The Gram is over the
    points it may use alone. Returns ``(weights, info)``; ``info``: ``points`` (the number
    selected), ``residual`` (relative training residual), ``rtol``."""
    fom = reductor.fom
    order = point_order(fom)  # the Gram's
    allowed = np.ones(sum(e.size for e, _ in order), bool)
    if candidates is not None:
        allowed &= np.concatenate([candidates[e, q] for e, q in order])
    if exclude is not None:
        allowed &= ~np.concatenate([exclude[e, q] for e, q in order])
    keep = None if allowed.all() else np.flatnonzero(allowed)  # the Gram over these alone
    x, residual = np.zeros(allowed.size), 1.0  # no point at all: nothing integrated
    if keep is None:
        x, residual = greedy_nnls(*fit_system(fom, reductor.full_basis(), forces), rtol,
                                  max_points)
    elif keep.size:
        x[keep], residual = greedy_nnls(*fit_system(fom, reductor.full_basis(), forces, keep),
                                        rtol, max_points)
    return _weights(reductor, x, residual, rtol)


def _weights(reductor, x: np.ndarray, residual: float, rtol: float) -> tuple[np.ndarray, dict]:
    """The cubature weights (n_elements, 4) of the NNLS solution ``x`` (over every point, in
    :func:`all_points` order) and their ``info``."""
    weights = np.zeros_like(reductor.wdet)
    k = 0
    for e, q in point_order(reductor.fom):
        weights[e, q] = x[k:k + e.size] * reductor.wdet[e, q]
        k += e.size
    info = {"points": int(np.count_nonzero(weights)), "residual": residual, "rtol": rtol,
            "elements": int(np.count_nonzero(weights.any(axis=1)))}
    return weights, info


def training_forces(fom, snapshots, stride: int, cache: dict | None = None) -> list:
    """:func:`point_forces` of every history (with progress), reusing ``cache`` (keyed by
    the history's name and length) where given."""
    out = []
    with Progress(len(snapshots), "cubature training states") as bar:
        for s in snapshots:
            key = (s.name, s.u.shape[0], stride)
            if cache is None or key not in cache:
                f = point_forces(fom, s, stride)
                if cache is not None:
                    cache[key] = f
            else:
                f = cache[key]
            out.append(f)
            bar.advance(s.name)
    return out
