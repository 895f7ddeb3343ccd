r"""Geometry and structured mesh of the generic unipennate muscle-tendon complex (fullfe/MODEL.md).

With :math:`W = L_f\sin\theta` and :math:`h = L_f\cos\theta`, a point of the belly is

.. math:: X(s, u) = (0,\ s L_a) + u\,(W,\ h),\qquad s, u \in [0, 1],

``s`` along the aponeurosis (bottom to top), ``u`` along the fibre (deep to superficial).
The belly elements are the parallelograms of a uniform (s, u) grid, so their edges follow the
fibres; the deep strip (x in [-t, 0], y in [-L_t, L_a]) and the superficial strip
(x in [W, W + t], y in [h, h + L_a + L_t]) are rectangles sharing the belly's nodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from skfem import MeshQuad

from fullfe.base.config import require


@dataclass(frozen=True)
class Geometry:
    """Dimensions (cm) and mesh density of the muscle-tendon complex."""

    theta_deg: float
    fibre_length: float
    aponeurosis_length: float
    strip_width: float
    tendon_length: float
    n_fibre: int
    n_along: int
    n_strip: int

    @property
    def W(self) -> float:
        return self.fibre_length * math.sin(math.radians(self.theta_deg))

    @property
    def h(self) -> float:
        return self.fibre_length * math.cos(math.radians(self.theta_deg))

    @property
    def n_tendon(self) -> int:
        """Elements along a free tendon: about the size of the elements along the belly."""
        return max(1, round(self.tendon_length * self.n_along / self.aponeurosis_length))

    def belly_point(self, s, u) -> np.ndarray:
        """Reference coordinates (2, ...) of belly coordinates (s, u)."""
        s, u = np.asarray(s, dtype=float), np.asarray(u, dtype=float)
        return np.stack([u * self.W, s * self.aponeurosis_length + u * self.h])

    def fibre_direction(self) -> np.ndarray:
        th = math.radians(self.theta_deg)
        return np.array([math.sin(th), math.cos(th), 0.0])


def _int(table, key, where, lo=1):
    v = require(table, key, where)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ValueError(f"'{where}.{key}' must be an integer >= {lo}, got {v!r}")
    return v


def geometry_from_config(cfg: dict[str, Any]) -> Geometry:
    """The :class:`Geometry` of ``cfg['geometry']`` and ``cfg['mesh']``, checked."""
    g, m = require(cfg, "geometry", "config"), require(cfg, "mesh", "config")
    dims = {}
    for key in ("fibre_length", "aponeurosis_length", "strip_width", "tendon_length"):
        v = require(g, key, "geometry")
        if isinstance(v, bool) or not isinstance(v, int | float) or not (0 < v < math.inf):
            raise ValueError(f"'geometry.{key}' must be a length > 0 cm, got {v!r}")
        dims[key] = float(v)
    theta = require(g, "pennation_deg", "geometry")
    if isinstance(theta, bool) or not isinstance(theta, int | float) or not 0 < theta < 90:
        raise ValueError(f"'geometry.pennation_deg' must be in (0, 90) degrees, got {theta!r}")
    return Geometry(float(theta), n_fibre=_int(m, "n_fibre", "mesh"),
                    n_along=_int(m, "n_along", "mesh"), n_strip=_int(m, "n_strip", "mesh"),
                    **dims)


def _grid(x: np.ndarray, y: np.ndarray):
    """Nodes (n, 2) and ccw quads (m, 4) of a tensor grid; x varies fastest."""
    X, Y = np.meshgrid(x, y)
    nodes = np.stack([X.ravel(), Y.ravel()], axis=1)
    nx = x.size
    j, i = np.meshgrid(np.arange(x.size - 1), np.arange(y.size - 1))
    a = (i * nx + j).ravel()
    return nodes, np.stack([a, a + 1, a + nx + 1, a + nx], axis=1)


def build_mesh(geo: Geometry) -> MeshQuad:
    """The structured quad mesh with subdomains ``belly``, ``aponeurosis``, ``tendon`` and
    boundaries ``bottom`` (y = -L_t, deep strip) and ``top`` (superficial strip's far end).

    Belly elements come first, in (s, u) order: element ``i * n_fibre + j`` spans
    s in [i, i+1]/n_along and u in [j, j+1]/n_fibre.
    """
    La, Lt, t = geo.aponeurosis_length, geo.tendon_length, geo.strip_width
    s = np.linspace(0.0, 1.0, geo.n_along + 1)
    u = np.linspace(0.0, 1.0, geo.n_fibre + 1)
    uu, ss = np.meshgrid(u, s)
    belly_nodes = geo.belly_point(ss.ravel(), uu.ravel()).T
    _, belly_t = _grid(u, s)
    y_deep = np.concatenate([np.linspace(-Lt, 0.0, geo.n_tendon + 1)[:-1], s * La])
    deep_nodes, deep_t = _grid(np.linspace(-t, 0.0, geo.n_strip + 1), y_deep)
    y_sup = np.concatenate([geo.h + s * La, geo.h + La + np.linspace(0, Lt, geo.n_tendon + 1)[1:]])
    sup_nodes, sup_t = _grid(np.linspace(geo.W, geo.W + t, geo.n_strip + 1), y_sup)
    blocks = [(belly_nodes, belly_t), (deep_nodes, deep_t), (sup_nodes, sup_t)]
    p, t_all, offset = [], [], 0
    for nodes, quads in blocks:
        p.append(nodes)
        t_all.append(quads + offset)
        offset += nodes.shape[0]
    p, t_all = np.concatenate(p), np.concatenate(t_all)
    p, t_all = _merge_nodes(p, t_all, tol=1e-9 * (La + Lt))
    mesh = MeshQuad(p.T, t_all.T)
    return _label(mesh, geo, belly_t.shape[0])


def _merge_nodes(p, t, tol):
    """Merge coincident nodes of the glued blocks."""
    keys = np.round(p / tol).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return p[first], inverse.ravel()[t]


def _label(mesh: MeshQuad, geo: Geometry, n_belly: int) -> MeshQuad:
    mid = mesh.p[:, mesh.t].mean(axis=1)
    La, h = geo.aponeurosis_length, geo.h
    strip = np.arange(mesh.t.shape[1]) >= n_belly
    deep = strip & (mid[0] < 0)
    along = np.where(deep, (mid[1] > 0) & (mid[1] < La), (mid[1] > h) & (mid[1] < h + La))
    subdomains = {"belly": np.arange(n_belly),
                  "aponeurosis": np.flatnonzero(strip & along),
                  "tendon": np.flatnonzero(strip & ~along)}
    tol = 1e-9 * (La + geo.tendon_length)
    top_y = h + La + geo.tendon_length
    mesh = mesh.with_boundaries({
        "bottom": lambda x: np.abs(x[1] + geo.tendon_length) < tol,
        "top": lambda x: np.abs(x[1] - top_y) < tol,
    })
    return mesh.with_subdomains({k: v for k, v in subdomains.items()})
