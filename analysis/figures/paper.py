"""The paper's figures, each a function that takes loaded results (and the model, for geometry)
and returns a :class:`matplotlib.figure.Figure`; :func:`all_figures` makes and saves them all.

- :func:`fig1_model`: mesh, fibres, RoIs A-E, lines; the fifteen activation profiles.
- :func:`fig2_fibre`: the fibre's force-length and force-velocity curves.
- :func:`fig3_force`: force against time, one panel per family.
- :func:`~analysis.figures.lines.line_figure` (Figs. 4-7, 11-14) and
  :func:`~analysis.figures.pairs.pairs_figure` (Figs. 8-10, 15-16).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from analysis.figures.lines import LINE_FIGURES, line_figure
from analysis.figures.pairs import PAIR_FIGURES, pairs_figure
from analysis.figures.style import (
    FAMILY_LABEL,
    LABELS,
    ROI_COLOUR,
    new_figure,
    profile_colour,
    save,
)
from analysis.findings.results import Result
from fullfe.muscle.profiles import TABLE4_A0, TABLE4_FAMILIES, get_profile, table4_name

DOMAIN_COLOUR = {"belly": "#f4b6b6", "aponeurosis": "#9ecae1", "tendon": "#c7c7c7"}
LINE_COLOUR = {"L1": "k", "L2": "dimgray", "L_long": "tab:blue", "L_short": "tab:green"}


def _draw_mesh(ax, model) -> None:
    mesh, geo = model.mesh, model.geometry
    p, t = np.asarray(mesh.p), np.asarray(mesh.t)
    for name, colour in DOMAIN_COLOUR.items():
        elems = np.asarray(mesh.subdomains.get(name, []), dtype=int)
        polys = np.transpose(p[:, t[:, elems]], (2, 1, 0))
        ax.add_collection(PolyCollection(polys, facecolor=colour, edgecolor="0.45", lw=0.3))
    for s in np.linspace(0.05, 0.95, 10):
        xy = geo.belly_point([s, s], [0.0, 1.0])
        ax.plot(xy[0], xy[1], ls="-.", lw=0.7, color="firebrick")


def _draw_rois_and_lines(ax, geo, sites) -> None:
    for name, (a, b) in sites.lines.items():
        xy = geo.belly_point([a[0], b[0]], [a[1], b[1]])
        ax.plot(xy[0], xy[1], color=LINE_COLOUR[name], lw=1.6)
        ax.annotate(
            name.replace("L_", "L_"),
            xy[:, 1],
            xytext=(4, 2),
            textcoords="offset points",
            color=LINE_COLOUR[name],
            fontsize=8,
        )
    for name, (s, u) in sites.rois.items():
        c = geo.belly_point(s, u)
        ax.add_patch(Circle(tuple(c), sites.radius, fill=False, lw=1.4, color=ROI_COLOUR[name]))
        ax.annotate(
            name,
            tuple(c),
            xytext=(-12, 6),
            textcoords="offset points",
            fontsize=10,
            weight="bold",
            color=ROI_COLOUR[name],
        )


def _mesh_legend(ax, radius: float) -> None:
    handles = [Patch(facecolor=c, edgecolor="0.45", label=n) for n, c in DOMAIN_COLOUR.items()]
    handles += [
        Line2D([], [], ls="-.", color="firebrick", label="fibre direction"),
        Line2D(
            [], [], marker="o", ls="", mfc="none", color="k", label=f"RoI (radius {radius:g} cm)"
        ),
        Line2D([], [], marker="^", ls="", color="k", label="fixed support"),
    ]
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.9)


def fig1_model(model, duration: float = 1.0):
    """Fig. 1: (a) the mesh (belly, aponeurosis, tendon), fibre directions, RoIs A-E and lines
    L1, L2, L_long, L_short; (c-e) the fifteen activation profiles, one panel per family."""
    fig = new_figure(11, 8.5)
    axd = fig.subplot_mosaic([["a", "c"], ["a", "d"], ["a", "e"]], width_ratios=[0.8, 1])
    ax, geo = axd["a"], model.geometry
    _draw_mesh(ax, model)
    _draw_rois_and_lines(ax, geo, model.sites)
    p = np.asarray(model.mesh.p)
    for y in (p[1].min(), p[1].max()):  # the fixed supports
        x = p[0][np.isclose(p[1], y)]
        ax.plot(x, np.full_like(x, y), "k^", ms=4)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (cm)")
    ax.set_ylabel("y (cm), line of action")
    ax.set_title(f"(a) muscle-tendon model, pennation {geo.theta_deg:g}°, plane strain")
    _mesh_legend(ax, model.sites.radius)
    t = np.linspace(0.0, duration, 201)
    for key, fam in zip("cde", TABLE4_FAMILIES, strict=True):
        axp = axd[key]
        for A0 in TABLE4_A0:
            prof = get_profile(table4_name(fam, A0), duration)
            axp.plot(t, prof(t), color=profile_colour(fam, A0), label=f"A0 = {A0:g}")
        axp.set_title(f"({key}) activation profiles, {FAMILY_LABEL[fam]}", fontsize=10)
        axp.set_xlabel(LABELS["t"])
        axp.set_ylabel(LABELS["activation"])
        axp.set_ylim(0, 1.3)
        axp.legend(fontsize=7, ncol=5, loc="upper left")
    return fig


def fig2_fibre(cfg: Mapping):
    """Fig. 2: normalised fibre response with a = 1: (a) f_L(λ*) (and the passive f_P) against
    λ* = λ/λ0; (b) f_V against the stretch rate λ̇ (shortening λ̇ < 0, lengthening λ̇ > 0)."""
    from fullfe.materials.fibre import force_length, force_passive, force_velocity

    f = cfg["fibre"]
    lo, hi = f["fl_range"]
    fig = new_figure(11, 4.2)
    ax1, ax2 = fig.subplots(1, 2)
    ls = np.linspace(0.3, 1.8, 601)
    fl = np.asarray(force_length(ls, lo, hi))
    fp = np.asarray(force_passive(ls, f["gamma1"], f["gamma2"]))
    ax1.plot(ls, fl, label="active f_L(λ*)")
    ax1.plot(ls, fp, "--", label=f"passive f_P(λ*) (γ1 = {f['gamma1']}, γ2 = {f['gamma2']})")
    ax1.plot(ls, fl + fp, ":", color="k", label="f_L + f_P")
    ax1.axvline(1.0, color="0.6", lw=0.8)
    ax1.set_ylim(0, 1.6)
    ax1.set_xlabel("normalised fibre stretch λ* = λ/λ0 (-)")
    ax1.set_ylabel("normalised fibre force (-)")
    ax1.set_title(
        f"(a) length dependence (λ0 = {f['lambda_opt']}, f_L = 0 outside [{lo}, {hi}])", fontsize=10
    )
    ax1.legend(fontsize=8)
    rmin = f["rate_min"]
    rate = np.linspace(1.2 * rmin, -1.2 * rmin, 601)
    fv = np.asarray(force_velocity(rate, rmin, f["k_c"], f["k_e"], f["d"]))
    ax2.plot(rate, fv, color="tab:red")
    ax2.axvspan(rate[0], 0, color="tab:blue", alpha=0.08)
    ax2.axvspan(0, rate[-1], color="tab:orange", alpha=0.08)
    ax2.text(0.25, 0.9, "shortening\n(concentric)", transform=ax2.transAxes, ha="center")
    ax2.text(0.75, 0.15, "lengthening\n(eccentric)", transform=ax2.transAxes, ha="center")
    ax2.axhline(f["d"], color="0.6", lw=0.8, ls="--")
    ax2.set_xlabel("fibre stretch rate λ̇ (1/s)")
    ax2.set_ylabel("force-velocity factor f_V (-)")
    ax2.set_title(
        f"(b) velocity dependence (λ̇_min = {rmin} 1/s, k_c = {f['k_c']}, "
        f"k_e = {f['k_e']}, d = {f['d']})",
        fontsize=10,
    )
    return fig


def fig3_force(results: Mapping[str, Result]):
    """Fig. 3: reaction force at the bottom support against time, one panel per family, one
    curve per A0."""
    fig = new_figure(13, 4)
    axes = fig.subplots(1, 3, sharey=True)
    for ax, fam, key in zip(axes, TABLE4_FAMILIES, "abc", strict=True):
        for A0 in TABLE4_A0:
            res = results.get(table4_name(fam, A0))
            if res is not None:
                ax.plot(
                    res.t,
                    res.force,
                    "-o",
                    ms=2.5,
                    color=profile_colour(fam, A0),
                    label=f"A0 = {A0:g}",
                )
        ax.set_title(f"({key}) force, {FAMILY_LABEL[fam]}", fontsize=10)
        ax.set_xlabel(LABELS["t"])
        ax.set_ylabel(LABELS["force"])
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8)
    return fig


def _figure(number: int, results: Mapping[str, Result], model=None, cfg=None):
    """Figure ``number`` of the paper's set (the model only for Fig. 1, its configuration for
    Fig. 2)."""
    from analysis.figures.summary import summary_figure

    if number == 0:
        return summary_figure(results)
    if number == 1:
        return fig1_model(model, float(model.cfg["time"]["duration"]))
    if number == 2:
        return fig2_fibre(cfg if cfg is not None else model.cfg)
    if number == 3:
        return fig3_force(results)
    if number in LINE_FIGURES:
        q, levels = LINE_FIGURES[number]
        return line_figure(results, q, levels, number)
    return pairs_figure(results, PAIR_FIGURES[number], number)


NUMBERS = (0, 1, 2, 3, *LINE_FIGURES, *PAIR_FIGURES)
"""The figures :func:`all_figures` makes, in its order."""
_LOADED: dict = {}  # a figure worker's results, loaded once per process


def _load(source: str) -> None:
    from analysis.findings.results import load_all

    _LOADED["results"] = load_all(Path(source), "fe")


def _draw(number: int, cfg: dict, outdir: str) -> list[Path]:
    """In a worker process: figure ``number`` of the results it loaded, saved."""
    import matplotlib

    matplotlib.use("Agg")
    return save(_figure(number, _LOADED["results"], cfg=cfg), Path(outdir) / f"fig{number:02d}")


def all_figures(results: Mapping[str, Result], model, outdir: Path, source: Path | None = None,
                jobs: int = 1, numbers=NUMBERS, bar: bool | None = None) -> list[Path]:
    """Make every figure (``numbers``: these) and save it as ``outdir/fig<N>.png`` and
    ``.pdf`` (with progress; ``bar``: as :class:`~fullfe.base.progress.Progress`'s). ``jobs``
    > 1 and ``source`` (the output folder ``results`` were loaded from): all but Fig. 1 (the
    model's) drawn in that many processes, each loading the results itself."""
    from fullfe.base.progress import Progress

    outdir = Path(outdir)
    paths: dict[int, list[Path]] = {}
    with Progress(len(numbers), "figures", bar=bar) as bar:
        if jobs > 1 and source is not None:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed

            with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"),
                                     initializer=_load, initargs=(str(source),)) as pool:
                todo = {pool.submit(_draw, n, model.cfg, str(outdir)): n
                        for n in numbers if n != 1}
                if 1 in numbers:
                    paths[1] = save(_figure(1, results, model), outdir / "fig01")
                    bar.advance("fig01")
                for done in as_completed(todo):
                    paths[todo[done]] = done.result()
                    bar.advance(f"fig{todo[done]:02d}")
        else:
            for number in numbers:
                paths[number] = save(_figure(number, results, model), outdir / f"fig{number:02d}")
                bar.advance(f"fig{number:02d}")
    return [p for n in numbers for p in paths[n]]
