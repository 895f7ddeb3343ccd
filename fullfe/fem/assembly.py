"""Global assembly of Q1/P0 element residuals and tangents on a scikit-fem quad mesh.

The sparsity pattern of the free-dof tangent is built once; each assembly is then one batched
element kernel per material group and one ``np.bincount`` scatter, with no Python loop over
elements. Global dof ``2 * node + component``, as scikit-fem's ``ElementVector(ElementQuad1())``.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from skfem import CellBasis, ElementQuad1, MeshQuad

from fullfe.fem.element import (
    batch_init_state,
    batch_min_jacobian,
    batch_residual,
    batch_residual_tangent,
    batch_state,
)


def _loads(dt, a) -> tuple[np.float64, np.float64]:
    """The step length and activation as NumPy scalars: a Python float is weakly typed in a
    jitted call, a NumPy one is not, and each kind compiles the element kernels anew (the
    equilibrium at the start passes Python floats, the steps NumPy ones)."""
    return np.float64(dt), np.float64(a)


class InvertedElementError(RuntimeError):
    """A Gauss point with det F <= 0 (or a non-finite residual) during assembly."""


def quad_geometry(mesh: MeshQuad):
    """Shape-function gradients ``dNdX`` (n_elem, q, 4, 2) and weights ``wdet`` (n_elem, q)."""
    basis = CellBasis(mesh, ElementQuad1(), intorder=2)
    grads = np.stack([basis.basis[a][0].grad for a in range(4)])  # (4, 2, n_elem, q)
    return np.transpose(grads, (2, 3, 0, 1)), np.asarray(basis.dx)


def centre_gradients(mesh: MeshQuad) -> np.ndarray:
    """Shape-function gradients (n_elem, 4, 2) at each element's centre (where J is the
    element's mean dilatation, :mod:`rom.reduced.pointwise`)."""
    basis = CellBasis(mesh, ElementQuad1(), quadrature=(np.array([[0.5], [0.5]]),
                                                         np.array([1.0])))
    grads = np.stack([basis.basis[a][0].grad[:, :, 0] for a in range(4)])  # (4, 2, n_elem)
    return np.transpose(grads, (2, 0, 1))


def element_dofs(mesh: MeshQuad) -> np.ndarray:
    """(n_elem, 8) global dofs, ordered node-major (x, y of node 0, then node 1, ...)."""
    t = mesh.t.T
    return np.stack([2 * t, 2 * t + 1], axis=-1).reshape(t.shape[0], 8)


@dataclass
class Group:
    """Elements sharing one material."""

    name: str
    material: object
    elements: np.ndarray  # element indices into the mesh


