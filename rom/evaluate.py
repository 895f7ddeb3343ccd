"""The reduced model's part of ``pennate reproduce``: train, predict every profile, time it,
cross-validate. Resumable: every output records the model it came from and is skipped when
it is up to date.

Under ``OUT/rom``:

- ``rom.npz``: the reduced model trained on the configuration's ``[rom] training`` profiles;
- ``<profile>/timeseries.csv`` (the FE's columns and grid) and ``meta.json``: its prediction of
  each profile with FE results, ``held_out`` when the profile is not in the training set;
- ``cv/<profile>/``: leave-one-out cross-validation, each profile predicted by a reduced model
  trained on all the others (:class:`sklearn.model_selection.LeaveOneOut`);
- ``speed.json``: the FE and the reduced model on the same profile, timed in the same run.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np
from sklearn.model_selection import LeaveOneOut

from fullfe.io import read_columns, read_json, write_json
from fullfe.model import build_model
from fullfe.profiles import PROFILE_NAMES

from .cli_ops import (
    fe_results,
    fit,
    require_converged,
    rom_path,
    rom_settings,
    write_timeseries,
)
from .errors import TARGETS, output_errors, summary
from .io import load_reductor, read_meta, save_reductor
from .snapshots import HELD_OUT_PROFILE, fe_snapshots

CV_BUCKET = 32
"""The folds' evaluated elements are padded to a multiple of this, so they share compilations."""


