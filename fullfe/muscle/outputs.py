r"""What the muscle model reports: force, and pressure and strains at RoIs, along lines and
per element (``fullfe/MODEL.md``, "Outputs").

Every quantity comes from the element's modified (mean-dilatation) deformation gradient
:math:`\bar F` and the Gauss-point stresses, because a Q1/P0 element controls only its mean
dilatation: the pointwise :math:`J` of a Q1 field in a nearly incompressible body is noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from skfem import CellBasis, ElementQuad1

from fullfe.base.config import require
from fullfe.muscle.geometry import Geometry
from fullfe.muscle.history import LINE_NAMES, ROI_NAMES


@dataclass(frozen=True)
class Sites:
    """Where the outputs are sampled: RoI centres and lines in belly coordinates (s, u), and
    the RoI radius (cm). From the configuration's ``[roi]`` and ``[lines]`` tables."""

    rois: dict[str, tuple[float, float]]
    radius: float
    lines: dict[str, tuple[tuple[float, float], tuple[float, float]]]


def _unit_pair(v, where: str) -> tuple[float, float]:
    ok = (isinstance(v, list | tuple) and len(v) == 2 and all(
        isinstance(x, int | float) and not isinstance(x, bool) and 0 <= x <= 1 for x in v))
    if not ok:
        raise ValueError(f"'{where}' must be two belly coordinates [s, u] in [0, 1], got {v!r}")
    return float(v[0]), float(v[1])


def sites_from_config(cfg: dict[str, Any]) -> Sites:
    """The :class:`Sites` of ``cfg``, every value checked (errors name the key)."""
    roi, lines = require(cfg, "roi", "config"), require(cfg, "lines", "config")
    radius = require(roi, "radius", "roi")
    if isinstance(radius, bool) or not isinstance(radius, int | float) or not radius > 0:
        raise ValueError(f"'roi.radius' must be a length > 0 cm, got {radius!r}")
    for table, names, where in ((roi, ROI_NAMES, "roi"), (lines, LINE_NAMES, "lines")):
        extra = sorted(set(table) - set(names) - ({"radius"} if where == "roi" else set()))
        if extra:
            raise ValueError(f"unknown key(s) {extra} in [{where}]; allowed: {', '.join(names)}")
    centres = {r: _unit_pair(require(roi, r, "roi"), f"roi.{r}") for r in ROI_NAMES}
    ends = {}
    for ln in LINE_NAMES:
        v = require(lines, ln, "lines")
        if not (isinstance(v, list | tuple) and len(v) == 2):
            raise ValueError(f"'lines.{ln}' must be two ends [[s, u], [s, u]], got {v!r}")
        ends[ln] = (_unit_pair(v[0], f"lines.{ln}[0]"), _unit_pair(v[1], f"lines.{ln}[1]"))
    return Sites(centres, float(radius), ends)


def point_quantities(Fb, S, S_vol, N, xp=np) -> dict[str, np.ndarray]:
    r"""Outputs at Gauss points from in-plane :math:`\bar F` (..., 2, 2), Voigt PK2 ``S`` and
    ``S_vol`` (..., 6) and the in-plane fibre direction ``N`` (2,).

    :math:`p = -\mathrm{tr}\,\sigma_{vol}/3`, :math:`p_{hyd} = -\mathrm{tr}\,\sigma/3` (3-D,
    :math:`\sigma_{33} = S_{33}/J` included), nominal strains (Eqs. 19-20) and fibre stretch.
    ``xp``: the array namespace (``jax.numpy`` for the reduced model's differentiable outputs,
    :mod:`rom.reduced.differentiable`).
    """
    Fb, S, S_vol = xp.asarray(Fb), xp.asarray(S), xp.asarray(S_vol)
    J = Fb[..., 0, 0] * Fb[..., 1, 1] - Fb[..., 0, 1] * Fb[..., 1, 0]
    out = {"p": -_trace_cauchy(Fb, S_vol, J, xp) / 3.0,
           "p_hyd": -_trace_cauchy(Fb, S, J, xp) / 3.0}
    out.update(_strains(Fb, xp))
    n0, n1 = N[0], N[1]
    out["stretch"] = xp.sqrt((Fb[..., 0, 0] * n0 + Fb[..., 0, 1] * n1) ** 2
                             + (Fb[..., 1, 0] * n0 + Fb[..., 1, 1] * n1) ** 2)
    return out


def _trace_cauchy(Fb, S, J, xp=np):
    r""":math:`\mathrm{tr}(F S F^T)/J` in 3-D (plane strain: :math:`\sigma_{33} = S_{33}/J`),
    the in-plane trace written out (no stack of 2x2 products)."""
    F00, F01, F10, F11 = Fb[..., 0, 0], Fb[..., 0, 1], Fb[..., 1, 0], Fb[..., 1, 1]
    plane = (S[..., 0] * (F00 * F00 + F10 * F10) + S[..., 1] * (F01 * F01 + F11 * F11)
             + 2.0 * S[..., 3] * (F00 * F01 + F10 * F11))
    return (plane + S[..., 2]) / J


ROOT_FLOOR = 1e-30
"""Added under the square root of the principal-stretch split when differentiating (``xp`` not
numpy): at an isotropic state (the rest state) the root's derivative is otherwise infinite
times zero. It moves a strain by at most 1e-15."""