class Assembler:
    """Residual and free-dof tangent of a mesh with one material per element group."""

    def __init__(self, mesh: MeshQuad, groups: list[Group], free: np.ndarray, thickness: float):
        self.mesh, self.groups, self.thickness = mesh, groups, float(thickness)
        self.ndof = 2 * mesh.p.shape[1]
        dNdX, wdet = quad_geometry(mesh)
        order = np.concatenate([g.elements for g in groups])
        if np.sort(order).tolist() != list(range(mesh.t.shape[1])):
            raise ValueError("every element must belong to exactly one material group")
        self.order = order
        self.geo = [(jnp.asarray(dNdX[g.elements]), jnp.asarray(wdet[g.elements])) for g in groups]
        self.wdet = wdet
        self.dofs = element_dofs(mesh)[order]  # (n_elem, 8) in group order
        self.free = np.asarray(free, dtype=bool)
        self._pattern()

    def _pattern(self):
        """CSR patterns of the free-free and free-constrained blocks of the tangent."""
        self.nfree = int(self.free.sum())
        fmap = np.full(self.ndof, -1)
        fmap[self.free] = np.arange(self.nfree)
        cmap = np.full(self.ndof, -1)
        cmap[~self.free] = np.arange(self.ndof - self.nfree)
        rows = np.repeat(fmap[self.dofs][:, :, None], 8, axis=2).ravel()
        self._ff = _csr_pattern(rows, np.repeat(fmap[self.dofs][:, None, :], 8, axis=1).ravel(),
                                (self.nfree, self.nfree))
        self._fd = _csr_pattern(rows, np.repeat(cmap[self.dofs][:, None, :], 8, axis=1).ravel(),
                                (self.nfree, self.ndof - self.nfree))

    def element_u(self, u: np.ndarray, g: int) -> jnp.ndarray:
        """Nodal displacements (n_elem_g, 4, 2) of group ``g``."""
        t = self.mesh.t[:, self.groups[g].elements].T
        return jnp.asarray(u.reshape(-1, 2)[t])

    def init_states(self, u: np.ndarray):
        """Initial internal states of every group at displacement ``u``."""
        return [batch_init_state(grp.material, self.element_u(u, g), *self.geo[g])
                for g, grp in enumerate(self.groups)]

    def residual_tangent(self, u, states, dt, a):
        """Internal force (ndof,) and the tangent's free-free and free-constrained blocks (CSR),
        all times the thickness."""
        return self.scatter(*self.element_blocks(u, states, dt, a))

    def element_blocks(self, u, states, dt, a):
        """Element residuals (n_elem, 8) and tangents (n_elem, 8, 8) in group order, times the
        thickness, as host arrays: the batched element kernels, without the global scatter."""
        res, Ks = [], []
        dt, a = _loads(dt, a)
        for g, grp in enumerate(self.groups):
            r, K, jmin = batch_residual_tangent(grp.material, self.element_u(u, g),
                                                *self.geo[g], states[g], dt, a)
            jmin = float(jnp.min(jmin))
            if not jmin > 0:
                raise InvertedElementError(f"det F = {jmin:.3g} <= 0 in group '{grp.name}'")
            res.append(np.asarray(r))
            Ks.append(np.asarray(K))
        return np.concatenate(res) * self.thickness, np.concatenate(Ks) * self.thickness

    def residual(self, u, states, dt, a):
        """Internal force (ndof,) alone (no tangent: cheaper), times the thickness; the same
        inversion check as :meth:`element_blocks`."""
        res = []
        dt, a = _loads(dt, a)
        for g, grp in enumerate(self.groups):
            u_e = self.element_u(u, g)
            jmin = float(batch_min_jacobian(u_e, self.geo[g][0]))
            if not jmin > 0:
                raise InvertedElementError(f"det F = {jmin:.3g} <= 0 in group '{grp.name}'")
            r = batch_residual(grp.material, u_e, *self.geo[g], states[g], dt, a)
            res.append(np.asarray(r).reshape(-1, 8))
        f = np.bincount(self.dofs.ravel(), np.concatenate(res).ravel() * self.thickness,
                        minlength=self.ndof)
        if not np.all(np.isfinite(f)):
            raise InvertedElementError("non-finite internal force (inverted element?)")
        return f

    def scatter(self, r, K):
        """Global internal force and the CSR blocks ``K_ff``, ``K_fd`` of element blocks."""
        f = np.bincount(self.dofs.ravel(), r.ravel(), minlength=self.ndof)
        if not np.all(np.isfinite(f)):
            raise InvertedElementError("non-finite internal force")
        blocks = K.reshape(-1)
        return f, self._ff.fill(blocks), self._fd.fill(blocks)

    def update_states(self, u, states, dt, a):
        """New states and, per group, (F-bar, S, S_vol) at the Gauss points at converged ``u``."""
        new, fields = [], []
        dt, a = _loads(dt, a)
        for g, grp in enumerate(self.groups):
            s, Fb, S, S_vol = batch_state(grp.material, self.element_u(u, g), *self.geo[g],
                                          states[g], dt, a)
            new.append(s)
            fields.append((Fb, S, S_vol))
        return new, fields


class _csr_pattern:
    """Scatter of element-block entries (rows, cols >= 0 kept) into a fixed CSR pattern."""

    def __init__(self, rows, cols, shape):
        keep = (rows >= 0) & (cols >= 0)
        keys = rows[keep] * shape[1] + cols[keep]
        uniq, self.inv = np.unique(keys, return_inverse=True)
        self.sel = np.flatnonzero(keep)
        self.indices = (uniq % shape[1]).astype(np.int32)
        counts = np.bincount(uniq // shape[1], minlength=shape[0])
        self.indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self.shape = shape

    def fill(self, blocks: np.ndarray) -> sp.csr_matrix:
        data = np.bincount(self.inv, blocks[self.sel], minlength=self.indices.size)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=self.shape)
