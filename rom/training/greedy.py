r"""Training that covers the what-if families: a weak greedy over candidate histories.

As pyMOR's ``weak_greedy`` and libROM's ``GreedySampler``: start from the configuration's
training profiles (Table 4), then, per iteration,

1. fit the reduced model (POD, Newton's cubature and the indicator's, :func:`rom.training.fit.fit`;
   the training states of histories seen before are reused);
2. screen every candidate with it: its indicator, through the error model calibrated on the
   iterations so far (before there is one, the raw indicator);
3. run the FE on the worst ``greedy_per_iteration`` candidates (in parallel), and record,
   for each, the indicator against its true error (the error model's calibration data: a
   history the model was not trained on);
4. add their snapshots to the training set,

until every candidate's upper error bound is within its target, or the budget of FE runs
(``[rom] greedy_budget``) is spent. The candidates (:func:`candidate_specs`) are histories of
the random family and a grid of the named families (``fullfe/muscle/families.py``), disjoint from
the validation set (:func:`validation_specs`). Each iteration is logged: the candidate, its
score, its true error.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fullfe.base.clock import phase
from fullfe.base.layout import profile_folder, rom_folder
from fullfe.base.progress import Progress
from fullfe.muscle.lengths import contraction_length, get_length, split_contraction
from fullfe.muscle.profiles import get_profile
from fullfe.runs.run import is_complete, run_name
from fullfe.runs.sweep import run_sweep
from rom.estimate.calibration import (
    FILL,
    MIN_HISTORIES,
    REGRESSIONS,
    ErrorModel,
    space_filling,
)
from rom.estimate.envelope import beyond, length_beyond
from rom.estimate.errors import output_errors, summary
from rom.estimate.indicator import FEATURES, vector
from rom.estimate.trust import GROUP_TARGETS, GROUPS
from rom.reduction.reductor import point_sizes
from rom.reduction.settings import RomSettings
from rom.reduction.snapshots import Snapshots, load_snapshots
from rom.training.fit import fit

log = logging.getLogger(__name__)

FAMILY_CANDIDATES = (
    "power:A0=0.9,n=3", "power:A0=0.5,n=0.5", "step:A0=0.7,onset=0.2,rise=0.05",
    "step:A0=0.3,onset=0.6,rise=0.1", "step:A0=0.04,onset=0.1,rise=0.2",
    "rhr:A0=0.9,ramp=0.15,hold=0.3,release=0.15", "rhr:A0=0.4,ramp=0.4,hold=0.2,release=0.3",
    "risefall:A0=0.8,peak=0.3", "risefall:A0=0.2,peak=0.7", "pulses:A0=0.6,n=2",
    "pulses:A0=0.9,n=4,duty=0.3", "pulses:A0=0.1,n=6,duty=0.6")
"""The named families' candidates: fast and slow, early and late, low and high levels."""
FAMILY_VALIDATION = (
    "power:A0=0.7,n=2", "power:A0=0.3,n=5", "step:A0=0.5,onset=0.4,rise=0.08",
    "step:A0=0.9,onset=0.05,rise=0.3", "step:A0=0.02,onset=0.3,rise=0.1",
    "rhr:A0=0.6,ramp=0.25,hold=0.35,release=0.25", "risefall:A0=0.6,peak=0.5",
    "risefall:A0=1.0,peak=0.25", "pulses:A0=0.5,n=3", "pulses:A0=0.25,n=5,duty=0.4")
"""The named families' validation histories (other parameter values than the candidates)."""
BEYOND_VALIDATION = ("sine:A0=0.4,f=2", "sine:A0=0.8,f=4", "sine:A0=0.3,f=8",
                     "sine:A0=0.6,f=12")
