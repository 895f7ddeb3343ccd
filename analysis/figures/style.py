"""Shared look of the figures: one colour family per activation family, one shade per A0,
labels with units, and :func:`save` (PNG + PDF)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from fullfe.base.io import atomic_path  # noqa: E402

FAMILY_CMAP = {"linear": "Blues", "NL5": "Oranges", "NL10": "Greens"}
FAMILY_COLOUR = {"linear": "tab:blue", "NL5": "tab:orange", "NL10": "tab:green"}
FAMILY_LABEL = {
    "linear": "linear (L)",
    "NL5": "non-linear k = 5 (NL5)",
    "NL10": "non-linear k = 10 (NL10)",
}
ROI_COLOUR = {
    "A": "tab:red",
    "B": "tab:purple",
    "C": "tab:brown",
    "D": "tab:cyan",
    "E": "tab:olive",
}
TIME_STYLE = {0.1: ":", 0.5: "--", 1.0: "-"}

LABELS = {
    "force": "force F (N)",
    "activation": "activation a (-)",
    "p": "pressure p (N/cm²)",
    "p_hyd": "hydrostatic pressure p_hyd (N/cm²)",
    "e1": "max. principal strain ε₁ (-)",
    "e3": "min. principal strain ε₃ (-)",
    "gmax": "max. shear strain γ_max (-)",
    "evol": "volumetric strain ε_vol (-)",
    "stretch": "fibre stretch λ (-)",
    "t": "time t (s)",
    "distance": "distance from x = 0 end (cm)",
}
SYMBOL = {"force": "F", "p": "p", "e1": "ε₁", "gmax": "γ_max", "evol": "ε_vol"}


def profile_colour(family: str, A0: float):
    """Shade of the family's colour map: darker for larger A0."""
    cmap = plt.get_cmap(FAMILY_CMAP.get(family, "Greys"))
    return cmap(0.35 + 0.6 * min(max(A0, 0.0), 1.0))


def new_figure(width: float, height: float) -> Figure:
    """A Figure not tied to pyplot's state (so nothing leaks between calls)."""
    return Figure(figsize=(width, height), layout="constrained")


def save(fig: Figure, stem: str | Path, dpi: int = 150) -> list[Path]:
    """Write ``<stem>.png`` and ``<stem>.pdf`` (each atomically); returns both paths."""
    stem = Path(stem)
    paths = [stem.parent / f"{stem.name}.png", stem.parent / f"{stem.name}.pdf"]
    for p in paths:
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=dpi)
    return paths


__all__ = ["LABELS", "new_figure", "profile_colour", "save"]
