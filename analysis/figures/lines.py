"""Figs. 4-7 and 11-14: p, ε_vol, ε1, γ_max along the lines L_long, L_short, L1, L2 at
t = 0.1, 0.5, 1.0 (the nearest output time), comparing the three activation families."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from matplotlib.lines import Line2D

from analysis.figures.style import FAMILY_COLOUR, FAMILY_LABEL, LABELS, TIME_STYLE, new_figure
from analysis.findings.results import Result
from fullfe.muscle.profiles import TABLE4_FAMILIES, table4_name

LINE_ORDER = ("L_long", "L_short", "L1", "L2")
LINE_TITLE = {
    "L_long": "long diagonal L_long",
    "L_short": "short diagonal L_short",
    "L1": "fibre line L1 (near the top free surface)",
    "L2": "fibre line L2 (middle of the belly)",
}
TIMES = (0.1, 0.5, 1.0)
MAIN_LEVELS, APPENDIX_LEVELS = (0.1, 0.5, 1.0), (0.3, 0.7)
LINE_FIGURES: dict[int, tuple[str, tuple[float, ...]]] = {
    4: ("p", MAIN_LEVELS),
    5: ("evol", MAIN_LEVELS),
    6: ("e1", MAIN_LEVELS),
    7: ("gmax", MAIN_LEVELS),
    11: ("p", APPENDIX_LEVELS),
    12: ("evol", APPENDIX_LEVELS),
    13: ("e1", APPENDIX_LEVELS),
    14: ("gmax", APPENDIX_LEVELS),
}
QUANTITY_NAME = {
    "p": "pressure p",
    "evol": "volumetric strain ε_vol",
    "e1": "max. principal strain ε₁",
    "gmax": "max. shear strain γ_max",
}


def _panel(
    ax, results: Mapping[str, Result], q: str, line: str, A0: float, times: Sequence[float]
) -> list[float]:
    """Curves of one line and level; returns the output times actually drawn."""
    drawn = []
    for fam in TABLE4_FAMILIES:
        res = results.get(table4_name(fam, A0))
        if res is None:
            continue
        for time in times:
            dist, vals, actual = res.lines.at(line, q, time)
            ax.plot(dist, vals, color=FAMILY_COLOUR[fam], ls=TIME_STYLE.get(time, "-"), lw=1.3)
            drawn.append(actual)
    ax.set_xlabel(LABELS["distance"], fontsize=8)
    ax.set_ylabel(LABELS[q], fontsize=8)
    ax.set_title(f"A0 = {A0:g}, {LINE_TITLE[line]}", fontsize=9)
    ax.grid(alpha=0.3)
    if q == "p":
        ax.axhline(0.0, color="0.5", lw=0.6)
    return drawn


def _legend_handles(times, drawn) -> list[Line2D]:
    handles = [Line2D([], [], color=FAMILY_COLOUR[f], label=FAMILY_LABEL[f])
               for f in TABLE4_FAMILIES]
    for time in times:
        near = [d for d in drawn if abs(d - time) == min(abs(x - time) for x in drawn)]
        note = f" (nearest output {near[0]:.3g} s)" if near and abs(near[0] - time) > 1e-9 else ""
        handles.append(
            Line2D([], [], color="k", ls=TIME_STYLE.get(time, "-"), label=f"t = {time:g} s{note}")
        )
    return handles


def line_figure(
    results: Mapping[str, Result],
    q: str,
    levels: Sequence[float] = MAIN_LEVELS,
    number: int | None = None,
    times: Sequence[float] = TIMES,
):
    """``q`` along the four lines: a row per A0 in ``levels``, a column per line, a colour per
    family and a line style per time; distances in the reference configuration from x = 0."""
    if q not in QUANTITY_NAME:
        raise ValueError(f"q must be one of {', '.join(QUANTITY_NAME)}, got {q!r}")
    fig = new_figure(16, 3.1 * len(levels) + 1.0)
    axes = fig.subplots(len(levels), len(LINE_ORDER), squeeze=False)
    drawn = []
    for row, A0 in zip(axes, levels, strict=True):
        for ax, line in zip(row, LINE_ORDER, strict=True):
            drawn += _panel(ax, results, q, line, A0, times)
    head = f"Fig. {number}: " if number is not None else ""
    fig.suptitle(
        f"{head}{QUANTITY_NAME[q]} along the diagonals (left) and fibre lines (right) "
        f"at three times, linear vs non-linear activation",
        fontsize=12,
    )
    fig.legend(
        handles=_legend_handles(times, drawn), loc="outside lower center", ncol=6, fontsize=9
    )
    return fig
