"""The Galerkin reductor of the muscle model and the reduced model it builds.

Roles as in pyMOR: :func:`rom.pod.pod` computes a basis, :class:`GalerkinReductor` takes the
full-order model (``fom``, a :class:`fullfe.model.MuscleModel`) and a basis and builds the
reduced model (``reduce()``), maps reduced coordinates back (``reconstruct(q)``); the
:class:`ReducedModel` answers ``solve(mu)`` with the outputs of the full model (force and RoI
quantities).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from fullfe.assembly import element_dofs, quad_geometry
from fullfe.materials.laws import Muscle
from fullfe.model import MuscleModel
from fullfe.outputs import build_sampler

from .galerkin import DEFAULT_CONTROL, GroupOperator, NewtonControl, ReducedOperator
from .model import ReducedModel
from .settings import RomSettings


def with_rate_lag(material, lag: float):
    """The material with the fibre-rate lag ``lag`` (s); materials without one unchanged."""
    if not isinstance(material, Muscle):
        return material
    return eqx.tree_at(lambda m: m.rate_lag, material, lag)


class GalerkinReductor:
    """Galerkin projection of ``fom`` onto ``basis`` (n_free, r), orthonormal or not.

    ``weights``: hyper-reduction weights per mesh element (n_elements,), e.g. from
    :func:`rom.ecsw.ecsw_weights`; ``None``: every element, weight 1 (plain Galerkin). The
    reduced model evaluates the elements with a positive weight plus the support elements
    (reaction force) and the RoI elements (pressure, strains), tracking their internal states.
    """

    def __init__(self, fom: MuscleModel, basis: np.ndarray, weights: np.ndarray | None = None):
        self.fom, self.problem = fom, fom.problem
        self.free = ~self.problem.constrained()
        basis = np.asarray(basis, dtype=float)
        if basis.ndim != 2 or basis.shape[0] != self.free.sum():
            raise ValueError(f"basis must be (n_free={self.free.sum()}, r), got {basis.shape}")
        n_elem = self.problem.mesh.t.shape[1]
        weights = np.ones(n_elem) if weights is None else np.asarray(weights, dtype=float)
        if weights.shape != (n_elem,) or np.any(weights < 0) or not np.all(np.isfinite(weights)):
            raise ValueError(f"weights must be (n_elements={n_elem},), finite and >= 0")
        self.basis, self.weights = basis, weights
        self.groups = self.problem.groups()
        self.belly = next(i for i, g in enumerate(self.groups) if "belly" in g.name)
        self.sampler = build_sampler(self.problem.mesh, fom.geometry,
                                     self.groups[self.belly].elements, fom.sites)

    def reconstruct(self, q: np.ndarray) -> np.ndarray:
        """Nodal displacements (..., n_nodes, 2) of reduced coordinates ``q`` (..., r)."""
        q = np.asarray(q)
        u = np.zeros(q.shape[:-1] + (self.free.size,))
        u[..., self.free] = q @ self.basis.T
        return u.reshape(q.shape[:-1] + (-1, 2))

    def project(self, u: np.ndarray) -> np.ndarray:
        """Least-squares (Euclidean) reduced coordinates of displacements (..., n_nodes, 2)."""
        u = np.asarray(u).reshape(np.shape(u)[:-2] + (-1,))
        return np.linalg.lstsq(self.basis, u[..., self.free].T, rcond=None)[0].T

    def full_basis(self) -> np.ndarray:
        """The basis on all dofs (ndof, r), zero rows at the supports."""
        phi = np.zeros((self.free.size, self.basis.shape[1]))
        phi[self.free] = self.basis
        return phi

    def evaluated(self, g: int) -> tuple[np.ndarray, np.ndarray]:
        """Group-local indices of the elements group ``g`` evaluates (those with a positive
        weight first), and their RoI rows."""
        grp = self.groups[g]
        keep = self.weights[grp.elements] > 0
        keep |= self._force_coefficients(grp.elements).any(axis=1)
        roi = np.zeros(grp.elements.size, dtype=bool)
        if g == self.belly:
            for e, _, _ in self.sampler.roi_index.values():
                roi[e] = True
        local = np.flatnonzero(keep | roi)
        local = local[np.argsort(self.weights[grp.elements[local]] == 0, kind="stable")]
        return local, np.flatnonzero(roi[local])

    def _force_coefficients(self, elements: np.ndarray) -> np.ndarray:
        """1 at the element dofs that are the bottom support's y dofs (the force output)."""
        bottom = self.fom.force_dofs()
        return np.isin(element_dofs(self.problem.mesh)[elements], bottom).astype(float)

    def reduce(self, control: NewtonControl | None = None,
               rate_lag: float | None = None, bucket: int = 8) -> ReducedModel:
        """The reduced model. ``control`` and ``rate_lag`` (the lag of the fibre stretch rate,
        s) default to the configuration's ``[rom]`` settings (:class:`RomSettings`);
        ``bucket``: the evaluated elements are padded (weight 0) to a multiple of it, so that
        models of similar size (e.g. the folds of a cross-validation) share one JIT
        compilation."""
        settings = RomSettings.from_config(self.fom.cfg)
        if control is None:
            control = DEFAULT_CONTROL._replace(xtol=settings.xtol)
        lag = float(settings.rate_lag if rate_lag is None else rate_lag)
        if not (np.isfinite(lag) and lag >= 0):
            raise ValueError(f"rate_lag must be a finite number >= 0 (s), got {lag}")
        dNdX, wdet = quad_geometry(self.problem.mesh)
        phi = self.full_basis()
        dofs = element_dofs(self.problem.mesh)
        groups, rois, n_weighted = [], [], []
        for g, grp in enumerate(self.groups):
            local, roi = self.evaluated(g)
            mask = np.zeros(local.size, dtype=bool)
            mask[roi] = True
            n_w = int(np.count_nonzero(self.weights[grp.elements[local]] > 0))
            # pad each block to a multiple of `bucket` rows of weight 0 (copies of an evaluated
            # element, no force, not a RoI): models of similar size share one compilation
            rows, keep = [], []
            for block in (slice(0, n_w), slice(n_w, None)):
                b = local[block]
                pad = (-b.size) % bucket if b.size else 0
                rows.append(np.concatenate([b, np.full(pad, local[0])]))
                keep.append(np.concatenate([np.ones(b.size, bool), np.zeros(pad, bool)]))
            rows, keep = np.concatenate(rows), np.concatenate(keep)
            roi_mask = np.zeros(rows.size, dtype=bool)
            roi_mask[np.flatnonzero(keep)] = mask
            el = grp.elements[rows]
            n_weighted.append(n_w + ((-n_w) % bucket if n_w else 0))
            groups.append(GroupOperator(
                phi=jnp.asarray(phi[dofs[el]]), dNdX=jnp.asarray(dNdX[el]),
                wdet=jnp.asarray(wdet[el]), weight=jnp.asarray(self.weights[el] * keep),
                force=jnp.asarray(self._force_coefficients(el) * keep[:, None]),
                roi=jnp.asarray(np.flatnonzero(roi_mask))))
            rois.append(rows[roi_mask])
        materials = tuple(with_rate_lag(g.material, lag) for g in self.groups)
        op = ReducedOperator(materials, tuple(groups), float(self.problem.thickness),
                             tuple(n_weighted))
        return ReducedModel(op, self.fom.times(), self.sampler, rois[self.belly], self.belly,
                            self.fom.geometry.fibre_direction(), control, self)
