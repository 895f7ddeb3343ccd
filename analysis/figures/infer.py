"""The inference study's figure: per sensor set the force error of the physics-based estimate
and of the ridge baseline (median, bar to the 90th percentile), one panel per noise level."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis.figures.style import new_figure, save

METHOD_COLOUR = {"physics": "tab:blue", "baseline": "tab:grey"}
METHOD_LABEL = {"physics": "reduced model (physics)", "baseline": "ridge baseline"}


def infer_figure(rows: list[dict], stem: str | Path) -> list[Path]:
    """``rows``: :func:`analysis.studies.infer.summarise`'s. Writes ``<stem>.png`` and ``.pdf``."""
    levels = list(dict.fromkeys(r["noise"] for r in rows))
    sets = list(dict.fromkeys(r["sensors"] for r in rows))
    fig = new_figure(5.2 * len(levels), 4.2)
    axes = fig.subplots(1, len(levels), sharey=True, squeeze=False)[0]
    x = np.arange(len(sets))
    for ax, level in zip(axes, levels, strict=True):
        for i, m in enumerate(METHOD_COLOUR):
            cell = {r["sensors"]: r for r in rows if (r["noise"], r["method"]) == (level, m)}
            med = np.array([cell[s]["median"] for s in sets]) * 100
            p90 = np.array([cell[s]["p90"] for s in sets]) * 100
            ax.bar(x + (i - 0.5) * 0.38, med, 0.38, color=METHOD_COLOUR[m],
                   label=METHOD_LABEL[m], yerr=[np.zeros_like(med), p90 - med], capsize=3)
        ax.set_xticks(x, sets, rotation=25, ha="right")
        ax.set_yscale("log")
        ax.set_title(f"noise: {level}")
        ax.grid(axis="y", which="both", alpha=0.3)
    axes[0].set_ylabel("force error, % of peak (median; bar to 90th pct.)")
    axes[0].legend(fontsize=8)
    return save(fig, stem)
