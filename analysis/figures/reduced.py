"""Figs. 17-18: the reduced model against the FE (after the paper's sixteen figures).

- :func:`fig17_rom_force`: force against time, FE solid and reduced model dashed, one panel per
  family; below, the force error relative to the FE's peak (default model and cross-validation).
- :func:`fig18_rom_errors`: per profile the worst error of each quantity over the RoIs (log
  scale) with its target, default model and cross-validation side by side.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from analysis.figures.style import FAMILY_LABEL, LABELS, SYMBOL, new_figure, profile_colour, save
from analysis.findings.accuracy import ErrorRow
from analysis.findings.results import Result
from fullfe.muscle.profiles import PROFILE_NAMES, TABLE4_A0, TABLE4_FAMILIES, table4_name
from rom.estimate.errors import TARGETS

SET_STYLE = {"rom": {"marker": "o", "color": "tab:blue", "ls": "--", "label": "reduced model"},
             "cv": {"marker": "s", "color": "tab:red", "ls": ":",
                    "label": "cross-validation (leave one out)"}}
ERROR_FLOOR = 1e-6  # errors below are drawn at the floor (log axis)


def _force_panel(ax, fe: Result, rom: Result | None, colour) -> None:
    ax.plot(fe.t, fe.force, "-", color=colour, lw=2.6, alpha=0.55)
    if rom is not None:  # thin dashes over the wide solid FE line: both stay visible
        ax.plot(rom.t, rom.force, "--", color=colour, lw=1.2)
    ax.annotate(f"A0 = {fe.A0:g}", (fe.t[-1], fe.force[-1]), xytext=(4, 0), fontsize=7,
                textcoords="offset points", va="center", color=colour)


def _error_panel(ax, fe: Result, approx: Mapping[str, Mapping[str, Result]], colour) -> None:
    peak = float(np.max(np.abs(fe.force))) or 1.0
    for set_name, results in approx.items():
        res = results.get(fe.name)
        if res is not None and res.t.shape == fe.t.shape:
            ax.plot(fe.t, 100 * (res.force - fe.force) / peak, ls=SET_STYLE[set_name]["ls"],
                    color=colour, lw=1.2)


def fig17_rom_force(fe: Mapping[str, Result], rom: Mapping[str, Result],
                    cv: Mapping[str, Result] | None = None) -> Figure:
    """Fig. 17: (a-c) force against time, FE solid, reduced model dashed, one panel per
    family and one colour per A0; (d-f) (F_ROM - F_FE) / max |F_FE| in %, default model
    dashed and cross-validation dotted, with the ±1 % target."""
    fig = new_figure(13, 6.5)
    axes = fig.subplots(2, 3, sharex=True, sharey="row")
    approx = {"rom": rom} if cv is None else {"rom": rom, "cv": cv}
    for j, fam in enumerate(TABLE4_FAMILIES):
        top, bottom = axes[0, j], axes[1, j]
        for A0 in TABLE4_A0:
            res = fe.get(table4_name(fam, A0))
            if res is not None:
                colour = profile_colour(fam, A0)
                _force_panel(top, res, rom.get(res.name), colour)
                _error_panel(bottom, res, approx, colour)
        top.set_title(f"({'abc'[j]}) force, {FAMILY_LABEL[fam]}", fontsize=10)
        top.set_ylabel(LABELS["force"])
        bottom.set_title(f"({'def'[j]}) force error, {FAMILY_LABEL[fam]}", fontsize=10)
        bottom.set_ylabel("(F_ROM − F_FE) / max |F_FE| (%)")
        bottom.set_xlabel(LABELS["t"])
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
        for y in (-100 * TARGETS["force"], 100 * TARGETS["force"]):
            bottom.axhline(y, color="0.4", lw=0.8, ls="-.")
        top.set_xlim(right=1.16 * max((r.t[-1] for r in fe.values()), default=1.0))
    axes[0, 0].legend(handles=_force_legend(), fontsize=8, loc="upper left")
    axes[1, 0].legend(handles=_error_legend(approx), fontsize=7, loc="lower left")
    return fig


def _force_legend() -> list[Line2D]:
    return [Line2D([], [], color="0.3", lw=2.6, alpha=0.55, label="FE"),
            Line2D([], [], color="0.3", ls="--", lw=1.2, label="reduced model")]


def _error_legend(approx: Mapping) -> list[Line2D]:
    out = [Line2D([], [], color="0.3", ls=SET_STYLE[s]["ls"], label=SET_STYLE[s]["label"])
           for s in approx]
    return [*out, Line2D([], [], color="0.4", ls="-.", lw=0.8, label="target ±1 %")]


def _profile_order(rows: Sequence[ErrorRow]) -> list[str]:
    names = {r.profile for r in rows}
    known = [n for n in PROFILE_NAMES if n in names]
    return known + sorted(names - set(known))


def _error_dots(ax, rows: Sequence[ErrorRow], order: list[str], q: str, set_name: str,
                shift: float) -> None:
    style = SET_STYLE[set_name]
    for r in rows:
        if r.set != set_name or r.quantity != q:
            continue
        x, y = order.index(r.profile) + shift, max(r.error, ERROR_FLOOR)
        held = set_name == "rom" and r.held_out
        ax.plot(x, y, ls="none", marker="D" if held else style["marker"], ms=6 if held else 4.5,
                mfc=style["color"] if r.ok else "white", mec="k" if held else style["color"],
                mew=1.2)


def fig18_rom_errors(rows: Sequence[ErrorRow]) -> Figure:
    """Fig. 18: per profile and quantity the worst error over the RoIs, max |ROM − FE| /
    max |FE| (log scale), the default model (circles; diamonds: held-out profiles) and the
    cross-validation (squares) side by side; filled within the target (dash-dotted), open
    not."""
    order = _profile_order(rows)
    sets = [s for s in SET_STYLE if any(r.set == s for r in rows)]
    fig = new_figure(15, 4.6)
    axes = fig.subplots(1, len(TARGETS), sharey=True)
    for k, (ax, (q, bound)) in enumerate(zip(axes, TARGETS.items(), strict=True)):
        for i, set_name in enumerate(sets):
            _error_dots(ax, rows, order, q, set_name, 0.18 * (i - (len(sets) - 1) / 2))
        ax.axhline(bound, color="0.3", ls="-.", lw=1.0)
        for b in range(5, len(order), 5):  # the families of Table 4: five levels each
            ax.axvline(b - 0.5, color="0.8", lw=0.8)
        ax.set_yscale("log")
        ax.set_xticks(range(len(order)), order, rotation=90, fontsize=7)
        ax.set_xlim(-0.6, len(order) - 0.4)
        ax.set_title(f"({'abcde'[k]}) {SYMBOL[q]}" + ("" if q == "force" else ", worst RoI"),
                     fontsize=10)
        ax.set_xlabel("profile")
        ax.grid(alpha=0.3, axis="y", which="both")
    axes[0].set_ylabel("max |ROM − FE| / max |FE| (-)")
    axes[0].set_ylim(*_error_limits(rows))
    fig.legend(handles=_dots_legend(sets), fontsize=8, loc="outside lower center", ncol=6)
    return fig


def _error_limits(rows: Sequence[ErrorRow]) -> tuple[float, float]:
    """The log axis: from below the smallest error (or a tenth of the smallest target) to
    above the largest error and target."""
    errors = [r.error for r in rows if np.isfinite(r.error)]
    lo = min([*errors, min(TARGETS.values()) / 10])
    hi = max([*errors, *TARGETS.values()])
    return max(lo, ERROR_FLOOR) / 2, 2.5 * hi


def _dots_legend(sets: Sequence[str]) -> list[Line2D]:
    out = [Line2D([], [], ls="none", marker=SET_STYLE[s]["marker"], color=SET_STYLE[s]["color"],
                  label=SET_STYLE[s]["label"]) for s in sets]
    if "rom" in sets:
        out.append(Line2D([], [], ls="none", marker="D", mfc=SET_STYLE["rom"]["color"],
                          mec="k", label="held-out profile"))
    out.append(Line2D([], [], ls="none", marker="o", mfc="white", mec="0.3",
                      label="over its target"))
    return [*out, Line2D([], [], color="0.3", ls="-.", label="target")]


def rom_figures(fe: Mapping[str, Result], rom: Mapping[str, Result],
                cv: Mapping[str, Result] | None, rows: Sequence[ErrorRow],
                outdir: Path) -> list[Path]:
    """Make Figs. 17-18 and save them as ``outdir/fig17|18.png`` and ``.pdf``."""
    outdir = Path(outdir)
    paths = save(fig17_rom_force(fe, rom, cv), outdir / "fig17")
    if rows:
        paths += save(fig18_rom_errors(rows), outdir / "fig18")
    return paths
