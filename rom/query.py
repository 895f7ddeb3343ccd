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

from fullfe.base.io import write_json
from fullfe.muscle.history import ROI_NAMES, History
from fullfe.muscle.model import MuscleModel
from fullfe.muscle.profiles import Profile, get_profile, resolution_warning
from rom.estimate.envelope import beyond
from rom.estimate.errors import TARGETS, output_errors, summary
from rom.reduced.model import ReducedModel, ReducedSolution, distrust
from rom.reduction.io import load_reductor, read_meta

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class QueryResult:
    """A query's profile, reduced solution, the history it answers with (the reduced one, or
    the FE's when the reduced one could not be trusted), where from (``'rom'`` or ``'fe'``),
    its output folder and (with ``verify``) the errors against the FE."""

    profile: Profile
    solution: ReducedSolution | None  # None: no reduced answer (a length history, no model)
    history: History
    source: str
    folder: Path
    errors: dict[str, float] | None = None

    @property
    def trusted(self) -> bool:
        """The answer can be trusted: the FE's, or a reduced one its estimate trusts."""
        est = None if self.solution is None else self.solution.estimate
        return self.source == "fe" or (est is not None and est.trusted)

    def lines(self) -> list[str]:
        """The answer in a few lines (what the CLI prints to stdout)."""
        h = self.history
        est = None if self.solution is None else self.solution.estimate
        where = ("the FE (no reduced model of length histories)"
                 if self.solution is None else
                 "the FE (the reduced answer was not trusted)" if self.source == "fe" else
                 "the reduced model" + ("" if self.trusted else ", UNTRUSTED"))
        out = [f"{self.profile.name}: peak force {np.max(h.force):.4g} N, at t = "
               f"{h.times[-1]:g} s {h.force[-1]:.4g} N  (from {where})"]
        out += [f"  RoI {r}: p {h[f'{r}_p'][-1]:+.3f} N/cm², e1 {h[f'{r}_e1'][-1]:.4f}, "
                f"gmax {h[f'{r}_gmax'][-1]:.4f}, evol {h[f'{r}_evol'][-1]:+.5f}"
                for r in ROI_NAMES]
        if est is not None and est.upper:
            out.append("  reduced model's estimated error (upper bound): " + ", ".join(
                f"{g} {est.estimated[g]:.2%} ({est.upper[g]:.2%})" for g in est.upper))
        if est is not None and est.reasons:
            out.append("  not trusted: " + "; ".join(est.reasons))
        if self.errors is not None:
            out.append("against the FE (max error / peak |FE|): "
                       + ", ".join(f"{k} {v:.2%}" for k, v in self.errors.items()))
        return out


def envelope_warnings(profile: Profile, meta: dict, times: np.ndarray) -> list[str]:
    """The training-envelope bounds that ``profile`` exceeds on the model's grid ``times``
    (:func:`rom.estimate.envelope.beyond`: an answer there is not trusted)."""
    return beyond(profile(times), times, meta.get("envelope", {}))


def load_query_model(fom: MuscleModel, rom_file: Path) -> tuple[ReducedModel, dict]:
    """The reduced model saved at ``rom_file`` (for ``fom``) and its metadata: what
    :func:`query` answers with (a resident process loads it once: ``analysis.serve``)."""
    return load_reductor(rom_file, fom).reduce(), read_meta(rom_file)


def query(fom: MuscleModel, spec: str, rom_file: Path, out: Path, plot: bool = False,
          verify: bool = False, fallback: bool = True,
          loaded: tuple[ReducedModel, dict] | None = None) -> QueryResult:
    """Run ``spec`` through the saved reduced model and write ``OUT/query/<name>/``:
    ``timeseries.csv`` and ``meta.json`` (``source``, the estimate, whether it converged).
    When the reduced answer cannot be trusted (not converged, or an estimated error beyond
    its target) and ``fallback``, the FE runs instead, and its answer is written.
    ``loaded``: the model and metadata of ``rom_file`` already loaded
    (:func:`load_query_model`)."""
    rom, meta = loaded if loaded is not None else load_query_model(fom, rom_file)
    profile = get_profile(spec, duration=float(fom.cfg["time"]["duration"]))
    for w in envelope_warnings(profile, meta, rom.times):
        warnings.warn(f"query outside the training envelope: {w}", stacklevel=2)
        log.warning(f"warning: query outside the training envelope: {w}")
    if (w := resolution_warning(profile, rom.times)) is not None:
        log.warning(f"warning: {w} (in `pennate fe --profiles SPEC --steps N`: the reduced "
                    f"model's grid is the one it was trained on)")
    sol = rom.solve_exported(profile)
    est = sol.estimate
    trusted = sol.all_converged and est is not None and est.trusted
    history, source, fe = sol.history, "rom", None
    if not trusted and fallback:
        why = distrust(sol)
        log.warning(f"the reduced answer is not trusted ({why}): running the FE instead")
        from rom.reduction.snapshots import fe_snapshots

        fe = fe_snapshots(fom, profile)
        history, source = fe.history, "fe"
    folder = Path(out) / "query" / profile.name
    history.to_csv(folder / "timeseries.csv")
    write_json(folder / "meta.json", query_meta(profile, sol, source, rom.n_modes))
    log.info(f"wrote {folder / 'timeseries.csv'} (from the {source}; the reduced solve took "
             f"{sol.wall_s:.2f} s including loading its compiled program)")
    if plot:
        log.info(f"wrote {plot_history(history, profile.name, folder / 'query.png', source)}")
    errors = None
    if verify:
        errors = verify_against_fe(fom, profile, sol, fe)
    return QueryResult(profile, sol, history, source, folder, errors)