"""Validation histories of a family no candidate comes from, oscillating (slow to fast: the
faster ones beyond the training's reversals or rate)."""
BUCKET = 32
"""The iterations' point sets are padded to a multiple of this: they share compilations."""
HEADROOM = 1.25
"""A screening that compiles anyway (the first) pads its point sets to this multiple of its
own (times the ratio of the modes it pads to to its own: with six histories the POD keeps
39 modes, with eight the full 50), so that the next iterations' (which the histories they
add make larger) share its compilation (about 20 s). Measured on the default model, per
group (belly, tendon), bucketed, from the second screening to the third: Newton's sets
(224, 160) -> (224, 192), the indicator's (256, 192) -> (256, 192)."""
CANDIDATE_SEEDS = 1000  # random-family seeds of the candidates start here
VALIDATION_SEEDS = 1  # ... and of the validation set here (1, 2, ...)


def candidate_specs(n: int) -> list[str]:
    """``n`` candidates: the named families' grid, then random histories (seeds from 1000)."""
    fam = list(FAMILY_CANDIDATES[:n])
    return fam + [f"random:seed={CANDIDATE_SEEDS + i}" for i in range(n - len(fam))]


def validation_specs(n: int = 40, beyond: bool = False) -> list[str]:
    """``n`` validation histories, none a candidate: the named families' own, then random
    histories with seeds 1, 2, ...; ``beyond``: and the oscillating ones of a family the
    candidates do not include (:data:`BEYOND_VALIDATION`)."""
    fam = list(FAMILY_VALIDATION[:n])
    out = fam + [f"random:seed={VALIDATION_SEEDS + i}" for i in range(n - len(fam))]
    return out + list(BEYOND_VALIDATION) * beyond


@dataclass
class GreedyState:
    """What the greedy accumulates: the training histories and the calibration pairs."""

    train: list[Snapshots]
    X: list[np.ndarray] = field(default_factory=list)  # features of the screened FE runs
    E: list[np.ndarray] = field(default_factory=list)  # their true errors per group
    names: list[str] = field(default_factory=list)
    log: list[dict] = field(default_factory=list)
    sizes: tuple | None = None  # the point-set sizes screened last (shared compilations)
    modes: int | None = None  # ... and the number of modes
    cap: int | None = None  # the settings' modes: a screening pads its basis to as many


def group_errors(approx, ref) -> np.ndarray:
    """The worst error of each group of :data:`rom.estimate.trust.GROUPS`."""
    worst = summary(output_errors(approx, ref))
    return np.array([max(worst[q] for q in qs) for qs in GROUPS.values()])


FORCE_FLOOR = 1e-9
"""N: the FE's absolute residual floor. A history whose force never exceeds it (no
activation: a random history can stay at zero) has no relative error to learn from."""


def informative(snap: Snapshots) -> bool:
    """Whether an FE history can calibrate the error model: it has a force to be off by."""
    return bool(np.max(np.abs(snap.history.force)) > FORCE_FLOOR)


def _score(sol, model: ErrorModel | None) -> float:
    """How far a screened answer may be off, relative to its targets (> 1: beyond them), by
    the indicator regression's bound (:meth:`~rom.estimate.calibration.ErrorModel.indicator_upper`:
    what more training can lower; the history regression's cannot be). Without an error
    model, the raw indicator (its largest term, scaled so that 1e-3 ~ 1). An activation that
    stays at zero scores 0: isometric, its answer is the rest state, exactly; under a length
    history, a passive stretch or (shortening) a complex in compression, where a real tendon
    goes slack and the model is not meant to answer (fullfe/MODEL.md): such a history is
    neither trained nor calibrated on."""
    if not np.any(sol.history.activation > 0):
        return 0.0
    if not sol.all_converged or sol.estimate is None or not sol.estimate.indicators:
        return np.inf
    if model is None:
        f = sol.estimate.indicators
        return 10.0 ** max(f["log_hyper"], f["log_basis"]) / 1e-3
    upper = model.indicator_upper(vector(sol.estimate.indicators))  # what training lowers
    return max(upper[g] / GROUP_TARGETS[g] for g in GROUPS)


