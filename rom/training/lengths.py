"""The reduced model of contractions that shorten and lengthen: trained on activation and
length histories together (what ``pennate rom train --lengths`` runs).

The main job's model (``OUT/rom/rom.npz``) is trained on isometric contractions; its answer to
a length history is never trusted. This one moves the grip through the lifting
(:class:`rom.reduction.reductor.GalerkinReductor`'s ``lifted``), and its basis, cubature,
greedy, envelope and error model all see length histories:

1. the seeds: the configuration's ``[rom] training`` profiles, isometric and each under one
   of :data:`SEED_LENGTHS` (the study's three contractions, in turn), run under
   ``OUT/rom/lengths/fe``;
2. the weak greedy (:func:`rom.training.greedy.greedy`) over :func:`candidate_contractions`,
   the activation candidates each paired with a length candidate, with ``[rom]
   length_modes`` POD modes;
3. the ``[rom] length_calibration_runs`` calibration runs of further candidates, spread over
   :data:`LENGTH_FILL`, and the error model (:data:`LENGTH_REGRESSIONS`) of those alone: the
   final model's own answers (the greedy's pairs are of its earlier models, far worse on
   the length families the seeds lack, which a regression on the history cannot tell apart);
4. the validation (:func:`validate_lengths`): :func:`validation_contractions`, mixed histories
   none of whose activation or length is a candidate's, FE against the reduced answer.

Under ``OUT/rom/lengths``: ``rom.npz``, ``fe/`` (the seeds), ``greedy/`` and ``calibration/``
(their FE runs), ``validation/`` (``validation.csv``, ``summary.json``). Every FE run is
resumable; the model is retrained only when its settings or the FE configuration change.
"""

from __future__ import annotations

import logging
from pathlib import Path

from fullfe.base.layout import rom_folder
from fullfe.runs.sweep import shutdown_pool
from rom.reduction.io import load_reductor, read_meta, save_reductor
from rom.reduction.settings import RomSettings
from rom.training.greedy import (
    FAMILY_CANDIDATES,
    calibrate,
    calibration_runs,
    candidate_specs,
    fe_runs,
    greedy,
    validation_specs,
)
from rom.training.validate import validate

log = logging.getLogger(__name__)

FOLDER = "lengths"
SEED_LENGTHS = ("ramp:v=-0.1,onset=0.5", "ramp:v=0.5,onset=0.5", "sine:amp=0.05,f=2")
"""The seeds' length histories [choice]: ``pennate study nonisometric``'s shortening,
lengthening and work loop."""
LENGTH_CANDIDATES = (
    "ramp:v=-0.05,onset=0.2", "ramp:v=-0.1,onset=0.6", "ramp:v=0.25,onset=0.2",
    "ramp:v=1,onset=0.7", "ramphold:dL=0.3,onset=0.2,ramp=0.3",
    "ramphold:dL=-0.04,onset=0.4,ramp=0.2", "sine:amp=0.03,f=1", "sine:amp=0.05,f=3")
"""The greedy's length histories [choice]: slow shortening (faster shortening puts the
complex in compression at low activation, where a real tendon goes slack), lengthening up
to 1 cm/s, ramp-holds both ways and work loops of one to three cycles."""
LENGTH_VALIDATION = (
    "ramp:v=-0.08,onset=0.4", "ramp:v=0.4,onset=0.5", "ramp:v=0.8,onset=0.75",
    "ramphold:dL=0.2,onset=0.3,ramp=0.2", "ramphold:dL=-0.03,onset=0.3,ramp=0.3",
    "sine:amp=0.04,f=1.5", "sine:amp=0.02,f=2.5")
"""The validation's length histories: other parameter values than the candidates', inside
their range."""


LENGTH_REGRESSIONS = (("log_hyper", "log_basis", "log_rate"),
                      ("log_rate", "log_speed", "excursion"))
"""The error model's regressions [choice]: the indicator's, as the main model's, and the
history's, on the activation's largest rate and the grip's largest speed and excursion (what
the viscous and f_V errors grow with; :mod:`rom.estimate.calibration`)."""
LENGTH_FILL = ("log_hyper", "log_basis", "log_rate", "log_speed", "excursion")
"""The features the calibration runs are picked to fill [choice]: the indicator's, the
activation's rate and the grip's speed and excursion, so that every length family is
calibrated on."""


def _paired(activations: list[str], lengths: tuple[str, ...]) -> list[str]:
    """``'<activation>+<length>'`` specs, the lengths taken in turn."""
    return [f"{a}+{lengths[i % len(lengths)]}" for i, a in enumerate(activations)]


def candidate_contractions(n: int) -> list[str]:
    """``n`` greedy candidates: the activation candidates (:func:`candidate_specs`) each under
    a length candidate in turn, those of the named families twice (under two lengths), so
    that every length candidate meets fast and slow activations."""
    acts = candidate_specs(n)
    named = list(FAMILY_CANDIDATES[:n])
    return _paired(acts, LENGTH_CANDIDATES) + _paired(named, LENGTH_CANDIDATES[3:]
                                                      + LENGTH_CANDIDATES[:3])