def _strains(Fb, xp=np) -> dict[str, np.ndarray]:
    """Nominal strains of plane-strain F (out-of-plane stretch 1), closed form."""
    F00, F01, F10, F11 = Fb[..., 0, 0], Fb[..., 0, 1], Fb[..., 1, 0], Fb[..., 1, 1]
    b00, b11, b01 = F00 * F00 + F01 * F01, F10 * F10 + F11 * F11, F00 * F10 + F01 * F11  # F F^T
    mean = 0.5 * (b00 + b11)
    floor = 0.0 if xp is np else ROOT_FLOOR
    rad = xp.sqrt(0.25 * (b00 - b11) ** 2 + b01 ** 2 + floor)
    hi, lo = xp.sqrt(mean + rad) - 1.0, xp.sqrt(xp.maximum(mean - rad, 0.0)) - 1.0
    e1, e3 = xp.maximum(hi, 0.0), xp.minimum(lo, 0.0)
    return {"e1": e1, "e3": e3, "gmax": 0.5 * (e1 - e3), "evol": hi + lo}


def element_means(qp: dict[str, np.ndarray], wdet: np.ndarray, xp=np) -> dict[str, np.ndarray]:
    """Quadrature-weighted element means of Gauss-point fields (..., n_elem, q) -> (...,
    n_elem), ``wdet`` (n_elem, q); ``xp``: the array namespace, as :func:`point_quantities`'s."""
    w = wdet / wdet.sum(axis=1, keepdims=True)
    return {k: xp.sum(v * w, axis=-1) for k, v in qp.items()}


@dataclass
class Sampler:
    """Precomputed RoI weights and line interpolation on the structured belly grid."""

    geometry: Geometry
    roi_index: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]  # elem, qp, weight
    line_st: dict[str, np.ndarray]  # (n_points, 2) belly (s, u)
    line_distance: dict[str, np.ndarray]
    wdet: np.ndarray  # (n_belly, q)

    def rois(self, qp: dict[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
        """Quadrature-weighted means within the RoI radius of belly Gauss-point fields
        (..., n_belly, q): RoI -> quantity -> (...) (floats for 2-D fields)."""
        out = {}
        for name, (e, q, w) in self.roi_index.items():
            out[name] = {k: np.sum(np.asarray(v)[..., e, q] * w, axis=-1)
                         for k, v in qp.items()}
        return out

    def lines(self, means: dict[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
        """Values along each line: element means (..., n_belly) averaged to the belly's nodes,
        then interpolated bilinearly in (s, u): line -> quantity -> (..., n_points)."""
        g = self.geometry
        # nodal averages once per quantity, shared by the lines; leading axes (times) pass through
        nodal = {k: _to_nodes(v.reshape(*v.shape[:-1], g.n_along, g.n_fibre))
                 for k, v in means.items()}
        return {name: {k: _bilinear(v, st) for k, v in nodal.items()}
                for name, st in self.line_st.items()}


def _to_nodes(cells: np.ndarray) -> np.ndarray:
    """Average of the (up to four) cells around each node of a structured grid (the last two
    axes; leading axes are kept)."""
    pad = np.pad(cells, [(0, 0)] * (cells.ndim - 2) + [(1, 1), (1, 1)], mode="edge")
    return 0.25 * (pad[..., :-1, :-1] + pad[..., 1:, :-1] + pad[..., :-1, 1:] + pad[..., 1:, 1:])


def _bilinear(nodal: np.ndarray, st: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of nodal values (..., ns + 1, nu + 1) at belly points (n, 2)."""
    ns, nu = nodal.shape[-2] - 1, nodal.shape[-1] - 1
    x, y = st[:, 0] * ns, st[:, 1] * nu
    i, j = np.clip(np.floor(x).astype(int), 0, ns - 1), np.clip(np.floor(y).astype(int), 0, nu - 1)
    fx, fy = x - i, y - j
    return ((1 - fx) * (1 - fy) * nodal[..., i, j] + fx * (1 - fy) * nodal[..., i + 1, j]
            + (1 - fx) * fy * nodal[..., i, j + 1] + fx * fy * nodal[..., i + 1, j + 1])


def build_sampler(mesh, geometry: Geometry, belly: np.ndarray, sites: Sites,
                  n_points: int = 51) -> Sampler:
    """RoI Gauss points (within ``sites.radius``, or the nearest one if none is) and the
    lines with ``n_points`` points each, distances from their x = 0 end."""
    basis = CellBasis(mesh, ElementQuad1(), intorder=2, elements=belly)
    xq = np.asarray(basis.mapping.F(basis.X, tind=belly))  # (2, n_belly, q)
    wdet = np.asarray(basis.dx)
    rois = {}
    for name, (s, u) in sites.rois.items():
        c = geometry.belly_point(s, u)
        d = np.hypot(xq[0] - c[0], xq[1] - c[1])
        e, q = np.nonzero(d <= sites.radius)
        if e.size == 0:
            e, q = np.unravel_index(np.argmin(d), d.shape)
            e, q = np.atleast_1d(e), np.atleast_1d(q)
        w = wdet[e, q]
        rois[name] = (e, q, w / w.sum())
    t = np.linspace(0.0, 1.0, n_points)
    line_st, dist = {}, {}
    for name, (a, b) in sites.lines.items():
        st = np.outer(1 - t, a) + np.outer(t, b)
        xy = geometry.belly_point(st[:, 0], st[:, 1])
        line_st[name] = st
        dist[name] = np.hypot(xy[0] - xy[0, 0], xy[1] - xy[1, 0])
    return Sampler(geometry, rois, line_st, dist, wdet)