def below_calibration(sol, model: ErrorModel) -> list[str]:
    """The indicators of the screened answer ``sol`` that lie below every calibration
    pair's: there the error model's score is extrapolation (the greedy's first models can be
    far worse than its last, so their pairs can all lie above what the last one shows), and
    a score within the targets is no reason to stop."""
    x = vector(sol.estimate.indicators)
    out = []
    for f in ("log_hyper", "log_basis"):
        low = float(np.min(model.X[:, model.features.index(f)]))
        if x[FEATURES.index(f)] < low:
            out.append(f"{f} {x[FEATURES.index(f)]:.2f} < the calibration's {low:.2f}")
    return out


def error_model(state: GreedyState, regressions=REGRESSIONS, only=None) -> ErrorModel | None:
    """The error model of the calibration pairs so far (``only``: of the histories of these
    names alone), with ``regressions``; None with fewer than
    :data:`~rom.estimate.calibration.MIN_HISTORIES`."""
    keep = [i for i, n in enumerate(state.names) if only is None or n in only]
    if len(keep) < MIN_HISTORIES:
        return None
    return ErrorModel.fit(np.stack([state.X[i] for i in keep]),
                          np.stack([state.E[i] for i in keep]), regressions)


def calibrate(reductor, state: GreedyState, meta: dict, regressions=REGRESSIONS,
              only=None) -> None:
    """Attach the error model of the calibration pairs (``only``: of these histories alone;
    ``regressions``: as :meth:`~rom.estimate.calibration.ErrorModel.fit`'s) to ``reductor``
    and record its histories and conformal quantiles in ``meta``; with too few pairs, none
    (every answer untrusted: a warning says so)."""
    reductor.error_model = error_model(state, regressions, only)
    names = [n for n in state.names if only is None or n in only]
    if reductor.error_model is None:
        log.warning(f"only {len(names)} histories to calibrate the error model on (at least "
                    f"{MIN_HISTORIES}): no error estimates, every answer will be untrusted")
        return
    meta["calibration"] = {"histories": names, "delta_log10": [
        dict(zip(GROUPS, row, strict=True)) for row in reductor.error_model.delta.tolist()]}


def greedy(fom, out: Path, settings: RomSettings, seed: list[Snapshots],
           cache: dict | None = None, jobs: int | None = None, pool: list[str] | None = None,
           where: str = "greedy", extrapolated_stop: bool = True):
    """Run the weak greedy; returns ``(reductor, meta, state)``, the reductor of the final
    training set with its error model attached. ``jobs``: processes for an iteration's FE
    runs (None: one per run, up to the CPUs; 1: in this process). ``pool``: the candidates
    (default :func:`candidate_specs`; contraction specs ``'<activation>+<length>'`` move the
    grip), their FE runs under ``out/rom/<where>``. ``extrapolated_stop=False``: no stop on
    scores the error model extrapolates (:func:`below_calibration`); the main job's greedy
    keeps it (its model and Table-4 figures as they were: there its pairs lie within 0.1
    decade of the last candidates', and the four FE runs going on added were within p 1.1 %),
    the model of length histories' does not (its first pairs lay far above its last model)."""
    state, cache = GreedyState(list(seed), cap=settings.modes), {} if cache is None else cache
    pool = list(candidate_specs(settings.greedy_candidates) if pool is None else pool)
    spent = 0
    while True:
        with phase("greedy: POD and cubature fits"):
            reductor, meta = fit(fom, state.train, settings, quiet=True, cache=cache)
        reductor.error_model = error_model(state)
        reductor.envelope = meta["envelope"]
        if spent >= settings.greedy_budget or not pool:
            break
        sols, scores = _screen(reductor, pool, f"greedy screening ({len(state.train)} "
                                               f"histories)", state)
        worst = sorted(pool, key=lambda s: -scores[s])
        k = min(settings.greedy_per_iteration, settings.greedy_budget - spent)
        if reductor.error_model is not None and scores[worst[0]] <= 1.0:
            below = ([] if extrapolated_stop else
                     below_calibration(sols[worst[0]], reductor.error_model))
            if not below:
                log.info(f"greedy: every candidate within its targets (worst {worst[0]}: "
                         f"{scores[worst[0]]:.2f} of its bound): done")
                break
            log.info(f"greedy: every candidate within its targets by an error model that "
                     f"extrapolates (worst {worst[0]}: {scores[worst[0]]:.2f} of its bound; "
                     f"{', '.join(below)}): going on")
        picks = worst[:k]
        _add(fom, rom_folder(out, where), state, picks, sols, scores, jobs)
        pool = [s for s in pool if s not in picks]
        spent += len(picks)
    meta["greedy"] = {"fe_runs": spent, "training": [s.name for s in state.train],
                      "iterations": state.log}
    return reductor, meta, state


