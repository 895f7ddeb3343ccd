"""One activation history through a saved reduced model: what ``pennate query`` runs.

The answer is written as ``OUT/query/<name>/timeseries.csv`` (the FE's columns and grid),
optionally plotted and checked against the FE.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fullfe.history import ROI_NAMES, History
from fullfe.model import MuscleModel
from fullfe.profiles import Profile, get_profile

from .errors import TARGETS, output_errors, summary
from .io import load_reductor, read_meta
from .model import ReducedSolution

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class QueryResult:
    """A query's profile, reduced solution, output folder and (with ``verify``) errors."""

    profile: Profile
    solution: ReducedSolution
    folder: Path
    errors: dict[str, float] | None = None

    def lines(self) -> list[str]:
        """The answer in a few lines (what the CLI prints to stdout)."""
        h = self.solution.history
        out = [f"{self.profile.name}: peak force {np.max(h.force):.4g} N, at t = "
               f"{h.times[-1]:g} s {h.force[-1]:.4g} N"]
        out += [f"  RoI {r}: p {h[f'{r}_p'][-1]:+.3f} N/cm², e1 {h[f'{r}_e1'][-1]:.4f}, "
                f"gmax {h[f'{r}_gmax'][-1]:.4f}, evol {h[f'{r}_evol'][-1]:+.5f}"
                for r in ROI_NAMES]
        if self.errors is not None:
            out.append("against the FE (max error / peak |FE|): "
                       + ", ".join(f"{k} {v:.2%}" for k, v in self.errors.items()))
        return out


def require_converged(sol: ReducedSolution, name: str) -> ReducedSolution:
    """``sol`` if every step converged, else a clear error naming the step."""
    if not sol.all_converged:
        k = int(np.argmin(sol.converged))
        raise ValueError(f"the reduced model did not converge at step {k} "
                         f"(t = {sol.history.times[k]:.3g} s) for {name}")
    return sol


def envelope_warnings(profile: Profile, meta: dict) -> list[str]:
    """The training-envelope bounds that ``profile`` exceeds."""
    env = meta.get("envelope", {})
    out = []
    a_max = float(np.max(profile(np.linspace(0, profile.duration, 201))))
    if "A0" in env and a_max > env["A0"] * (1 + 1e-9):
        out.append(f"peak activation {a_max:.3g} exceeds the training maximum A0 = {env['A0']}")
    if "rate" in env and profile.max_rate() > env["rate"] * (1 + 1e-9):
        out.append(f"activation rate {profile.max_rate():.3g} per unit t/T exceeds the training "
                   f"maximum {env['rate']:.3g}")
    return out


def query(fom: MuscleModel, spec: str, rom_file: Path, out: Path, plot: bool = False,
          verify: bool = False) -> QueryResult:
    """Run ``spec`` through the saved reduced model; write its time series (and plot)."""
    rom = load_reductor(rom_file, fom).reduce()
    meta = read_meta(rom_file)
    profile = get_profile(spec, duration=float(fom.cfg["time"]["duration"]))
    for w in envelope_warnings(profile, meta):
        warnings.warn(f"query outside the training envelope: {w}", stacklevel=2)
        log.warning(f"warning: query outside the training envelope: {w}")
    sol = require_converged(rom.solve_exported(profile), profile.name)
    folder = Path(out) / "query" / profile.name
    sol.history.to_csv(folder / "timeseries.csv")
    log.info(f"reduced model, {rom.n_modes} modes: {sol.wall_s:.2f} s including JIT "
             f"compilation (cached on disk for the next query); wrote "
             f"{folder / 'timeseries.csv'}")
    if plot:
        log.info(f"wrote {plot_history(sol.history, profile.name, folder / 'query.png')}")
    errors = verify_against_fe(fom, profile, sol) if verify else None
    return QueryResult(profile, sol, folder, errors)


def plot_history(h: History, name: str, path: Path) -> Path:
    """Force and the RoIs' ε1 and p against time, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), constrained_layout=True)
    axes[0].plot(h.times, h.force, color="k")
    axes[0].set(xlabel="time t (s)", ylabel="force (N)", title=f"{name}: force (reduced model)")
    for r in ROI_NAMES:
        axes[1].plot(h.times, h[f"{r}_e1"], label=r)
        axes[2].plot(h.times, h[f"{r}_p"], label=r)
    axes[1].set(xlabel="time t (s)", ylabel="ε1 (-)", title="max principal strain at RoIs")
    axes[2].set(xlabel="time t (s)", ylabel="p (N/cm²)", title="pressure at RoIs")
    axes[2].legend(title="RoI")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def verify_against_fe(fom: MuscleModel, profile: Profile, sol: ReducedSolution) -> dict:
    """The FE on the same profile, and the worst error of each target quantity."""
    from .snapshots import fe_snapshots

    fe = fe_snapshots(fom, profile)
    worst = summary(output_errors(sol.history, fe.history))
    log.info(f"wall: FE {fe.wall_s:.1f} s, reduced {sol.wall_s:.2f} s (both with "
             f"compilation; `pennate bench rom` is where speed is measured)")
    return {q: worst[q] for q in TARGETS}
