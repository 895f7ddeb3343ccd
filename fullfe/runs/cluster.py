"""Sweeps on a ``dask.distributed`` cluster (``pennate fe --scheduler ADDRESS|local``).

The profiles go to the cluster through ``Client.get_executor()``, a
:class:`concurrent.futures.Executor`, so that the sweep's loop is the same as with the local
process pool, and so are the results: every task runs :func:`fullfe.runs.task.run_one`.

- **Where the files go.** Each worker writes its profile's folder under ``--out`` itself (a
  staging folder named with its host, renamed when complete). ``--out`` must therefore be a
  folder that the client and every worker see at the same path: a shared filesystem. The
  client checks that each finished profile is visible to it, and reports one that is not as
  a failure that says so (rather than a sweep that silently has no files).
- **A killed worker.** The scheduler runs the tasks of a worker that died again on another
  worker (up to ``distributed.scheduler.allowed-failures`` times, 3 by default); the staging
  folder the dead worker left is removed by the next sweep on its host.
- **Each worker.** :func:`prepare_worker` caps JAX's threads (one task per worker, one
  thread per task: the cluster's parallelism is its workers, and several busy thread pools
  per core only contend), puts the JAX compilation cache on local disk,
  ``$PENNATE_JAX_CACHE`` or ``<tmp>/pennate-jax-<user>-<host>`` (a compilation cache on a network
  filesystem shared by hundreds of workers is slow and contended; a ``LocalCluster``'s workers
  share this machine's cache, that of the local sweep), and undoes the memory
  setting a Dask nanny gives its workers (:func:`relax_malloc_trim`).

``dask[distributed]`` is the optional extra ``pennate[dask]``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import math
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from concurrent.futures import as_completed
from contextlib import contextmanager

from fullfe.base.layout import profile_folder
from fullfe.base.private import user_tag
from fullfe.base.staging import host_tag
from fullfe.runs.task import Task, run_one, task_result

log = logging.getLogger(__name__)

XLA_THREAD_FLAGS = ("--xla_cpu_multi_thread_eigen=false", "intra_op_parallelism_threads=1")
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
VISIBLE_WAIT_S = 30.0  # a shared filesystem may show another host's rename a little later


def worker_cache_dir() -> str:
    """The JAX compilation cache of a worker: ``$PENNATE_JAX_CACHE``, else on local disk
    ``<tmp>/pennate-jax-<user>-<host>`` (``tmp``: ``$TMPDIR`` or the system's; per user, and
    checked private by :func:`fullfe.enable_compilation_cache` like every cache folder)."""
    return os.environ.get("PENNATE_JAX_CACHE") or os.path.join(
        tempfile.gettempdir(), f"pennate-jax-{user_tag()}-{host_tag()}")


def worker_env(env: dict[str, str] | None = None) -> dict[str, str]:
    """The environment that caps a worker's threads and places its cache (``env``: the
    current one by default), to be set before JAX is imported."""
    env = dict(os.environ if env is None else env)
    flags = env.get("XLA_FLAGS", "").split()
    flags += [f for f in XLA_THREAD_FLAGS if f.split("=")[0] not in {g.split("=")[0]
                                                                     for g in flags}]
    out = {"XLA_FLAGS": " ".join(flags), "PENNATE_JAX_CACHE": worker_cache_dir()}
    out.update({k: env.get(k, v) for k, v in THREAD_ENV.items()})
    return out


def local_worker_env() -> dict[str, str]:
    """:func:`worker_env` for the workers of a ``LocalCluster``: on this machine, so they share
    the compilation cache of this process and of the local process pool
    (``$PENNATE_JAX_CACHE`` or ``~/.cache/pennate/jax``, :func:`fullfe.enable_compilation_cache`),
    which is on this machine's disk; a sweep on ``--scheduler local`` does not compile again."""
    env = worker_env()
    env["PENNATE_JAX_CACHE"] = os.environ.get("PENNATE_JAX_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "pennate", "jax")
    return env


def relax_malloc_trim() -> bool:
    """Undo ``MALLOC_TRIM_THRESHOLD_``, which a Dask nanny sets for its workers so that they
    hand freed memory back to the system. Setting it also freezes glibc's mmap threshold at
    128 KiB, so every larger array (the element blocks and sparse tangents of every Newton
    iteration) becomes an ``mmap`` and ``munmap`` of fresh pages: most of the extra time goes
    to the kernel (analysis/USAGE.md, "Sweeps on a cluster"). The thresholds are set where
    glibc's own dynamic rule settles (mmap 32 MiB, trim 64 MiB). Returns whether they were
    changed."""
    if "MALLOC_TRIM_THRESHOLD_" not in os.environ or not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        m_trim_threshold, m_mmap_threshold = -1, -3  # glibc's malloc.h
        return bool(libc.mallopt(m_mmap_threshold, 32 << 20)) and bool(
            libc.mallopt(m_trim_threshold, 64 << 20))
    except (OSError, AttributeError):  # not glibc
        return False


def prepare_worker() -> None:
    """Set :func:`worker_env` in this process (the first task on a worker calls it). JAX
    reads its flags when it loads: a worker that imported JAX before, without them, keeps its
    threads (a warning says so; a ``LocalCluster``'s workers get them when they start)."""
    if os.environ.get("PENNATE_WORKER_READY") == "1":
        return
    capped = set(XLA_THREAD_FLAGS) <= set(os.environ.get("XLA_FLAGS", "").split())
    if "jax" in sys.modules and not capped:
        log.warning("JAX was imported on this worker before its threads were capped: start "
                    "the workers with XLA_FLAGS set (analysis/USAGE.md, 'Sweeps on a cluster')")
    os.environ.update(worker_env())
    relax_malloc_trim()
    os.environ["PENNATE_WORKER_READY"] = "1"


def run_on_worker(cfg: dict, profile, out: str, outputs=None, length=None) -> dict:
    """A Dask task: :func:`fullfe.runs.task.run_one` on a prepared worker; the result names the
    worker's host."""
    prepare_worker()
    res = run_one(cfg, profile, out, outputs, length)
    res["host"] = host_tag()
    return res


@contextmanager
def dask_client(scheduler: str, workers: int):
    """A ``Client`` of the cluster at ``scheduler``, or of a new ``LocalCluster`` of
    ``workers`` single-threaded worker processes on loopback for ``'local'``."""
    try:
        import dask
        from dask.distributed import Client, LocalCluster
    except ImportError as err:
        raise ValueError("--scheduler needs dask.distributed: pip install 'pennate[dask]'"
                         ) from err
    quiet = logging.getLogger("distributed")  # its INFO lines (workers come and go) are noise
    level = quiet.level
    quiet.setLevel(max(level, logging.WARNING))
    cluster = None
    if scheduler == "local":  # without the nanny's MALLOC_TRIM_THRESHOLD_ (relax_malloc_trim)
        with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_":
                              None}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None,
                                   env=local_worker_env(), silence_logs=logging.WARNING)
    try:
        client = Client(cluster if cluster is not None else scheduler, timeout="60s")
    except OSError as err:
        raise ValueError(f"cannot reach the Dask scheduler at '{scheduler}': {err}") from err
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
        quiet.setLevel(level)


