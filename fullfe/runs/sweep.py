"""The sweep over activation profiles: parallel over processes, resumable, with progress.

A profile whose folder holds a complete run of the same configuration (hash in its
``meta.json``) is skipped. A profile whose solver fails is reported with its time and
residuals and does not stop the others. ``<out>/fe/summary.csv`` is rebuilt from the
``meta.json`` files after every sweep.

The profiles run in this process (``jobs=1``), in a pool of local processes (the default), or
on a ``dask.distributed`` cluster (``scheduler``: :mod:`fullfe.runs.cluster`); the results are the
same. Every worker writes its profile's folder under ``out`` itself, so on a cluster ``out``
must be a folder that the client and every worker see at the same path (a shared
filesystem); a result the client cannot see is reported as a failure that says so.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from fullfe.base.config import config_hash
from fullfe.base.io import read_json, write_csv
from fullfe.base.layout import fe_folder, profile_folder
from fullfe.base.progress import Progress
from fullfe.base.staging import remove_stale_staging
from fullfe.muscle.profiles import Profile
from fullfe.runs.task import Task, run_one, task_result

log = logging.getLogger(__name__)

SUMMARY_COLUMNS = ["profile", "peak_force", "force_t1", "t95", "newton_iterations", "substeps",
                   "max_substeps_per_step", "wall_s", "config_hash", "version"]


def each_length(length, profiles: list) -> list:
    """One length history per profile: ``length`` itself where it is a list (one each),
    else ``length`` (a history or None) for every profile."""
    if isinstance(length, list | tuple):
        if len(length) != len(profiles):
            raise ValueError(f"{len(length)} length histories for {len(profiles)} profiles: "
                             f"give one, or one per profile")
        return list(length)
    return [length] * len(profiles)


def pending(profiles: list[Profile], cfg: dict, out: Path, outputs=None, length=None
            ) -> tuple[list[Profile], list[str]]:
    """Split into (to run, already complete with this configuration, these outputs and this
    length history: one, or one per profile, :func:`each_length`)."""
    todo, done = pending_runs(profiles, cfg, out, outputs, length)
    return [p for p, _ in todo], done


def pending_runs(profiles: list[Profile], cfg: dict, out: Path, outputs=None, length=None
                 ) -> tuple[list[tuple], list[str]]:
    """As :func:`pending`, the runs to do as ``(profile, length history)`` pairs."""
    from fullfe.runs.run import is_complete, run_name

    h = config_hash(cfg)
    todo, done = [], []
    for p, ln in zip(profiles, each_length(length, profiles), strict=True):
        name = run_name(p, ln)
        complete = is_complete(profile_folder(out, name), h, p, outputs, ln)
        (done.append(name) if complete else todo.append((p, ln)))
    return todo, done


def default_jobs() -> int:
    """The CPUs this process may use (its affinity mask, not the host's count)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # no sched_getaffinity (macOS)
        return os.cpu_count() or 1


def run_sweep(profiles: list[Profile], cfg: dict, out: Path, jobs: int | None = None,
              scheduler: str | None = None, outputs=None, length=None) -> list[dict]:
    """Run the profiles not yet complete; returns the failures (empty when all succeeded).

    ``scheduler``: None runs on ``jobs`` local processes; ``'local'`` on a Dask
    ``LocalCluster`` of ``jobs`` workers; an address (``tcp://host:8786``) on that Dask
    cluster. ``outputs``: the optional files (:data:`fullfe.runs.run.OPTIONAL_OUTPUTS`; None: all).
    ``length``: the top end's length history for every profile
    (:class:`~fullfe.muscle.lengths.LengthHistory`; None: isometric), or a list of one per
    profile, checked here too.
    The configuration is checked (the model built once) before any profile starts: a bad
    value is one clear error, not one failure per profile."""
    from fullfe.muscle.lengths import check_length
    from fullfe.muscle.model import build_model
    from fullfe.runs.run import check_outputs

    model = build_model(cfg)
    lengths = each_length(length, profiles)
    for ln in lengths:  # a bad length history: one clear error before any run
        if ln is not None:
            check_length(ln, model.geometry, cfg)
    outputs = check_outputs(outputs)  # None: all, and a folder with fewer is not complete
    out = Path(out)
    remove_stale_staging(fe_folder(out))  # this host's staging folders of a killed run
    todo, done = pending_runs(profiles, cfg, out, outputs, lengths)
    if done:
        log.info(f"skipping {len(done)} complete profile(s) with config {config_hash(cfg)}: "
                 f"{', '.join(done)}")
    check_free_space(out, len(todo) * profile_bytes(model, outputs))
    failures = []
    tasks = [Task(cfg, p, str(out), outputs, ln) for p, ln in todo]
    with Progress(len(todo), "FE sweep", unit="profile") as bar:
        for _, res in run_tasks(tasks, jobs, scheduler, f"-> {out / 'fe'}"):
            failures += [res] if "failed" in res else []
            bar.advance(result_line(res))
    write_summary(out)
    return failures


BYTES_PER_ELEMENT_STEP = {"lines": 32, "snapshots": 52, "vtu": 86}
"""What each optional output takes on the disk, per element and time instant (measured on the
default model: 768 elements, 101 instants, 2.4, 3.9 and 6.5 MB), with a margin."""


def profile_bytes(model, outputs) -> int:
    """About how many bytes one profile's folder takes with the optional ``outputs``
    (:func:`fullfe.runs.run.check_outputs`' tuple), with a margin of 1.5."""
    instants, elements = model.times().size, model.mesh.t.shape[1]
    per_instant = 600 + elements * sum(BYTES_PER_ELEMENT_STEP.get(o, 0) for o in outputs)
    return int(1.5 * instants * per_instant)


def check_free_space(out: Path, need: int) -> None:
    """A clear error when the disk of ``out`` has less than ``need`` bytes free (before any
    profile runs its FE, rather than when each one writes)."""
    import shutil

    where = Path(out)
    while not where.exists():
        where = where.parent
    free = shutil.disk_usage(where).free
    if free < need:
        raise ValueError(f"not enough free space for the sweep under '{out}': "
                         f"{free / 2**20:.0f} MiB free, about {need / 2**20:.0f} MiB needed "
                         f"(fewer profiles, or --outputs none, need less)")


def result_line(res: dict) -> str:
    """One line on a finished profile (a summary of :func:`run_one`, or its failure)."""
    name = res["profile"]["name"]
    if "failed" in res:
        return f"{name}: FAILED at t = {res['t']:.4g} s: {res['failed']}"
    return (f"{name}: peak force {res['peak_force']:.4g} N, {res['newton_iterations']} Newton "
            f"iterations, {res['substeps']} sub-steps, {res['wall_s']:.1f} s")


def run_tasks(tasks: list[Task], jobs: int | None = None, scheduler: str | None = None,
              where: str = "") -> Iterator[tuple[Task, dict]]:
    """Run ``tasks``; yield ``(task, result)`` as each finishes (a failure is a result:
    ``{"profile": {"name": ...}, "failed": ..., "t": ...}``). ``jobs`` and ``scheduler`` as in
    :func:`run_sweep`; for a Dask cluster each result is checked to be visible here."""
    if scheduler:
        from fullfe.runs.cluster import dask_results

        yield from dask_results(tasks, scheduler, jobs or default_jobs(), where)
        return
    jobs = max(1, min(jobs or default_jobs(), len(tasks) or 1))
    log.info(f"running {len(tasks)} profile(s) on {jobs} process(es) {where}".rstrip())
    yield from (_serial(tasks) if jobs == 1 else _parallel(tasks, jobs))


def _serial(tasks):
    for task in tasks:
        yield task, run_one(*task)


_POOL: dict = {}  # the warm pool: {"jobs": n, "pool": ProcessPoolExecutor}


def worker_pool(jobs: int, tasks: int | None = None) -> ProcessPoolExecutor:
    """The process pool of ``jobs`` workers, kept between sweeps: a worker keeps the model it
    built (and its compiled FE) for the next sweep of the same configuration, so a greedy
    iteration's FE runs do not each pay a new process's imports and compilation. A larger
    pool serves ``tasks`` (their number) of at most ``jobs`` (no more than ``jobs`` run at
    once); a pool too small, or broken (a worker killed), is replaced. Spawned, not forked:
    JAX runs threads that a fork would copy in an undefined state. The pipelines stop it
    once their FE runs are done (:func:`shutdown_pool`): its idle workers hold their
    models."""
    pool, size = _POOL.get("pool"), _POOL.get("jobs", 0)
    fits = size == jobs or (size > jobs and tasks is not None and tasks <= jobs)
    if pool is not None and (not fits or getattr(pool, "_broken", False)):
        shutdown_pool()
        pool = None
    if pool is None:
        pool = ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"))
        _POOL.update(jobs=jobs, pool=pool)
    return pool


def shutdown_pool() -> None:
    """Stop the warm pool's workers once their running tasks end (the next parallel sweep
    starts new ones)."""
    pool = _POOL.pop("pool", None)
    _POOL.pop("jobs", None)
    if pool is not None:
        pool.shutdown(wait=True, cancel_futures=True)


def _parallel(tasks, jobs):
    pool = worker_pool(jobs, len(tasks))
    futures = {pool.submit(run_one, *task): task for task in tasks}
    finished = False
    try:
        for fut in as_completed(futures):
            yield futures[fut], task_result(fut, futures[fut])
        finished = True
    finally:
        if not finished:  # interrupted: nothing more starts, and what runs ends first
            shutdown_pool()


def write_summary(out: Path) -> Path:
    """``<out>/fe/summary.csv``: one row per complete profile folder, named by its folder
    (a contraction with a length history: ``<profile>+<length>``)."""
    fe = fe_folder(out)
    rows = []
    for meta_path in sorted(fe.glob("*/meta.json")):
        m = read_json(meta_path)
        if m and m.get("complete"):
            name = meta_path.parent.name if "length" in m else m["profile"]["name"]
            rows.append([name] + [m.get(c) for c in SUMMARY_COLUMNS[1:]])
    path = fe / "summary.csv"
    write_csv(path, SUMMARY_COLUMNS, rows)
    return path
