"""The reduced model's trust in the report: its validation on histories it was not trained
on (``OUT/rom/validation``, written by ``pennate bench rom --validate``), as a table and
Fig. 19 (each group's upper bound against the true error)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from analysis.figures.style import new_figure, save
from fullfe.base.layout import rom_folder
from rom.estimate.trust import GROUP_TARGETS, GROUPS


def read_validation(out: Path) -> tuple[dict, list[dict]] | None:
    """``(summary, rows)`` of ``OUT/rom/validation`` (None when it was not run)."""
    base = rom_folder(out, "validation")
    if not (base / "summary.json").is_file() or not (base / "validation.csv").is_file():
        return None
    with open(base / "validation.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return json.loads((base / "summary.json").read_text()), rows


def fig19_trust(rows: list[dict]):
    """Fig. 19: per group the upper bound the model gave against the true error (log-log),
    the targets as lines; a point right of its target line and below its bound line is a
    miss (none should be)."""
    fig = new_figure(13, 4.2)
    axes = fig.subplots(1, len(GROUPS))
    for ax, g in zip(axes, GROUPS, strict=True):
        true = np.array([float(r[f"true_{g}"]) for r in rows])
        upper = np.array([float(r[f"upper_{g}"]) for r in rows])
        flagged = np.array([r["trusted"] == "False" for r in rows])
        ok = np.isfinite(true) & np.isfinite(upper)
        for mask, style, label in ((ok & ~flagged, "o", "trusted"), (ok & flagged, "x",
                                                                       "flagged")):
            ax.loglog(100 * true[mask], 100 * upper[mask], style, ms=5, label=label)
        t = 100 * GROUP_TARGETS[g]
        ax.axvline(t, color="k", lw=0.8, ls="--")
        ax.axhline(t, color="k", lw=0.8, ls=":")
        lo = max(1e-4, np.nanmin(100 * np.r_[true[ok], upper[ok]], initial=1e-2) / 2)
        ax.plot([lo, 1e3], [lo, 1e3], color="0.6", lw=0.8)
        ax.set(xlabel=f"true error of {g} (% of the FE's peak)",
               ylabel=f"upper bound of {g} (%)", title=f"{g}: target {t:g} %")
        ax.legend(fontsize=7)
    return fig


def trust_section(out: Path, dest: Path, figures: bool = True) -> list[str]:
    """Section 4.7's Markdown lines (a note when no validation was run)."""
    found = read_validation(out)
    md = ["### 4.7 Trust: the error estimates on histories the model was not trained on", ""]
    if found is None:
        return [*md, "No validation in this output folder: `pennate bench rom --validate "
                "--out OUT` runs it (44 FE runs).", ""]
    s, rows = found
    md += ["| histories | converged | within the targets | flagged (not trusted) | misses "
           "(outside, trusted) | flagged though within |", "|---|---|---|---|---|---|",
           f"| {s['histories']} | {s['converged']} | {s['within']} ({s['within_share']:.0%}) | "
           f"{s['flagged']} | {s['misses']} | {s['false_alarms']} "
           f"({s['false_alarm_share']:.0%} of those within) |", "",
           "Goals: ≥ 95 % within the targets, no misses, at most 25 % of the within-target "
           "answers flagged. A flagged answer goes to the FE in `pennate query`.", ""]
    if "bounds" in s:
        md += ["| group | histories | of them without a bound (outside) | bound ≥ true error "
               "(coverage) | median bound / error (effectivity) | largest finite |",
               "|---|---|---|---|---|---|",
               *(f"| {g} | {b['histories']} | {b['outside']} | {b['coverage']:.0%} | "
                 f"{b['median_effectivity']:.2f} | {b['max_finite_effectivity']:.3g} |"
                 for g, b in s["bounds"].items()),
               "", "Goals: coverage ≥ 95 % in every group, median effectivity ≤ 10.", ""]
    if figures and rows:
        paths = save(fig19_trust(rows), Path(dest) / "fig19")
        md += [f"![fig19]({paths[0].name})", ""]
    return md