def dask_results(tasks: list[Task], scheduler: str, workers: int, where: str = ""
                 ) -> Iterator[tuple[Task, dict]]:
    """Run ``tasks`` on the Dask cluster; yield ``(task, result)`` as each finishes, the
    result checked to be visible here (:func:`visible`)."""
    if not tasks:
        return
    with dask_client(scheduler, workers) as client:
        n = len(client.nthreads())
        log.info(f"running {len(tasks)} profile(s) on the Dask cluster at "
                 f"{client.scheduler.address} ({n} worker(s) now) {where}".rstrip())
        pool = client.get_executor(pure=False)
        futures = {pool.submit(run_on_worker, *task): task for task in tasks}
        for fut in as_completed(futures):
            task = futures[fut]
            yield task, visible(task_result(fut, task), task)


def visible(res: dict, task: Task, wait_s: float = VISIBLE_WAIT_S) -> dict:
    """``res``, or a failure if the folder the worker wrote is not complete here."""
    from fullfe.runs.run import is_complete, run_name

    if "failed" in res:
        return res
    folder = profile_folder(task.out, run_name(task.profile, task.length))
    deadline = time.monotonic() + wait_s
    delay = 0.1
    while not is_complete(folder, res["config_hash"], task.profile, task.outputs,
                          task.length):
        if time.monotonic() > deadline:
            return {"profile": {"name": task.profile.name}, "t": math.nan, "residuals": [],
                    "failed": f"the worker on host {res.get('host', '?')} wrote '{folder}', "
                    "but it is not complete here: on a cluster --out must be a folder that "
                    "the client and every worker see at the same path (a shared filesystem)"}
        time.sleep(delay)
        delay = min(2 * delay, 2.0)
    return res
