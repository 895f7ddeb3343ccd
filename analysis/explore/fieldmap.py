"""A map of the belly: element values coloured on the deformed mesh, as a plotly figure dict.

Plotly colours a filled polygon by one colour per trace, so the elements are binned by value
into :data:`LEVELS` colour levels, one trace each (every element of a level is a sub-path of
that trace, separated by a gap); an invisible marker trace carries the colour bar. The
aponeuroses and tendons are drawn grey, the reference outline of the belly dashed, and the
RoIs as labelled markers at their displaced centres.
"""

from __future__ import annotations

import numpy as np
from plotly.colors import sample_colorscale

from analysis.explore.views import BASE_LAYOUT
from fullfe.muscle.model import MuscleModel

LEVELS = 24
COLOURSCALES = {"p": "RdBu_r", "e1": "Viridis"}
LABELS = {"p": "p (N/cm²)", "e1": "ε1 (-)"}


def _paths(xy: np.ndarray, conn: np.ndarray) -> tuple[list, list]:
    """x and y of closed element outlines (nodes ``conn`` (n, 4)) separated by gaps."""
    ring = np.concatenate([conn, conn[:, :1]], axis=1)  # (n, 5)
    pts = xy[:, ring]  # (2, n, 5)
    gap = np.full((2, conn.shape[0], 1), np.nan)
    x, y = np.concatenate([pts, gap], axis=2).reshape(2, -1)
    return ([None if np.isnan(v) else float(v) for v in x],
            [None if np.isnan(v) else float(v) for v in y])


def colour_range(values: np.ndarray, quantity: str) -> tuple[float, float]:
    """The colour range of a field over all times: symmetric about 0 for p (compression
    red, tension blue), min to max for the strain."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return 0.0, 1.0
    if quantity == "p":
        m = float(np.max(np.abs(v))) or 1.0
        return -m, m
    lo, hi = float(v.min()), float(v.max())
    return (lo, hi) if hi > lo else (lo, lo + 1.0)


def _level_traces(xy, conn, values, vrange, scale) -> list[dict]:
    lo, hi = vrange
    frac = np.clip((np.asarray(values) - lo) / (hi - lo), 0.0, 1.0)
    level = np.minimum((frac * LEVELS).astype(int), LEVELS - 1)
    colours = sample_colorscale(scale, list((np.arange(LEVELS) + 0.5) / LEVELS))
    traces = []
    for k in np.unique(level[np.isfinite(values)]):
        x, y = _paths(xy, conn[level == k])
        traces.append({"type": "scatter", "mode": "lines", "x": x, "y": y, "fill": "toself",
                       "fillcolor": colours[k], "line": {"color": colours[k], "width": 0.5},
                       "hoverinfo": "skip", "showlegend": False})
    return traces


def belly_map(fom: MuscleModel, u: np.ndarray, values: np.ndarray, quantity: str,
              time: float, vrange: tuple[float, float], magnify: float = 1.0) -> dict:
    """The figure of ``values`` (n_elements,) on the mesh displaced by ``magnify * u``
    (n_nodes, 2) at ``time``; colours over ``vrange``."""
    mesh, groups = fom.mesh, fom.problem.groups()
    xy = mesh.p + magnify * np.asarray(u, dtype=float).T
    belly = next(g.elements for g in groups if g.name == "belly")
    other = np.setdiff1d(np.arange(mesh.t.shape[1]), belly)
    scale = COLOURSCALES[quantity]
    data = _level_traces(xy, mesh.t[:, belly].T, np.asarray(values)[belly], vrange, scale)
    gx, gy = _paths(xy, mesh.t[:, other].T)
    data.append({"type": "scatter", "mode": "lines", "x": gx, "y": gy, "fill": "toself",
                 "fillcolor": "#d9d9d9", "line": {"color": "#bdbdbd", "width": 0.5},
                 "hoverinfo": "skip", "name": "aponeuroses, tendons"})
    data.append(_outline(fom))
    data.append(_rois(fom, xy))
    data.append({"type": "scatter", "mode": "markers", "x": [None], "y": [None],
                 "hoverinfo": "skip", "showlegend": False,
                 "marker": {"colorscale": scale, "cmin": vrange[0], "cmax": vrange[1],
                            "color": [vrange[0]], "showscale": True,
                            "colorbar": {"title": {"text": LABELS[quantity]}}}})
    title = f"{LABELS[quantity]}, t = {time:.2f} s, deformed"
    layout = {**BASE_LAYOUT, "title": {"text": title + (f" (×{magnify:g})" if magnify != 1
                                                           else ""), "x": 0.02},
              "xaxis": {"visible": False}, "yaxis": {"visible": False, "scaleanchor": "x"},
              "height": 600, "legend": {"orientation": "h", "y": -0.02}}
    return {"data": data, "layout": layout}


def _outline(fom: MuscleModel) -> dict:
    """The belly's reference outline (a parallelogram), dashed."""
    g = fom.geometry
    s, u = np.array([0, 0, 1, 1, 0]), np.array([0, 1, 1, 0, 0])
    x, y = g.belly_point(s, u)
    return {"type": "scatter", "mode": "lines", "x": x.tolist(), "y": y.tolist(),
            "line": {"color": "#444", "dash": "dash", "width": 1}, "name": "reference belly",
            "hoverinfo": "skip"}


def _rois(fom: MuscleModel, xy: np.ndarray) -> dict:
    """RoI centres displaced with their nearest node."""
    ref = fom.mesh.p
    pts = []
    for s, u in fom.sites.rois.values():
        X = fom.geometry.belly_point(s, u)
        n = int(np.argmin(np.sum((ref - X[:, None]) ** 2, axis=0)))
        pts.append(X + xy[:, n] - ref[:, n])
    pts = np.array(pts).T
    return {"type": "scatter", "mode": "markers+text", "x": pts[0].tolist(),
            "y": pts[1].tolist(), "text": list(fom.sites.rois), "textposition": "top center",
            "marker": {"color": "black", "size": 7, "symbol": "x"}, "name": "RoIs"}
