"""The robustness study's figure: which claim holds in how many variants, and which [choice]
changes it.

Left: one row per variant, one column per claim, coloured by the verdict, with the checks
passed; a thick frame marks a verdict that differs from the default configuration's, a thin
one a verdict that is the same but with other checks passing. Right: per claim, in how many
variants it holds, partly holds or does not hold.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from analysis.figures.style import new_figure, save

VERDICTS = ("holds", "borderline", "partly", "does not hold", "not scored")
VERDICT_COLOUR = {"holds": "#4daf4a", "borderline": "#a6d96a", "partly": "#fdb863",
                  "does not hold": "#d7301f", "not scored": "#bdbdbd"}


def verdict_table(header: Sequence[str], rows: Sequence[Sequence]) -> dict:
    """From ``claims.csv`` rows: variant labels (in order), claim numbers, and per (label,
    claim) the verdict and the check pattern."""
    col = {c: i for i, c in enumerate(header)}
    labels = list(dict.fromkeys(str(r[col["label"]]) for r in rows))
    claims = sorted({int(r[col["claim"]]) for r in rows})
    cell = {(str(r[col["label"]]), int(r[col["claim"]])):
            (str(r[col["verdict"]]), str(r[col["passed"]]), str(r[col["checks"]])) for r in rows}
    return {"labels": labels, "claims": claims, "cell": cell}


def changes(table: dict, reference: str = "default") -> dict[tuple[str, int], str]:
    """(label, claim) -> ``'verdict'`` where the verdict differs from the reference's,
    ``'checks'`` where only the checks that pass differ."""
    out = {}
    for (label, n), (verdict, _, checks) in table["cell"].items():
        ref = table["cell"].get((reference, n))
        if ref is None or label == reference or verdict == "not scored":
            continue
        if verdict != ref[0]:
            out[(label, n)] = "verdict"
        elif checks != ref[2]:
            out[(label, n)] = "checks"
    return out


def _matrix(ax, table: dict, flips: dict) -> None:
    labels, claims = table["labels"], table["claims"]
    for i, label in enumerate(labels):
        for j, n in enumerate(claims):
            verdict, passed, _ = table["cell"].get((label, n), ("not scored", "", ""))
            kind = flips.get((label, n))
            ax.add_patch(_box(j, i, VERDICT_COLOUR[verdict], kind))
            ax.text(j, i, passed or "—", ha="center", va="center", fontsize=8)
    ax.set_xlim(-0.5, len(claims) - 0.5)
    ax.set_ylim(len(labels) - 0.5, -0.5)
    ax.set_xticks(range(len(claims)), [f"claim {n}" for n in claims], fontsize=8)
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    ax.set_title("verdict per variant (checks passed); thick frame: verdict differs from "
                 "the default, thin: other checks pass", fontsize=9, loc="left")


def _box(x: float, y: float, colour: str, kind: str | None):
    from matplotlib.patches import Rectangle

    width = {"verdict": 3.0, "checks": 1.2}.get(kind, 0.3)
    return Rectangle((x - 0.46, y - 0.44), 0.92, 0.88, facecolor=colour,
                     edgecolor="k" if kind else "w", linewidth=width)


def _counts(ax, table: dict) -> None:
    claims = table["claims"]
    left = np.zeros(len(claims))
    for verdict in VERDICTS:
        n = np.array([sum(1 for lab in table["labels"]
                          if table["cell"].get((lab, c), ("",))[0] == verdict) for c in claims])
        if n.any():
            ax.barh(range(len(claims)), n, left=left, color=VERDICT_COLOUR[verdict],
                    label=verdict)
            left += n
    ax.set_yticks(range(len(claims)), [f"claim {n}" for n in claims], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("variants")
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("in how many variants", fontsize=9, loc="left")


def study_figure(header: Sequence[str], rows: Sequence[Sequence], stem: str | Path
                 ) -> list[Path]:
    """Write ``<stem>.png`` and ``<stem>.pdf`` (see the module docstring)."""
    table = verdict_table(header, rows)
    fig = new_figure(12, 0.32 * len(table["labels"]) + 2.0)
    left, right = fig.subplots(1, 2, width_ratios=[3, 1.3])
    _matrix(left, table, changes(table))
    _counts(right, table)
    fig.suptitle("Robustness of the paper's findings to the [choice]s it does not report",
                 fontsize=10)
    return save(fig, stem)
