"""Figs. 8-10, 15-16: (a) the pairwise evolutions of force, p, ε1, γ_max, ε_vol at RoIs A-E
and (b) their Spearman r_s (t > 0), for the three activation families at one A0."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from analysis.figures.style import FAMILY_COLOUR, FAMILY_LABEL, LABELS, SYMBOL
from analysis.findings.correlations import PAIRS, SAMPLES, pair_name, result_rows
from analysis.findings.results import Result
from fullfe.muscle.history import ROI_NAMES
from fullfe.muscle.profiles import TABLE4_FAMILIES, table4_name

PAIR_FIGURES: dict[int, float] = {8: 0.1, 9: 0.5, 10: 1.0, 15: 0.3, 16: 0.7}
SHORT = {"linear": "L", "NL5": "NL5", "NL10": "NL10"}


def _evolutions(fig, present: dict[str, Result]) -> None:
    grid = fig.add_gridspec(
        len(PAIRS),
        len(ROI_NAMES),
        left=0.06,
        right=0.99,
        top=0.945,
        bottom=0.235,
        hspace=0.5,
        wspace=0.38,
    )
    for i, (x, y) in enumerate(PAIRS):
        for j, roi in enumerate(ROI_NAMES):
            ax = fig.add_subplot(grid[i, j])
            for fam, res in present.items():
                ax.plot(
                    res.series(x, roi),
                    res.series(y, roi),
                    "-o",
                    ms=1.8,
                    lw=1.0,
                    color=FAMILY_COLOUR[fam],
                    label=FAMILY_LABEL[fam],
                )
            ax.set_xlabel(LABELS[x], fontsize=6.5, labelpad=1)
            ax.set_ylabel(LABELS[y], fontsize=6.5, labelpad=1)
            ax.tick_params(labelsize=6, pad=1)
            ax.xaxis.set_major_locator(MaxNLocator(4))
            ax.yaxis.set_major_locator(MaxNLocator(4))
            ax.ticklabel_format(style="sci", scilimits=(-2, 3), useMathText=True)
            ax.xaxis.get_offset_text().set_fontsize(6)
            ax.yaxis.get_offset_text().set_fontsize(6)
            ax.grid(alpha=0.25)
            if i == 0:
                ax.set_title(f"RoI {roi}", fontsize=11, weight="bold")
    if present:
        handles = fig.axes[0].get_legend_handles_labels()[0]
        fig.legend(
            handles=handles, loc="upper right", bbox_to_anchor=(0.99, 0.975), ncol=3, fontsize=9
        )
    fig.text(
        0.01,
        0.965,
        "(a) pairwise evolution over time (t = 0 to 1 s), one pair per row",
        fontsize=11,
    )


def rs_matrix(present: dict[str, Result]) -> tuple[np.ndarray, list[str]]:
    """r_s (NaN where undefined) for rows = pairs, columns = (RoI, family); column labels."""
    cols = [(roi, fam) for roi in ROI_NAMES for fam in present]
    table = {}
    for fam, res in present.items():
        for row in result_rows(res):
            table[(row.roi, fam, row.pair)] = row.r_s
    mat = np.full((len(PAIRS), len(cols)), np.nan)
    for i, (x, y) in enumerate(PAIRS):
        for j, (roi, fam) in enumerate(cols):
            r = table.get((roi, fam, pair_name(x, y)))
            mat[i, j] = np.nan if r is None else r
    return mat, [f"{roi}\n{SHORT[fam]}" for roi, fam in cols]


def _heatmap(fig, present: dict[str, Result]) -> None:
    ax = fig.add_axes((0.085, 0.025, 0.815, 0.17))
    cax = fig.add_axes((0.92, 0.025, 0.012, 0.17), label="<colorbar>")
    mat, labels = rs_matrix(present)
    im = ax.imshow(np.ma.masked_invalid(mat), cmap="RdBu_r", vmin=-1, vmax=1, aspect="auto")
    ax.set_facecolor("0.85")
    for (i, j), v in np.ndenumerate(mat):
        text = "undef." if np.isnan(v) else f"{v:.2f}"
        ax.text(
            j,
            i,
            text,
            ha="center",
            va="center",
            fontsize=7,
            color="w" if np.isfinite(v) and abs(v) > 0.7 else "k",
        )
    ax.set_xticks(range(len(labels)), labels, fontsize=8)
    ax.set_yticks(range(len(PAIRS)), [f"{SYMBOL[x]} ~ {SYMBOL[y]}" for x, y in PAIRS], fontsize=8)
    n_fam = max(len(present), 1)
    for k in range(1, len(ROI_NAMES)):
        ax.axvline(k * n_fam - 0.5, color="k", lw=1.2)
    ax.set_xlabel("RoI and activation family")
    ax.set_ylabel("pair of quantities")
    fig.colorbar(im, cax=cax, label=f"Spearman r_s over samples {SAMPLES}")
    ax.set_title(
        f"(b) Spearman r_s per RoI (samples {SAMPLES}; grey 'undef.': a constant series)",
        fontsize=11,
        loc="left",
    )


def pairs_figure(results: Mapping[str, Result], A0: float, number: int | None = None):
    """Pair evolutions (a) and r_s (b) at RoIs A-E for the three families at level ``A0``.

    Laid out by hand (no constrained layout): 50 panels would make that solver slow."""
    present = {fam: results[n] for fam in TABLE4_FAMILIES
               if (n := table4_name(fam, A0)) in results}
    fig = Figure(figsize=(15, 28))
    _evolutions(fig, present)
    _heatmap(fig, present)
    head = f"Fig. {number}: " if number is not None else ""
    fig.suptitle(
        f"{head}force, pressure and strains at RoIs A-E, A0 = {A0:g}, linear vs "
        "non-linear activation",
        fontsize=14,
        y=0.995,
    )
    return fig
