"""The sweep over activation profiles: parallel over processes, resumable, with progress.

A profile whose folder holds a complete run of the same configuration (hash in its
``meta.json``) is skipped. A profile whose solver fails is reported with its time and
residuals and does not stop the others. ``<out>/fe/summary.csv`` is rebuilt from the
``meta.json`` files after every sweep.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import shutil
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from .config import config_hash
from .io import read_json, write_csv
from .profiles import Profile
from .progress import Progress

log = logging.getLogger(__name__)

SUMMARY_COLUMNS = ["profile", "peak_force", "force_t1", "t95", "newton_iterations", "substeps",
                   "max_substeps_per_step", "wall_s", "config_hash", "version"]
_MODEL: dict[str, Any] = {}


def _model(cfg):
    from . import enable_compilation_cache
    from .model import build_model

    enable_compilation_cache()
    key = config_hash(cfg)
    if key not in _MODEL:
        _MODEL.clear()
        _MODEL[key] = build_model(cfg)
    return _MODEL[key]


def run_one(cfg: dict, profile: Profile, out: str) -> dict:
    """Worker: run one profile and write its folder. Returns its summary, or a failure."""
    from .quasistatic import StepFailure
    from .run import run_profile

    try:
        return run_profile(_model(cfg), profile, out=Path(out))
    except StepFailure as err:
        return {"profile": {"name": profile.name}, "failed": str(err), "t": err.t,
                "residuals": err.residuals}
    except Exception as err:  # noqa: BLE001 - reported, and the other profiles go on
        return {"profile": {"name": profile.name}, "failed": f"{type(err).__name__}: {err}",
                "t": float("nan"), "residuals": []}


def pending(profiles: list[Profile], cfg: dict, out: Path) -> tuple[list[Profile], list[str]]:
    """Split into (to run, already complete with this configuration)."""
    from .run import is_complete

    h = config_hash(cfg)
    todo, done = [], []
    for p in profiles:
        (done.append(p.name) if is_complete(out / "fe" / p.name, h, p) else todo.append(p))
    return todo, done


def default_jobs() -> int:
    """The CPUs this process may use (its affinity mask, not the host's count)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # no sched_getaffinity (macOS)
        return os.cpu_count() or 1


def run_sweep(profiles: list[Profile], cfg: dict, out: Path, jobs: int | None = None
              ) -> list[dict]:
    """Run the profiles not yet complete; returns the failures (empty when all succeeded).

    The configuration is checked (the model built once) before any profile starts: a bad
    value is one clear error, not one failure per profile."""
    from .model import build_model

    build_model(cfg)
    out = Path(out)
    for stale in (out / "fe").glob(".tmp-*"):  # staging folders of a killed run
        if stale.is_dir() and not _alive(stale.name.rsplit("-", 1)[-1]):
            shutil.rmtree(stale, ignore_errors=True)
    todo, done = pending(profiles, cfg, out)
    jobs = max(1, min(jobs or default_jobs(), len(todo) or 1))
    if done:
        log.info(f"skipping {len(done)} complete profile(s) with config {config_hash(cfg)}: "
                 f"{', '.join(done)}")
    log.info(f"running {len(todo)} profile(s) on {jobs} process(es) -> {out / 'fe'}")
    failures = []
    results = (_serial(todo, cfg, out) if jobs == 1 else _parallel(todo, cfg, out, jobs))
    with Progress(len(todo), "FE sweep", unit="profile") as bar:
        for res in results:
            name = res["profile"]["name"]
            if "failed" in res:
                failures.append(res)
                bar.advance(f"{name}: FAILED at t = {res['t']:.4g} s: {res['failed']}")
            else:
                bar.advance(f"{name}: peak force {res['peak_force']:.4g} N, "
                            f"{res['newton_iterations']} Newton iterations, {res['substeps']} "
                            f"sub-steps, {res['wall_s']:.1f} s")
    write_summary(out)
    return failures


def _alive(pid: str) -> bool:
    """Whether the process that owns a staging folder (``.tmp-<name>-<pid>``) still runs."""
    try:
        os.kill(int(pid), 0)
    except (ValueError, ProcessLookupError):
        return False
    except PermissionError:
        return True
    return True


def _serial(todo, cfg, out):
    for p in todo:
        yield run_one(cfg, p, str(out))


def _parallel(todo, cfg, out, jobs):
    # spawn, not fork: JAX runs threads that a fork would copy in an undefined state
    with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(run_one, cfg, p, str(out)): p for p in todo}
        for fut in as_completed(futures):
            try:
                yield fut.result()
            except Exception as err:  # noqa: BLE001 - e.g. a worker killed (BrokenProcessPool)
                yield {"profile": {"name": futures[fut].name}, "t": float("nan"),
                       "failed": f"{type(err).__name__}: {err}", "residuals": []}


def write_summary(out: Path) -> Path:
    """``<out>/fe/summary.csv``: one row per complete profile folder."""
    fe = Path(out) / "fe"
    rows = []
    for meta_path in sorted(fe.glob("*/meta.json")):
        m = read_json(meta_path)
        if m and m.get("complete"):
            rows.append([m["profile"]["name"]] + [m.get(c) for c in SUMMARY_COLUMNS[1:]])
    path = fe / "summary.csv"
    write_csv(path, SUMMARY_COLUMNS, rows)
    return path
