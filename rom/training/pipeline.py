"""The reduced model's part of ``pennate reproduce``: train, predict every profile, time it,
cross-validate (and ``pennate rom train``: :func:`train`). Resumable: every output records
the model it came from and is skipped when it is up to date.

Under ``OUT/rom``:

- ``rom.npz``: the reduced model trained on the configuration's ``[rom] training`` profiles;
- ``<profile>/timeseries.csv`` (the FE's columns and grid) and ``meta.json``: its prediction of
  each profile with FE results, ``held_out`` when the profile is not in the training set;
- ``cv/<profile>/``: leave-one-out cross-validation, each profile predicted by a reduced model
  fitted on all the other profiles and the greedy's what-if histories;
- ``speed.json``: the FE and the reduced model on the same profile, timed in the same run.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
from pathlib import Path

from fullfe.base.clock import phase
from fullfe.base.io import read_json, write_json
from fullfe.base.layout import fe_folder, profile_folder, rom_file, rom_folder
from fullfe.base.progress import Progress
from fullfe.muscle.history import History
from fullfe.muscle.model import build_model
from fullfe.muscle.profiles import PROFILE_NAMES
from fullfe.runs.sweep import shutdown_pool
from rom.estimate.errors import TARGETS, output_errors, summary
from rom.reduced.model import require_converged
from rom.reduction.io import load_reductor, read_meta, save_reductor
from rom.reduction.reductor import null_indicator, point_sizes
from rom.reduction.settings import RomSettings
from rom.reduction.snapshots import fe_snapshots, load_snapshots
from rom.training.fit import fe_results, fit
from rom.training.greedy import BUCKET, add_pair, calibrate, calibration_runs, greedy

log = logging.getLogger(__name__)

TIMED_PROFILE = "NL10_A0.3"
"""The profile the FE and the reduced model are timed on (held out by default)."""


def settings_key(fom, settings: RomSettings, training) -> str:
    """What a trained reduced model depends on: the FE configuration, the ``[rom]`` settings
    and the training profiles."""
    blob = json.dumps([fom.hash, settings.as_dict(), list(training)], sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def file_id(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def write_prediction(folder: Path, history: History, meta: dict) -> None:
    """A reduced-model history as the FE writes one (``timeseries.csv``) plus ``meta.json``;
    the meta last, so a folder with a meta is complete."""
    history.to_csv(folder / "timeseries.csv")
    write_json(folder / "meta.json", meta)


def _up_to_date(folder: Path, key: str, value: str) -> bool:
    meta = read_json(folder / "meta.json") or {}
    return meta.get(key) == value and (folder / "timeseries.csv").is_file()


def _solve(model, name: str):
    return require_converged(model.solve(name), name)


def rom_stage(out: Path, cfg: dict, cv: bool = True, jobs: int | None = None,
              quiet=contextlib.nullcontext) -> dict:
    """Train (unless up to date), predict every FE profile, time, cross-validate; returns
    headline numbers: ``held_out_worst`` and ``cv_worst`` (quantity -> worst error),
    ``speedup``, ``rom`` (the model file). ``quiet``: a context manager the FE and the
    reduced model are timed in (one that pauses the job's other work)."""
    out = Path(out)
    fom = build_model(cfg)
    settings = RomSettings.from_config(cfg)
    names = [n for n in PROFILE_NAMES if (profile_folder(out, n) / "snapshots.npz").is_file()]
    if not names:
        raise ValueError(f"no FE results under {out / 'fe'}: run `pennate fe --out {out}`")
    missing = sorted(set(settings.training) - set(names))
    if missing:
        raise ValueError(f"the training profiles {missing} have no FE results under "
                         f"{out / 'fe'}")
    snaps = dict(zip(names, fe_results(fom, out, names), strict=True))
    path = rom_file(out)
    key = settings_key(fom, settings, settings.training)
    screened = None  # the sizes and modes this process screened (a compiled solve), if any
    forces = {}  # the training point forces of the histories fitted on: the folds reuse them
    if path.is_file() and read_meta(path).get("settings_key") == key:
        log.info(f"reduced model {path} is up to date")
    else:
        screened = train_and_calibrate(fom, out, settings, snaps, path, key, jobs=jobs,
                                       cache=forces)
    model = load_reductor(path, fom).reduce()
    training = read_meta(path).get("greedy", {}).get("training", list(settings.training))
    with phase("reduced model: the FE profiles predicted"):
        errors, first = _predict_all(out, model, snaps, training, path)
    with phase("reduced model: timed against the FE"), quiet():
        speed = _speed(out, fom, model, names, file_id(path), first)
    with phase("cross-validation"):
        cv_errors = (_cross_validate(out, fom, snaps, settings, training, model.reductor,
                                     file_id(path), screened, forces) if cv else {})
    held = [n for n in names if n not in training]
    return {"held_out_worst": _worst(errors, held), "cv_worst": _worst(cv_errors, names)
            if cv_errors else None, "speedup": speed.get("speedup"), "rom": str(path)}


def train(fom, out: Path, settings: RomSettings | None = None) -> Path:
    """What ``pennate rom train`` runs: the greedy training from the FE results under
    ``out/fe`` (the configuration's training profiles first), the error model calibrated on
    the other Table-4 results there, saved to ``out/rom/rom.npz``. ``settings`` default to
    the model configuration's ``[rom]``."""
    settings = settings or RomSettings.from_config(fom.cfg)
    found = [n for n in PROFILE_NAMES if (profile_folder(out, n) / "snapshots.npz").is_file()]
    names = list(dict.fromkeys([*settings.training, *found]))
    snaps = dict(zip(names, fe_results(fom, out, names), strict=True))
    path = rom_file(out)
    train_and_calibrate(fom, Path(out), settings, snaps, path,
                        settings_key(fom, settings, settings.training))
    return path


def train_and_calibrate(fom, out: Path, settings: RomSettings, snaps: dict, path: Path,
                        key: str, jobs: int | None = None,
                        cache: dict | None = None) -> tuple | None:
    """The greedy training (:func:`rom.training.greedy.greedy`), then the error model calibrated on
    its pairs and on the final model's held-out Table-4 profiles; saved to ``path``.
    ``jobs``: processes for the greedy's FE runs (None: one per run, up to the CPUs).
    ``cache``: the greedy's training point forces (by history), filled for a later fit.
    Returns the point-set sizes and the modes of its last screening (``at_least`` and
    ``modes`` for a model that should share that compiled solve), None without one."""
    log.info(f"training the reduced model: greedy over the what-if families, from "
             f"{', '.join(settings.training)}")
    reductor, meta, state = greedy(fom, out, settings, [snaps[n] for n in settings.training],
                                   cache=cache, jobs=jobs)
    meta["calibration_runs"] = calibration_runs(fom, out, settings, reductor, state, jobs=jobs)
    shutdown_pool()  # its FE runs are done: the warm workers' models go
    model = reductor.reduce()
    for name, snap in snaps.items():
        if name not in settings.training:
            add_pair(state, model.solve(name), snap, name)
    calibrate(reductor, state, meta)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_reductor(path, reductor, settings_key=key, **meta)
    log.info(f"error model calibrated on {len(state.names)} histories the model was not "
             f"trained on; saved {path}")
    return None if state.sizes is None else (state.sizes, state.modes)


def _predict_all(out: Path, model, snaps: dict, training: list[str], path: Path):
    """The default model's prediction of every profile with FE results (skipped when up to
    date): ``(errors by profile, (profile, wall time) of this process's first solve or
    None)``."""
    rid, info = file_id(path), read_meta(path)
    errors, first = {}, None
    with Progress(len(snaps), "reduced model") as bar:
        for name, snap in snaps.items():
            folder = rom_folder(out, name)
            if not _up_to_date(folder, "rom_id", rid):
                sol = _solve(model, name)
                first = (name, sol.wall_s) if first is None else first
                write_prediction(folder, sol.history, {
                    "profile": {"name": name}, "held_out": name not in training,
                    "estimate": None if sol.estimate is None else sol.estimate.as_dict(),
                    "wall_s": sol.wall_s, "modes": info["n_modes"],
                    "points": info["n_points"], "iterations": int(sol.iterations.sum()),
                    "rom_id": rid})
            errors[name] = _errors(folder, snap)
            bar.advance(f"{name}: force error {errors[name]['force']:.2%}")
    return errors, first


def _errors(folder: Path, snap) -> dict:
    """Worst error per quantity of the prediction in ``folder`` against the FE ``snap``."""
    return summary(output_errors(History.from_csv(folder / "timeseries.csv"), snap.history))


def _worst(errors: dict, names) -> dict | None:
    names = [n for n in names if n in errors]
    if not names:
        return None
    return {q: max(errors[n][q] for n in names) for q in TARGETS}


def _speed(out: Path, fom, model, names, rid: str, first: float | None) -> dict:
    """FE and reduced model on the same profile, one after the other in this process;
    ``first``: ``(profile, wall time)`` of this process's first reduced solve (compilation or
    loading it from the disk cache, plus the solve): ``compile_s`` is that wall time less the
    best of two warm solves of the same profile, 0 where the solve was compiled before in this
    process (the difference is then noise around zero)."""
    dest = rom_folder(out) / "speed.json"
    old = read_json(dest) or {}
    if old.get("rom_id") == rid:
        return old
    name = TIMED_PROFILE if TIMED_PROFILE in names else names[-1]
    log.info(f"timing the FE and the reduced model on {name}")
    fe_s = min(fe_snapshots(fom, name).wall_s for _ in range(2))  # the first loads kernels
    rom_s = min(model.solve(name).wall_s for _ in range(3))
    speed = {"profile": name, "fe_s": float(fe_s), "rom_s": float(rom_s),
             "speedup": float(fe_s / rom_s), "rom_id": rid,
             "compile_s": None if first is None else compile_seconds(model, *first)}
    write_json(dest, speed)
    log.info(f"  FE {fe_s:.2f} s, reduced {rom_s * 1e3:.0f} ms per profile: "
             f"{speed['speedup']:.0f}x")
    return speed


def compile_seconds(model, name: str, first_s: float) -> float:
    """What compiling (or loading the compiled solve) added to the first solve of ``name``,
    which took ``first_s``: that less the best of two warm solves of it, never below 0."""
    warm = min(model.solve(name).wall_s for _ in range(2))
    return max(0.0, float(first_s - warm))


def _cross_validate(out: Path, fom, snaps: dict, settings: RomSettings, training: list[str],
                    full, full_id: str, screened: tuple | None = None,
                    cache: dict | None = None) -> dict:
    """Leave-one-out over the Table-4 profiles with FE results: each predicted by a reduced
    model fitted, with the default settings, on all the other profiles and on the greedy's
    what-if histories (those of the training set that are not Table-4 profiles); the error
    model is not refitted. The folds share the training point forces (computed once per
    history), one compilation (bucket padding), and skip the indicator's cubature: a fold is
    scored on its prediction alone. A fold's cubature picks from the points of the full
    model ``full`` (Newton's and the indicator's; ``full_id``: its file's id), its own
    weights fitted to its own training (every point where those cannot reach the
    tolerance): its Gram over those points alone is a small part of one over every point.
    ``screened``: the point-set sizes and the modes of the training's last screening in
    this process; the folds then pad to them, with an indicator of weight-0 points alone
    (:func:`~rom.reduction.reductor.null_indicator`), and run that screening's compiled
    solve instead of compiling their own (where a fold's points and modes fit). ``cache``:
    training point forces already computed (the greedy's, by history), reused and added to."""
    names = list(snaps)
    greedy_dir = fe_folder(rom_folder(out, "greedy"))
    what_if = [n for n in training if n not in snaps]
    pool = {**snaps, **{n: load_snapshots(greedy_dir / n) for n in what_if}}
    errors, cache = {}, {} if cache is None else cache
    sizes, modes = screened if screened is not None else (None, None)
    candidates = full.weights > 0
    if full.indicator is not None:
        candidates = candidates | (full.indicator[1] > 0)
    with Progress(len(names), "cross-validation") as bar:
        for name in names:
            folder = rom_folder(out, "cv") / name
            rest = [n for n in names if n != name] + what_if
            key = settings_key(fom, settings, [*rest, f"candidates of {full_id}"])
            if not _up_to_date(folder, "settings_key", key):
                reductor, meta = fit(fom, [pool[n] for n in rest], settings, quiet=True,
                                     cache=cache, indicator=False, candidates=candidates)
                if screened is not None and full.indicator is not None:
                    reductor.indicator = null_indicator(full)  # the screenings' shapes
                model = reductor.reduce(bucket=BUCKET, at_least=sizes, modes=modes)
                sizes = point_sizes(model.op)  # the next fold shares its compilation if it fits
                sol = _solve(model, name)
                write_prediction(folder, sol.history, {
                    "profile": {"name": name}, "held_out": True, "training": rest,
                    "modes": meta["modes"], "points": reductor.n_points,
                    "cubature_residual": meta["cubature_residual"], "wall_s": sol.wall_s,
                    "settings_key": key})
            errors[name] = _errors(folder, snaps[name])
            bar.advance(f"{name} held out: force error {errors[name]['force']:.2%}")
    return errors
