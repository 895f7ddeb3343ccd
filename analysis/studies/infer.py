"""The force-inference study: which measurement estimates the force best, and where.

For every profile (the fifteen of Table 4 and the reduced model's validation histories, all
from the FE: never the reduced model's own outputs), every sensor set of
:data:`SENSOR_SETS` and every noise level of :data:`NOISE_LEVELS`, the FE's series are sampled
every :data:`EVERY`-th step with one seeded Gaussian noise draw, and the force is estimated
twice: by the physics-based inference (:mod:`rom.inference.force`, the noise level given) and by the
ridge baseline (:mod:`rom.inference.baseline`, trained on :data:`TRAINING_RUNS` reduced-model runs
of the random family with the same noise). Both are scored against the FE's force.

A second part asks where to measure: one strain (ε1) or one pressure sensor at each RoI
(:data:`ROI_SETS`), on the fifteen at the low noise level.

Writes ``OUT/infer_study/cases/<profile>.json`` and ``cases_roi/<profile>.json`` (resumable
per profile, atomically), ``cases.csv`` and ``cases_roi.csv`` (one row per case),
``summary.csv`` and ``summary_roi.csv`` (per sensor set, noise level and method: median,
90th percentile and worst error, and the band's coverage), and the figure
``infer_study.png`` (and ``.pdf``).
"""

from __future__ import annotations

import logging
import os
import zlib
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fullfe.base.io import read_json, write_csv, write_json
from fullfe.base.layout import fe_folder, rom_folder
from fullfe.muscle.history import ROI_NAMES, History

log = logging.getLogger(__name__)

STRAINS = tuple(f"{r}_{q}" for r in ROI_NAMES for q in ("e1", "e3", "gmax", "evol"))
PRESSURES = tuple(f"{r}_p" for r in ROI_NAMES)
SENSOR_SETS = {"e1 at D": ("D_e1",), "strains, all RoIs": STRAINS, "p at D": ("D_p",),
               "p, all RoIs": PRESSURES, "strains and p": STRAINS + PRESSURES}
"""The measurements compared: one MRI strain, all MRI strains, one pressure catheter, a
catheter at every RoI, everything. RoI D is the middle of the belly."""
NOISE_LEVELS = {"low": {"strain": 0.002, "p": 0.1}, "high": {"strain": 0.005, "p": 0.25}}
"""Standard deviations: strains (-) and pressure (N/cm²)."""
ROI_SETS = {f"{q} at {r}": (f"{r}_{q}",) for q in ("e1", "p") for r in ROI_NAMES}
"""Where to measure: one MRI strain or one catheter at each RoI (the fifteen, low noise)."""
EVERY = 2
"""Sample every second step of the model's grid (50 Hz for the default 100 steps over 1 s)."""
TRAINING_RUNS = 200
"""Reduced-model runs of the random family that train the baseline."""

CASE_KEYS = ("profile", "sensors", "noise", "method", "peak_force", "error", "rms", "coverage",
             "halfwidth", "trusted", "wall_s")


@dataclass(frozen=True)
class Part:
    """A part of the study: its sensor sets, noise levels, whether it runs on the fifteen
    Table-4 profiles only, and the folder of its case files."""

    sets: dict[str, tuple[str, ...]]
    levels: tuple[str, ...]
    table4_only: bool
    folder: str


PARTS = (Part(SENSOR_SETS, tuple(NOISE_LEVELS), False, "cases"),
         Part(ROI_SETS, ("low",), True, "cases_roi"))
"""Which measurement (every profile, both noise levels), and where (one sensor per RoI)."""


@dataclass(frozen=True)
class Case:
    """One measured profile: its name and the folder of its FE results."""

    name: str
    fe: Path


def cases(out: Path) -> list[Case]:
    """The fifteen under ``OUT/fe`` and the validation histories
    (:func:`rom.training.greedy.validation_specs`) under ``OUT/rom/validation/fe`` that exist (a
    clear error without the fifteen)."""
    from fullfe.muscle.profiles import PROFILE_NAMES, get_profile
    from rom.training.greedy import validation_specs

    names = [*PROFILE_NAMES, *(get_profile(s).name for s in validation_specs())]
    where = [fe_folder(out)] * len(PROFILE_NAMES) + [fe_folder(rom_folder(out, "validation"))] * (
        len(names) - len(PROFILE_NAMES))
    found = [Case(n, d / n) for n, d in zip(names, where, strict=True)
             if (d / n / "timeseries.csv").is_file()]
    if not any(c.name in PROFILE_NAMES for c in found):
        raise ValueError(f"no FE results under '{out}/fe': run `pennate reproduce --out {out}` "
                         f"first (and `pennate bench rom --validate` for the validation set)")
    return found