def settings_key(fom, settings: dict, training) -> str:
    """What a trained reduced model depends on: the FE configuration, the ``[rom]`` settings
    and the training profiles."""
    blob = json.dumps([fom.hash, settings, list(training)], sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def file_id(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def write_prediction(folder: Path, res: dict, meta: dict) -> None:
    """A reduced-model history as the FE writes one (``timeseries.csv``) plus ``meta.json``;
    the meta last, so a folder with a meta is complete."""
    write_timeseries(folder / "timeseries.csv", res)
    write_json(folder / "meta.json", meta)


def _up_to_date(folder: Path, key: str, value: str) -> bool:
    meta = read_json(folder / "meta.json") or {}
    return meta.get(key) == value and (folder / "timeseries.csv").is_file()


def _solve(model, name: str) -> dict:
    return require_converged(model.solve(name), name)


def _train(fom, snaps, settings, log):
    return fit(fom, snaps, modes=int(settings["modes"]), ecsw_rtol=float(settings["ecsw_rtol"]),
               normalize=bool(settings["normalize"]), log=log)


def rom_stage(out: Path, cfg: dict, log=print, cv: bool = True) -> dict:
    """Train (unless up to date), predict every FE profile, time, cross-validate; returns
    headline numbers: ``held_out_worst`` and ``cv_worst`` (quantity -> worst error),
    ``speedup``, ``paths``."""
    out = Path(out)
    fom = build_model(cfg)
    settings = rom_settings(cfg)
    names = [n for n in PROFILE_NAMES if (out / "fe" / n / "snapshots.npz").is_file()]
    if not names:
        raise ValueError(f"no FE results under {out / 'fe'}: run `pennate fe --out {out}`")
    training = [n for n in settings["training"] if n in names]
    if len(training) < len(settings["training"]):
        missing = sorted(set(settings["training"]) - set(names))
        raise ValueError(f"the training profiles {missing} have no FE results under "
                         f"{out / 'fe'}")
    snaps = dict(zip(names, fe_results(fom, out, names), strict=True))
    path = rom_path(out)
    key = settings_key(fom, settings, training)
    if path.is_file() and read_meta(path).get("settings_key") == key:
        log(f"reduced model {path} is up to date")
    else:
        log(f"training the reduced model on {', '.join(training)}")
        reductor, meta = _train(fom, [snaps[n] for n in training], settings, log)
        path.parent.mkdir(parents=True, exist_ok=True)
        save_reductor(path, reductor, settings_key=key, **meta)
    rid = file_id(path)
    reductor = load_reductor(path, fom)
    info = read_meta(path)
    model = reductor.reduce()
    errors, first = {}, None
    t0 = time.perf_counter()
    for k, name in enumerate(names):
        folder = out / "rom" / name
        if not _up_to_date(folder, "rom_id", rid):
            t1 = time.perf_counter()
            res = _solve(model, name)
            first = time.perf_counter() - t1 if first is None else first
            write_prediction(folder, res, {
                "profile": {"name": name}, "held_out": name not in training,
                "wall_s": res["wall_s"], "modes": info["n_modes"],
                "sampled": info["n_sampled"], "iterations": int(res["iterations"].sum()),
                "rom_id": rid})
        errors[name] = _errors(folder, snaps[name])
        log(f"  [{k + 1}/{len(names)}] reduced model on {name}: force error "
            f"{errors[name]['force']:.2%}  ({time.perf_counter() - t0:.0f} s elapsed)")
    speed = _speed(out, fom, model, names, rid, first, log)
    cv_errors = _cross_validate(out, fom, snaps, settings, log) if cv else {}
    held = [n for n in names if n not in training]
    return {"held_out_worst": _worst(errors, held), "cv_worst": _worst(cv_errors, names)
            if cv_errors else None, "speedup": speed.get("speedup"), "rom": str(path)}


def _errors(folder: Path, snap) -> dict:
    """Worst error per quantity of the prediction in ``folder`` against the FE ``snap``."""
    return summary(output_errors(read_columns(folder / "timeseries.csv"), snap.series))


def _worst(errors: dict, names) -> dict | None:
    names = [n for n in names if n in errors]
    if not names:
        return None
    return {q: max(errors[n][q] for n in names) for q in TARGETS}


def _speed(out: Path, fom, model, names, rid: str, first: float | None, log) -> dict:
    """FE and reduced model on the same profile, one after the other in this process;
    ``first``: the wall time of this process's first reduced solve (compilation or loading
    it from the disk cache, plus the solve)."""
    dest = out / "rom" / "speed.json"
    old = read_json(dest) or {}
    if old.get("rom_id") == rid:
        return old
    name = HELD_OUT_PROFILE if HELD_OUT_PROFILE in names else names[-1]
    log(f"timing the FE and the reduced model on {name}")
    fe_s = min(fe_snapshots(fom, name).wall_s for _ in range(2))  # the first loads kernels
    rom_s = min(model.solve(name)["wall_s"] for _ in range(3))
    speed = {"profile": name, "fe_s": float(fe_s), "rom_s": float(rom_s),
             "speedup": float(fe_s / rom_s), "rom_id": rid,
             "compile_s": None if first is None else float(first - rom_s)}
    write_json(dest, speed)
    log(f"  FE {fe_s:.2f} s, reduced {rom_s * 1e3:.0f} ms per profile: "
        f"{speed['speedup']:.0f}x")
    return speed


def _cross_validate(out: Path, fom, snaps: dict, settings: dict, log) -> dict:
    """Leave-one-out over the profiles with FE results: each predicted by a reduced model
    trained on all the others (same modes and ECSW tolerance)."""
    names = list(snaps)
    errors = {}
    t0 = time.perf_counter()
    for k, (train_idx, test_idx) in enumerate(LeaveOneOut().split(names)):
        name = names[test_idx[0]]
        training = [names[i] for i in train_idx]
        folder = out / "rom" / "cv" / name
        key = settings_key(fom, settings, training)
        if not _up_to_date(folder, "settings_key", key):
            reductor, meta = _train(fom, [snaps[n] for n in training], settings,
                                    log=lambda *a: None)
            res = _solve(reductor.reduce(bucket=CV_BUCKET), name)
            write_prediction(folder, res, {
                "profile": {"name": name}, "held_out": True, "training": training,
                "modes": meta["modes"], "sampled": int(np.count_nonzero(reductor.weights)),
                "ecsw_residual": meta["ecsw_residual"], "wall_s": res["wall_s"],
                "settings_key": key})
        errors[name] = _errors(folder, snaps[name])
        log(f"  cross-validation [{k + 1}/{len(names)}] {name} held out: force error "
            f"{errors[name]['force']:.2%}  ({time.perf_counter() - t0:.0f} s elapsed)")
    return errors
