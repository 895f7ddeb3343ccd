"""The Galerkin reductor of the muscle model and the reduced model it builds.

Roles as in pyMOR: :func:`rom.reduction.pod.pod` computes a basis, :class:`GalerkinReductor` takes
the full-order model (``fom``, a :class:`fullfe.muscle.model.MuscleModel`), a basis and a cubature
and builds the reduced model (``reduce()``), maps reduced coordinates back (``reconstruct(q)``);
the :class:`ReducedModel` answers ``solve(mu)`` with the outputs of the full model (force and
RoI quantities).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from fullfe.fem.assembly import centre_gradients, element_dofs, quad_geometry
from fullfe.materials.laws import Muscle
from fullfe.muscle.model import MuscleModel
from fullfe.muscle.outputs import build_sampler
from rom.reduced.model import ReducedModel
from rom.reduced.newton import NewtonControl
from rom.reduced.operator import CubatureOperator, Points, force_rows, point_operators
from rom.reduction.settings import RomSettings


def with_rate_lag(material, lag: float):
    """The material with the fibre-rate lag ``lag`` (s); materials without one unchanged."""
    if not isinstance(material, Muscle):
        return material
    return eqx.tree_at(lambda m: m.rate_lag, material, lag)


class GalerkinReductor:
    """Galerkin projection of ``fom`` onto ``basis`` (n_free, r), with a Gauss-point cubature.

    ``weights``: the cubature weight (area, cm²) of every Gauss point, (n_elements, 4), e.g.
    from :func:`rom.reduction.cubature.cubature_weights`; ``None``: every point with its exact
    weight (plain Galerkin). The reduced model evaluates the points with a positive weight in
    Newton, plus, for the outputs, every point of the bottom-support elements (the reaction force)
    and the RoI points (pressure, strains), whose internal states it tracks. ``indicator``:
    ``(extra_modes, weights)``, the enrichment of the basis and the independent second
    cubature of the error indicator (:mod:`rom.estimate.indicator`), or None.
    """

    def __init__(self, fom: MuscleModel, basis: np.ndarray, weights: np.ndarray | None = None,
                 indicator: tuple[np.ndarray, np.ndarray] | None = None, lifted: bool = False):
        self.fom, self.problem = fom, fom.problem
        self.lifted = bool(lifted)  # its points carry the lifting of the grip (length histories)
        self.free = ~self.problem.constrained()
        basis = np.asarray(basis, dtype=float)
        if basis.ndim != 2 or basis.shape[0] != self.free.sum():
            raise ValueError(f"basis must be (n_free={self.free.sum()}, r), got {basis.shape}")
        self.dNdX, self.wdet = quad_geometry(self.problem.mesh)
        self.dN_centre = centre_gradients(self.problem.mesh)
        weights = self.wdet.copy() if weights is None else np.asarray(weights, dtype=float)
        if weights.shape != self.wdet.shape or np.any(weights < 0) or not np.all(
                np.isfinite(weights)):
            raise ValueError(f"weights must be (n_elements, 4) = {self.wdet.shape} cubature "
                             f"weights, finite and >= 0")
        self.basis, self.weights = basis, weights
        self.indicator = indicator  # (extra modes (n_free, m), their cubature weights)
        self.error_model = None  # rom.estimate.calibration.ErrorModel, once calibrated
        self.envelope: dict = {}  # the training histories' largest level and rate
        self.groups = self.problem.groups()
        self.belly = next(i for i, g in enumerate(self.groups) if "belly" in g.name)
        self.sampler = build_sampler(self.problem.mesh, fom.geometry,
                                     self.groups[self.belly].elements, fom.sites)

    @property
    def n_points(self) -> int:
        """Gauss points with a positive weight (those Newton evaluates)."""
        return int(np.count_nonzero(self.weights))

    def lifting(self) -> np.ndarray:
        """The lifting's shape (ndof,): the grip's u_y = 1, every other dof 0."""
        e = np.zeros(self.free.size)
        e[2 * self.problem.boundary_nodes("top") + 1] = 1.0
        return e

    def reconstruct(self, q: np.ndarray, dL=None) -> np.ndarray:
        """Nodal displacements (..., n_nodes, 2) of reduced coordinates ``q`` (..., r), the
        grip moved by ``dL`` (..., the lifting: u = Φq + ΔL·grip; None: isometric)."""
        q = np.asarray(q)
        u = np.zeros(q.shape[:-1] + (self.free.size,))
        u[..., self.free] = q @ self.basis.T
        if dL is not None:
            u += np.asarray(dL, dtype=float)[..., None] * self.lifting()
        return u.reshape(q.shape[:-1] + (-1, 2))

    def project(self, u: np.ndarray) -> np.ndarray:
        """Least-squares (Euclidean) reduced coordinates of displacements (..., n_nodes, 2)."""
        u = np.asarray(u).reshape(np.shape(u)[:-2] + (-1,))
        return np.linalg.lstsq(self.basis, u[..., self.free].T, rcond=None)[0].T

    def full_basis(self, basis: np.ndarray | None = None) -> np.ndarray:
        """The basis (or ``basis``) on all dofs (ndof, r), zero rows at the supports."""
        basis = self.basis if basis is None else basis
        phi = np.zeros((self.free.size, basis.shape[1]))
        phi[self.free] = basis
        return phi

    def points(self, elements: np.ndarray, local: np.ndarray, weight: np.ndarray,
               basis: np.ndarray | None = None) -> Points:
        """The :class:`Points` of Gauss point ``local[i]`` of element ``elements[i]``: their
        reduced operators :math:`G = D\\Phi_e` (:func:`rom.reduced.operator.point_operators`)."""
        dofs = element_dofs(self.problem.mesh)[elements]
        phi = self.full_basis(basis)[dofs]
        G = point_operators(phi, self.dNdX[elements, local], self.dN_centre[elements])
        lift = None
        if self.lifted:  # the grip's u_y = 1: f's rows it moves (the lifting of Delta L)
            lift = jnp.asarray(force_rows(self.lifting()[dofs], self.dNdX[elements, local],
                                          self.dN_centre[elements]))
        return Points(jnp.asarray(G), jnp.asarray(weight, dtype=float), lift)

    def roi_points(self) -> tuple[np.ndarray, np.ndarray]:
        """(belly-local element, local point) of every RoI Gauss point, each once."""
        pairs = np.unique(np.concatenate([np.stack([e, q], axis=1) for e, q, _ in
                                          self.sampler.roi_index.values()]), axis=0)
        return pairs[:, 0], pairs[:, 1]

    def _force_points(self, g: int, basis: np.ndarray | None = None
                      ) -> tuple[Points, np.ndarray]:
        """Every point of group ``g``'s bottom-support elements (exact weights) and, per
        point, its force row :math:`h = D m` of the mask :math:`m` (1 at the element dofs
        that are the support's y dofs); on ``basis`` (None: the reductor's)."""
        elems = self.groups[g].elements
        mask = np.isin(element_dofs(self.problem.mesh)[elems], self.fom.force_dofs())
        on = elems[mask.any(axis=1)]
        e, q = np.repeat(on, 4), np.tile(np.arange(4), on.size)
        m = np.isin(element_dofs(self.problem.mesh)[e], self.fom.force_dofs()).astype(float)
        h = force_rows(m, self.dNdX[e, q], self.dN_centre[e])
        return self.points(e, q, self.wdet[e, q], basis), jnp.asarray(h)

    def _selected(self, grp, weights, bucket: int | None, at_least: int = 0):
        """The group's points of positive weight: (elements, local points, weights), padded
        with weight-0 copies to a multiple of ``bucket`` when given, and to ``at_least``."""
        e, q = np.nonzero(weights[grp.elements] > 0)
        el, w = grp.elements[e], weights[grp.elements[e], q]
        pad = max((-e.size) % bucket, at_least - e.size) if bucket else 0
        if pad:  # copies of the first point (of the group's first, in an empty set)
            e0, q0 = (el[:1], q[:1]) if e.size else (grp.elements[:1], np.zeros(1, int))
            el = np.concatenate([el, np.repeat(e0, pad)])
            q = np.concatenate([q, np.repeat(q0, pad)])
            w = np.concatenate([w, np.zeros(pad)])
        return el, q, w

    def operator(self, rate_lag: float, bucket: int | None = None,
                 at_least: tuple | None = None, modes: int | None = None) -> CubatureOperator:
        """The :class:`~rom.reduced.operator.CubatureOperator` (materials with the rate lag).
        ``bucket``: pad every point set to a multiple of it with points of weight 0, so that
        models of similar size (a greedy's iterations, cross-validation folds) share one
        compilation, and to at least the sizes ``at_least`` (:func:`point_sizes` of an
        earlier model: one that fits in them shares its compilation); ``modes``: pad the
        basis with zero modes to this many (the operator's ``idle``, present wherever
        ``modes`` is given, so that padded and unpadded models of that size share the
        compilation too); a query's model is not padded."""
        least = at_least or ((0,) * len(self.groups), (0,) * len(self.groups))
        r = self.basis.shape[1]
        pad = max(0, (modes or r) - r)
        basis = np.pad(self.basis, ((0, 0), (0, pad))) if pad else self.basis
        newton, force, masks = [], [], []
        for g, grp in enumerate(self.groups):
            newton.append(self.points(*self._selected(grp, self.weights, bucket,
                                                      least[0][g]), basis))
            pts, mask = self._force_points(g, basis)
            force.append(pts)
            masks.append(mask)
        re, rq = self.roi_points()
        belly = self.groups[self.belly].elements
        roi = self.points(belly[re], rq, self.wdet[belly[re], rq], basis)
        materials = tuple(with_rate_lag(g.material, rate_lag) for g in self.groups)
        idle = None if modes is None else jnp.asarray(np.arange(r + pad) >= r, dtype=float)
        return CubatureOperator(materials, tuple(newton), tuple(force), tuple(masks), roi,
                                float(self.problem.thickness), self.belly,
                                self._indicator_points(bucket, least[1], basis), idle)

    def _indicator_points(self, bucket: int | None, at_least, basis: np.ndarray) -> tuple:
        """Per group the indicator cubature's points, on ``basis`` enriched by the
        indicator's modes (``()`` without an indicator)."""
        if self.indicator is None:
            return ()
        extra, w = self.indicator
        enriched = np.concatenate([basis, extra], axis=1)
        return tuple(self.points(*self._selected(grp, w, bucket, n), enriched)
                     for grp, n in zip(self.groups, at_least, strict=True))

    def reduce(self, control: NewtonControl | None = None, rate_lag: float | None = None,
               bucket: int | None = None, at_least: tuple | None = None,
               modes: int | None = None) -> ReducedModel:
        """The reduced model. ``control`` and ``rate_lag`` (the lag of the fibre stretch
        rate, s) default to the configuration's ``[rom]`` settings (:class:`RomSettings`);
        ``bucket``, ``at_least``, ``modes``: see :meth:`operator`."""
        settings = RomSettings.from_config(self.fom.cfg)
        control = control or NewtonControl(xtol=settings.xtol, predictor=settings.predictor,
                                           chord=settings.tangent in ("chord", "secant"),
                                           secant=settings.tangent == "secant")
        lag = float(settings.rate_lag if rate_lag is None else rate_lag)
        if not (np.isfinite(lag) and lag >= 0):
            raise ValueError(f"rate_lag must be a finite number >= 0 (s), got {lag}")
        return ReducedModel(self.operator(lag, bucket, at_least, modes), self.fom.times(),
                            self.sampler, self.roi_points(),
                            self.fom.geometry.fibre_direction(), control, self)


def null_indicator(like: GalerkinReductor) -> tuple[np.ndarray, np.ndarray]:
    """An error indicator with no points and zero extra modes, shaped as ``like``'s: a model
    that is only scored (a cross-validation fold) and carries it, padded to a screened
    model's sizes (:meth:`GalerkinReductor.operator`'s ``at_least``), has that model's
    shapes and so shares its compiled solve. Its features are zero: it estimates nothing."""
    extra, weights = like.indicator
    return np.zeros_like(extra), np.zeros_like(weights)


def point_sizes(op: CubatureOperator) -> tuple:
    """``(Newton point-set sizes, indicator point-set sizes)`` per group of an operator:
    ``at_least`` for a later model that should share its compilation."""
    return (tuple(p.size for p in op.newton),
            tuple(p.size for p in op.indicator) if op.indicator else (0,) * len(op.newton))