ISOMETRIC_ONLY = ("no reduced model of length histories (`pennate rom train --lengths` trains "
                  "one): the main job's is trained on isometric contractions only, so the FE "
                  "answers a length history")


def query_length(fom: MuscleModel, spec: str, length: str, out: Path, plot: bool = False,
                 rom_file: Path | None = None, fallback: bool = True) -> QueryResult:
    """A query with a length history (:mod:`fullfe.muscle.lengths`), answered by the reduced
    model of length histories at ``rom_file`` (default ``OUT/rom/lengths/rom.npz``,
    :mod:`rom.training.lengths`) where it trusts its answer; else (no such model, or an
    untrusted answer, with ``fallback``) by the FE under the same history. ``OUT/query/
    <profile>+<length>/`` gets ``timeseries.csv``, ``length.csv`` and ``meta.json``
    (``source``, why, the estimate)."""
    from fullfe.base.io import write_columns
    from fullfe.muscle.lengths import get_length, reference_length
    from fullfe.runs.run import Recorder, length_columns, run_name, run_profile
    from rom.training.lengths import lengths_file

    T = float(fom.cfg["time"]["duration"])
    profile = get_profile(spec, duration=T)
    moved = get_length(length, duration=T)
    path = Path(rom_file) if rom_file is not None else lengths_file(out)
    sol, why = None, ISOMETRIC_ONLY
    if path.is_file():
        rom, _ = load_query_model(fom, path)
        sol = rom.solve(profile, length=moved)
        why = distrust(sol)
        if why is not None:
            why = f"the reduced answer is not trusted ({why})"
    folder = Path(out) / "query" / run_name(profile, moved)
    if why is None or (sol is not None and not fallback):
        history, source = sol.history, "rom"
        L0 = reference_length(fom.geometry)
        columns = length_columns(rom.times, moved(rom.times), L0, history)
        log.info(f"the reduced model of length histories answers ({path})")
    else:
        log.warning(f"warning: {why}; running the FE")
        rec: dict = {}
        run_profile(fom, profile, recorder=rec, length=moved)
        recorder: Recorder = rec["recorder"]
        history, source = rec["history"], "fe"
        columns = recorder.length_columns() if recorder.length is not None else None
    history.to_csv(folder / "timeseries.csv")
    if columns is not None:
        write_columns(folder / "length.csv", *columns)
    meta = {"profile": {"name": profile.name, "family": profile.family, "A0": profile.A0},
            "length": moved.spec, "source": source, "why": why}
    if sol is not None:
        meta.update(converged=sol.all_converged, rom_wall_s=sol.wall_s,
                    estimate=None if sol.estimate is None else sol.estimate.as_dict())
    write_json(folder / "meta.json", meta)
    log.info(f"wrote {folder / 'timeseries.csv'} (from the {source})")
    if plot:
        log.info(f"wrote {plot_history(history, folder.name, folder / 'query.png', source)}")
    return QueryResult(profile, sol, history, source, folder)


def query_meta(profile: Profile, sol: ReducedSolution, source: str, modes: int) -> dict:
    """What a query's ``meta.json`` records: where the answer is from and why."""
    est = sol.estimate
    return {"profile": {"name": profile.name, "family": profile.family, "A0": profile.A0},
            "source": source, "converged": sol.all_converged, "modes": modes,
            "rom_wall_s": sol.wall_s,
            "estimate": None if est is None else est.as_dict()}


def plot_history(h: History, name: str, path: Path, source: str = "rom") -> Path:
    """Force and the RoIs' ε1 and p against time, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), constrained_layout=True)
    axes[0].plot(h.times, h.force, color="k")
    who = "reduced model" if source == "rom" else "FE"
    axes[0].set(xlabel="time t (s)", ylabel="force (N)", title=f"{name}: force ({who})")
    for r in ROI_NAMES:
        axes[1].plot(h.times, h[f"{r}_e1"], label=r)
        axes[2].plot(h.times, h[f"{r}_p"], label=r)
    axes[1].set(xlabel="time t (s)", ylabel="ε1 (-)", title="max principal strain at RoIs")
    axes[2].set(xlabel="time t (s)", ylabel="p (N/cm²)", title="pressure at RoIs")
    axes[2].legend(title="RoI")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def verify_against_fe(fom: MuscleModel, profile: Profile, sol: ReducedSolution,
                      fe=None) -> dict:
    """The FE on the same profile (``fe``: already run), and the worst error of each target
    quantity of the reduced answer."""
    from rom.reduction.snapshots import fe_snapshots

    fe = fe_snapshots(fom, profile) if fe is None else fe
    worst = summary(output_errors(sol.history, fe.history))
    log.info(f"wall: FE {fe.wall_s:.1f} s, reduced {sol.wall_s:.2f} s (both with "
             f"compilation; `pennate bench rom` is where speed is measured)")
    return {q: worst[q] for q in TARGETS}