def score(force: np.ndarray, truth: History, lo=None, hi=None) -> dict:
    """The error of an estimated force against the FE's, relative to the FE's peak: worst
    and RMS; with a band, the share of instants it covers and its mean half-width."""
    peak = float(np.max(np.abs(truth.force)))
    d = force - truth.force
    rel = lambda x: float(x) / peak if peak > 0 else float("inf")  # noqa: E731 - no force
    out = {"error": rel(np.max(np.abs(d))), "rms": rel(np.sqrt(np.mean(d ** 2)))}
    if lo is not None:
        out["coverage"] = float(np.mean((truth.force >= lo) & (truth.force <= hi)))
        out["halfwidth"] = float(np.mean(hi - lo) / 2 / peak)
    return out


def _seed(profile: str, sensors: str, noise: str) -> list[int]:
    return [zlib.crc32(profile.encode()), zlib.crc32(sensors.encode()), zlib.crc32(noise.encode())]


_WORKER: dict = {}


def _init(rom_file: str, training: str, env: dict | None = None) -> None:
    """A worker: the reduced model, its inference and the trained baselines (one per sensor
    set and noise level)."""
    if env:
        os.environ.update(env)  # read when JAX first computes, after this
    from fullfe import enable_compilation_cache
    from rom.inference.baseline import RidgeBaseline
    from rom.inference.force import ForceInference
    from rom.reduction.io import load_rom

    enable_compilation_cache()
    model = load_rom(rom_file)
    hist = load_training(training)
    _WORKER.update(key=(rom_file, training), model=model, inference=ForceInference(model),
                   baselines={
        (s, n): RidgeBaseline(cols, NOISE_LEVELS[n]).fit(hist, seed=1)
        for part in PARTS for s, cols in part.sets.items() for n in part.levels})


def run_case(case: Case, folder: str, part: Part = PARTS[0]) -> list[dict]:
    """Every sensor set and noise level of ``part`` for one profile (in a worker); written to
    ``<part folder>/<profile>.json``."""
    from rom.inference.measurements import Measurements

    model, inference = _WORKER["model"], _WORKER["inference"]
    truth = History.from_csv(case.fe / "timeseries.csv")
    rows, series = [], {}
    for s, cols in part.sets.items():
        for n in part.levels:
            noise = NOISE_LEVELS[n]
            data = Measurements.from_history(truth, cols, case.name, EVERY, noise,
                                             np.random.default_rng(_seed(case.name, s, n)))
            res = inference.fit(data, noise)
            base = _WORKER["baselines"][(s, n)].predict(model.times, data)
            common = {"profile": case.name, "sensors": s, "noise": n}
            rows.append({**common, "method": "physics", "trusted": res.trusted,
                         "wall_s": res.wall_s,
                         **score(res.force, truth, res.force_lo, res.force_hi)})
            rows.append({**common, "method": "baseline", "trusted": "", "wall_s": "",
                         "coverage": "", "halfwidth": "", **score(base, truth)})
            series[f"{s}|{n}"] = {"force": res.force, "force_lo": res.force_lo,
                                  "force_hi": res.force_hi, "baseline": base}
    write_json(Path(folder) / part.folder / f"{case.name}.json",
               {"rows": rows, "times": model.times, "truth": truth.force, "series": series})
    return rows


def load_training(path: str | Path) -> list[History]:
    """The baseline's training histories from ``training.npz`` (plain arrays)."""
    from fullfe.muscle.history import ROI_COLUMNS

    with np.load(path, allow_pickle=False) as z:
        return [History(z["times"], z["activation"][i], z["force"][i],
                        {c: z[c][i] for c in ROI_COLUMNS}) for i in range(z["force"].shape[0])]


def training_file(model, rom_file: Path, folder: Path, n: int = TRAINING_RUNS) -> Path:
    """``folder/training.npz``: the reduced model's answers to the baseline's training
    histories, made once per reduced model (its file's digest is recorded)."""
    import hashlib

    from fullfe.base.io import write_npz
    from fullfe.base.progress import Progress
    from fullfe.muscle.history import ROI_COLUMNS
    from rom.inference.baseline import training_histories

    path = Path(folder) / "training.npz"
    digest = hashlib.sha256(Path(rom_file).read_bytes()).hexdigest()
    if path.is_file():
        with np.load(path, allow_pickle=False) as z:
            if str(z["rom_sha256"]) == digest and z["force"].shape[0] > 0:
                return path
    with Progress(n, "baseline training runs (reduced model, random family)") as bar:
        hist = training_histories(model, n, bar)
    stack = lambda key: np.stack([h[key] for h in hist])  # noqa: E731
    write_npz(path, times=hist[0].times, activation=stack("activation"), force=stack("force"),
              rom_sha256=np.array(digest), **{c: stack(c) for c in ROI_COLUMNS})
    return path


