"""The report's headline figure: r_s(force, q) of every profile at every RoI, in one picture.

The paper's conclusion at a glance: the strains track the force (r_s = +1 everywhere), the
pressure does not always (weaker at A, B, C for the k = 10 profiles and as A0 -> 1).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from analysis.figures.style import SYMBOL, new_figure
from analysis.findings.correlations import SAMPLES, result_rows
from analysis.findings.results import Result
from fullfe.muscle.history import ROI_NAMES

SUMMARY_QUANTITIES = ("p", "e1", "gmax", "evol")


def force_rs_matrix(results: Mapping[str, Result]) -> tuple[np.ndarray, list[str], list[str]]:
    """r_s(force, q) (NaN where undefined): rows the profiles, columns (q, RoI); labels."""
    names = list(results)
    cols = [(q, roi) for q in SUMMARY_QUANTITIES for roi in ROI_NAMES]
    mat = np.full((len(names), len(cols)), np.nan)
    for i, name in enumerate(names):
        rs = {(row.roi, row.pair): row.r_s for row in result_rows(results[name])}
        for j, (q, roi) in enumerate(cols):
            r = rs.get((roi, f"force~{q}"))
            mat[i, j] = np.nan if r is None else r
    return mat, names, [f"{SYMBOL[q]}\n{roi}" for q, roi in cols]


def summary_figure(results: Mapping[str, Result]):
    """Heat map of r_s(force, p | ε1 | γmax | εvol) per profile and RoI."""
    mat, rows, cols = force_rs_matrix(results)
    fig = new_figure(12, 0.42 * len(rows) + 2.2)
    ax = fig.subplots()
    im = ax.imshow(np.ma.masked_invalid(mat), cmap="RdBu_r", vmin=-1, vmax=1, aspect="auto")
    ax.set_facecolor("0.85")
    for (i, j), v in np.ndenumerate(mat):
        ax.text(j, i, "undef." if np.isnan(v) else f"{v:.2f}", ha="center", va="center",
                fontsize=7, color="w" if np.isfinite(v) and abs(v) > 0.7 else "k")
    ax.set_xticks(range(len(cols)), cols, fontsize=8)
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    for k in range(1, len(SUMMARY_QUANTITIES)):
        ax.axvline(k * len(ROI_NAMES) - 0.5, color="k", lw=1.2)
    fig.colorbar(im, ax=ax, label=f"Spearman r_s(force, ·), samples {SAMPLES}")
    ax.set_title("Fig. 0: how well each measurable quantity tracks the force, per profile and "
                 "RoI (r_s = +1: same ranks over time)", fontsize=10, loc="left")
    return fig