def add_pair(state: GreedyState, sol, snap: Snapshots, name: str) -> bool:
    """Record the calibration pair (indicator features, true errors) of the reduced answer
    ``sol`` against the FE's ``snap``, when it has both and the history is informative."""
    if not (sol.all_converged and sol.estimate is not None and sol.estimate.indicators
            and informative(snap)):
        return False
    state.X.append(vector(sol.estimate.indicators))
    state.E.append(group_errors(sol.history, snap.history))
    state.names.append(name)
    return True


def calibration_runs(fom, out: Path, settings: RomSettings, reductor, state: GreedyState,
                     jobs: int | None = None, pool: list[str] | None = None,
                     where: str = "calibration", fill=FILL, alone: bool = False) -> list[str]:
    """FE runs of ``[rom] calibration_runs`` candidates the greedy did not run, picked to fill
    the error model's feature space (:func:`rom.estimate.calibration.space_filling`, from the pairs
    the greedy has) among those inside the training envelope that converged and activate:
    pairs for the error model only, never trained on, of the final model itself (the
    greedy's pairs come from its earlier iterations). So the calibration histories are
    spread like the histories a user asks about, not the worst of them, and no near-tie of
    scores decides the picks. Written under ``out/rom/calibration``; returns the histories
    added (``pool``, ``where``: as :func:`greedy`'s). ``fill``: the features the picks
    spread over; ``alone``: spread among themselves, not from the greedy's pairs (an error
    model calibrated on these runs alone)."""
    done = {e["candidate"] for e in state.log}
    pool = candidate_specs(settings.greedy_candidates) if pool is None else pool
    pool = [s for s in pool if s not in done]
    if not settings.calibration_runs or not pool:
        return []
    sols, scores = _screen(reductor, pool, "calibration screening", state)
    env = getattr(reductor, "envelope", {}) or {}
    usable = [s for s in pool if scores[s] > 0 and np.isfinite(scores[s])
              and not beyond(sols[s].history.activation, sols[s].history.times, env)
              and not length_beyond(contraction_length(s, sols[s].history.times),
                                    sols[s].history.times,
                                    env)]
    if not usable:
        return []
    existing = (np.stack(state.X) if state.X and not alone
                else np.empty((0, len(FEATURES))))
    X = np.stack([vector(sols[s].estimate.indicators) for s in usable])
    picks = [usable[i] for i in space_filling(existing, X, settings.calibration_runs, fill)]
    added = []
    for spec, name, snap in fe_runs(fom, rom_folder(out, where), picks, jobs, "calibration"):
        if add_pair(state, sols[spec], snap, name):
            added.append(name)
            log.info(f"calibration: {spec}: score {scores[spec]:.3g}, true error " + ", ".join(
                f"{g} {e:.2%}" for g, e in zip(GROUPS, state.E[-1], strict=True)))
    return added


def screen_modes(reductor, state: GreedyState) -> int:
    """The modes a screening by ``reductor`` pads its basis to: the settings' (the greedy's
    later bases have as many: its first, of fewer histories, may have fewer), or its own
    where it has more or the settings fix none."""
    return max(reductor.basis.shape[1], state.cap or 0)