def validation_contractions(n: int = 40) -> list[str]:
    """``n`` validation histories: the activation validation histories
    (:func:`validation_specs`) each under a validation length history in turn."""
    return _paired(validation_specs(n), LENGTH_VALIDATION)


def lengths_file(out: Path) -> Path:
    """``OUT/rom/lengths/rom.npz``."""
    return rom_folder(out, FOLDER) / "rom.npz"


def _key(fom, settings: RomSettings) -> str:
    from rom.training.pipeline import settings_key

    return settings_key(fom, settings, [*settings.training, "lengths", *SEED_LENGTHS,
                                        *LENGTH_CANDIDATES])


def _seeds(fom, out: Path, settings: RomSettings, jobs: int | None) -> list:
    """The isometric training profiles and each under a seed length, their FE runs under
    ``OUT/rom/lengths`` (resumable)."""
    iso = list(settings.training)
    mixed = _paired(iso, SEED_LENGTHS)
    base = rom_folder(out, FOLDER)
    return [snap for _, _, snap in fe_runs(fom, base, iso + mixed, jobs, "length seeds")]


def train_lengths(fom, out: Path, settings: RomSettings | None = None,
                  jobs: int | None = None) -> Path:
    """Train (unless up to date) and calibrate the model of length histories; returns its
    file (:func:`lengths_file`)."""
    settings = settings or RomSettings.from_config(fom.cfg)
    out, path = Path(out), lengths_file(out)
    key = _key(fom, settings)
    if path.is_file() and read_meta(path).get("settings_key") == key:
        log.info(f"reduced model of length histories {path} is up to date")
        return path
    seed = _seeds(fom, out, settings, jobs)
    if not seed:
        raise ValueError(f"the FE failed on every seed of the model of length histories "
                         f"(under {rom_folder(out, FOLDER) / 'fe'}): nothing to train on")
    pool = candidate_contractions(settings.greedy_candidates)
    log.info(f"training the reduced model of length histories: greedy over {len(pool)} "
             f"contractions, from {len(seed)} seeds")
    settings = settings.replace(modes=settings.length_modes,
                                greedy_budget=settings.length_greedy_budget,
                                greedy_per_iteration=settings.length_greedy_per_iteration)
    reductor, meta, state = greedy(fom, out, settings, seed, jobs=jobs, pool=pool,
                                   where=f"{FOLDER}/greedy", extrapolated_stop=False)
    settings = settings.replace(calibration_runs=settings.length_calibration_runs)
    runs = calibration_runs(fom, out, settings, reductor, state, jobs=jobs, pool=pool,
                            where=f"{FOLDER}/calibration", fill=LENGTH_FILL, alone=True)
    meta["calibration_runs"] = runs
    shutdown_pool()  # its FE runs are done: the warm workers' models go
    calibrate(reductor, state, meta, LENGTH_REGRESSIONS, only=set(runs))
    save_reductor(path, reductor, settings_key=key, **meta)
    calibrated = meta.get("calibration", {}).get("histories", [])
    log.info(f"saved {path}: {reductor.basis.shape[1]} modes, {reductor.n_points} points, "
             f"error model calibrated on {len(calibrated)} histories")
    return path


def validate_lengths(fom, out: Path, n: int = 40, jobs: int | None = None) -> dict:
    """The model of length histories against the FE on :func:`validation_contractions`:
    ``OUT/rom/lengths/validation/validation.csv`` and ``summary.json``
    (:func:`rom.training.validate.validate`); returns the summary."""
    model = load_reductor(lengths_file(out), fom).reduce()
    return validate(model, fom, out, jobs=jobs, specs=validation_contractions(n),
                    where=f"{FOLDER}/validation")


def summary_lines(path: Path, validation: dict) -> list[str]:
    """What ``pennate rom train --lengths`` prints: the model, and its validation."""
    meta = read_meta(path)
    g = meta.get("greedy", {})
    cal = meta.get("calibration", {}).get("histories", [])
    v = validation
    cover = ", ".join(f"{k} {b['coverage']:.0%}" for k, b in v["bounds"].items())
    return [f"reduced model of length histories: {path} ({meta['n_modes']} modes, "
            f"{meta['n_points']} cubature points; trained on {len(g.get('training', []))} "
            f"histories, {g.get('fe_runs', 0)} of them the greedy's; error model calibrated on "
            f"{len(cal)})",
            f"validation on {v['histories']} held-out mixed histories: {v['within']} within "
            f"targets, {v['misses']} misses (outside and trusted), {v['flagged']} flagged "
            f"({v['false_alarms']} of them within targets); bounds cover: {cover}",
            f"  per history: {path.parent / 'validation' / 'validation.csv'}"]