def run_infer_study(out: Path, rom_file: Path, jobs: int = 1,
                    profiles: list[str] | None = None) -> Path:
    """The study over the FE results under ``out`` (``profiles``: only these); returns the
    study folder. Profiles a part has done (``<part folder>/<profile>.json``) are not run
    again."""
    from fullfe.muscle.profiles import PROFILE_NAMES
    from rom.reduction.io import load_rom

    folder = Path(out) / "infer_study"
    todo = cases(out)
    if profiles:
        unknown = sorted(set(profiles) - {c.name for c in todo})
        if unknown:
            raise ValueError(f"no FE results for profile(s) {', '.join(unknown)} under '{out}'")
        todo = [c for c in todo if c.name in profiles]
    training = training_file(load_rom(rom_file), rom_file, folder)
    for part, name in zip(PARTS, ("summary.csv", "summary_roi.csv"), strict=True):
        mine = [c for c in todo if c.name in PROFILE_NAMES or not part.table4_only]
        _run_part(part, mine, folder, rom_file, training, jobs)
        rows = [r for c in mine for r in _rows(folder / part.folder / f"{c.name}.json")]
        write_csv(folder / f"{part.folder}.csv", CASE_KEYS,
                  ([r[k] for k in CASE_KEYS] for r in rows))
        table = summarise(rows, folder / name, part)
        if part is PARTS[0]:
            from analysis.figures.infer import infer_figure

            infer_figure(table, folder / "infer_study")
    return folder


def _rows(path: Path) -> list[dict]:
    """A case file's rows, each with the FE's peak force (N)."""
    case = read_json(path)
    peak = float(np.max(case["truth"]))
    return [{**r, "peak_force": peak} for r in case["rows"]]


def _run_part(part: Part, todo: list[Case], folder: Path, rom_file: Path, training: Path,
              jobs: int) -> None:
    """The profiles of ``todo`` that ``part`` has not done yet (resumable per profile)."""
    from fullfe.base.progress import Progress
    from fullfe.runs.cluster import worker_env

    pending = [c for c in todo if read_json(folder / part.folder / f"{c.name}.json") is None]
    log.info(f"force inference study ({part.folder}): {len(todo)} profiles x "
             f"{len(part.sets)} sensor sets x {len(part.levels)} noise levels; "
             f"{len(todo) - len(pending)} profiles done before")
    if not pending:
        return
    with Progress(len(pending), f"inference study ({part.folder})") as bar:
        if jobs <= 1:
            if _WORKER.get("key") != (str(rom_file), str(training)):
                _init(str(rom_file), str(training))
            for c in pending:
                run_case(c, str(folder), part)
                bar.advance(c.name)
            return
        import multiprocessing as mp

        with ProcessPoolExecutor(min(jobs, len(pending)), mp_context=mp.get_context("spawn"),
                                 initializer=_init, initargs=(str(rom_file), str(training),
                                                              worker_env())) as pool:
            futures = {pool.submit(run_case, c, str(folder), part): c for c in pending}
            for fut in as_completed(futures):
                fut.result()
                bar.advance(futures[fut].name)


SUMMARY_KEYS = ("sensors", "noise", "method", "cases", "median", "p90", "worst",
                "median_table4", "median_validation", "median_N", "p90_N", "coverage",
                "halfwidth", "no_force")


def summarise(rows: list[dict], path: Path, part: Part = PARTS[0]) -> list[dict]:
    """Per sensor set, noise level and method: the errors' median, 90th percentile and worst
    (relative to the FE's peak force), the medians over the Table-4 profiles and over the
    validation histories apart, the median and 90th percentile of the worst deviation in N,
    and the band's mean coverage and half-width. A history whose FE force is zero throughout
    has no relative error: it is counted in ``no_force`` and left out of the relative
    statistics."""
    from fullfe.muscle.profiles import PROFILE_NAMES as TABLE4

    out = []
    for s in part.sets:
        for n in part.levels:
            for m in ("physics", "baseline"):
                sel = [r for r in rows if (r["sensors"], r["noise"], r["method"]) == (s, n, m)]
                if not sel:
                    continue
                ok = [r for r in sel if np.isfinite(r["error"])]
                e = np.array([r["error"] for r in ok])
                t4 = np.array([r["error"] for r in ok if r["profile"] in TABLE4])
                val = np.array([r["error"] for r in ok if r["profile"] not in TABLE4])
                dev = np.array([r["error"] * r["peak_force"] for r in ok])
                cov = [r["coverage"] for r in sel if r["coverage"] != ""]
                hw = [r["halfwidth"] for r in sel if r["halfwidth"] != ""]
                out.append({"sensors": s, "noise": n, "method": m, "cases": len(sel),
                            "median": float(np.median(e)), "p90": float(np.quantile(e, 0.9)),
                            "worst": float(np.max(e)),
                            "median_table4": float(np.median(t4)) if t4.size else "",
                            "median_validation": float(np.median(val)) if val.size else "",
                            "median_N": float(np.median(dev)),
                            "p90_N": float(np.quantile(dev, 0.9)),
                            "no_force": len(sel) - len(ok),
                            "coverage": float(np.mean(cov)) if cov else "",
                            "halfwidth": float(np.mean(hw)) if hw else ""})
    write_csv(path, SUMMARY_KEYS, ([r[k] for k in SUMMARY_KEYS] for r in out))
    return out