def screen_sizes(reductor, state: GreedyState) -> tuple:
    """The point-set sizes a screening by ``reductor`` pads to (``at_least``): those screened
    before when it pads to as many modes (they share a compilation while it fits), else (a
    compilation anyway) :data:`HEADROOM` times its own, and times the ratio of the modes it
    pads to to its own (a cubature's points grow with the modes it integrates), so that the
    next screenings fit."""
    modes = screen_modes(reductor, state)
    if state.sizes is not None and state.modes == modes:
        return state.sizes
    own = point_sizes(reductor.operator(0.0, bucket=BUCKET))
    grow = HEADROOM * modes / reductor.basis.shape[1]
    return tuple(tuple(int(np.ceil(grow * n)) for n in part) for part in own)


def _screen(reductor, pool: list[str], label: str, state: GreedyState
            ) -> tuple[dict, dict]:
    """Every candidate of ``pool`` solved by ``reductor``'s model, its basis padded to
    :func:`screen_modes` and its point sets to :func:`screen_sizes` (one compilation while
    they fit): ``(solutions, scores)``."""
    model = reductor.reduce(bucket=BUCKET, at_least=screen_sizes(reductor, state),
                            modes=screen_modes(reductor, state))
    state.sizes, state.modes = point_sizes(model.op), model.n_modes
    log.info(f"{label}: {reductor.basis.shape[1]} modes (padded to {state.modes}), "
             f"{reductor.n_points} cubature points (per group padded to {state.sizes[0]}; "
             f"the indicator's {state.sizes[1]})")
    with Progress(len(pool), label) as bar, phase(f"{label.split()[0]}: screenings"):
        solved = model.solve_many(pool, done=lambda i, sol: bar.advance())
    sols = dict(zip(pool, solved, strict=True))
    return sols, {spec: _score(sol, reductor.error_model) for spec, sol in sols.items()}


def fe_runs(fom, base: Path, picks: list[str], jobs: int | None, what: str) -> list:
    """The FE of the ``picks`` (profiles or contraction specs), run in parallel under
    ``base``: ``(spec, name, snapshots)`` of each that ran (a failure is logged and left
    out)."""
    if not picks:
        return []
    T = float(fom.cfg["time"]["duration"])
    split = [split_contraction(p) for p in picks]
    profiles = [get_profile(a, duration=T) for a, _ in split]
    lengths = [None if ln is None else get_length(ln, duration=T) for _, ln in split]
    names = [run_name(p, ln) for p, ln in zip(profiles, lengths, strict=True)]
    with phase(f"{what}: FE runs"):
        failures = run_sweep(profiles, fom.cfg, base, jobs=min(len(profiles), jobs or len(
            os.sched_getaffinity(0))), length=lengths)
    failed = {f["profile"]["name"] for f in failures}  # a profile's name, not its run's
    runs = []
    for spec, prof, name, length in zip(picks, profiles, names, lengths, strict=True):
        folder = profile_folder(base, name)
        if prof.name in failed and not is_complete(folder, fom.hash, prof, None, length):
            log.warning(f"{what}: the FE failed on {spec}: left out")
        else:
            runs.append((spec, name, load_snapshots(folder)))
    return runs


def _add(fom, base: Path, state: GreedyState, picks, sols, scores, jobs: int | None) -> None:
    """FE runs of the picked candidates (in parallel, under ``base``), their calibration
    pairs and their snapshots."""
    for spec, name, snap in fe_runs(fom, base, picks, jobs, "greedy"):
        sol = sols[spec]
        true = group_errors(sol.history, snap.history) if sol.all_converged else None
        if true is not None:
            add_pair(state, sol, snap, name)
        state.train.append(snap)
        entry = {"candidate": spec, "score": float(scores[spec]),
                 "true": None if true is None else dict(zip(GROUPS, true.tolist(), strict=True))}
        state.log.append(entry)
        said = ("(the reduced model did not converge)" if true is None else
                ", ".join(f"{g} {e:.2%}" for g, e in zip(GROUPS, true, strict=True)))
        log.info(f"greedy: {spec}: score {scores[spec]:.3g}, true error {said}")
