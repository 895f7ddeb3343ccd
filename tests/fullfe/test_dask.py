"""Sweeps on a Dask cluster (``fullfe/runs/cluster.py``): the same results as the local sweep, a
killed worker survived, staging folders named by host, results that must be visible."""

import filecmp
import os
import signal
import threading
import time

import numpy as np
import pytest

from fullfe.base.private import user_tag
from fullfe.base.staging import host_tag, remove_stale_staging, staging_folder
from fullfe.muscle.profiles import get_profile
from fullfe.runs.sweep import run_sweep
from fullfe.runs.task import Task
from tests.helpers import coarse_config

STEPS = 3
PROFILES = ("L_A0.5", "NL10_A0.3", "NL5_A1.0")


def _need_dask():
    """Skip without dask.distributed, except under CI (``.ci/run`` installs pennate[dask])."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("dask.distributed is missing (CI=true: .ci/run installs .[test,dask])")
        pytest.skip("dask.distributed is not installed (pip install 'pennate[dask]')")


@pytest.fixture(scope="module")
def cfg():
    return coarse_config(steps=STEPS)


@pytest.fixture(scope="module")
def reference(cfg, tmp_path_factory):
    """The local sweep in this process (jobs=1): what every other run must reproduce."""
    out = tmp_path_factory.mktemp("local")
    assert run_sweep([get_profile(n) for n in PROFILES], cfg, out, jobs=1) == []
    return out


def _same_results(a, b) -> None:
    for name in PROFILES:
        for f in ("timeseries.csv", "lines.csv"):
            assert filecmp.cmp(a / "fe" / name / f, b / "fe" / name / f, shallow=False), (name, f)
        with np.load(a / "fe" / name / "snapshots.npz") as x, \
                np.load(b / "fe" / name / "snapshots.npz") as y:
            for k in x.files:
                assert np.array_equal(x[k], y[k], equal_nan=True), (name, k)


def test_local_cluster_matches_the_local_sweep(cfg, reference, tmp_path):
    _need_dask()
    failures = run_sweep([get_profile(n) for n in PROFILES], cfg, tmp_path, jobs=2,
                         scheduler="local")
    assert failures == []
    _same_results(reference, tmp_path)
    assert not list((tmp_path / "fe").glob(".tmp-*"))


def _kill_a_busy_worker(address: str, killed: list, stop: threading.Event) -> None:
    """Kill (SIGKILL) the process of the first worker seen running a task."""
    from dask.distributed import Client

    with Client(address) as client:
        pids = client.run(os.getpid)
        while not killed and not stop.is_set():
            busy = [w for w, tasks in client.processing().items() if tasks]
            if busy:
                time.sleep(0.5)  # well inside the task: a fresh worker imports JAX first
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(busy[0])
            time.sleep(0.05)


def test_a_killed_worker_is_survived(cfg, reference, tmp_path):
    _need_dask()
    from dask.distributed import LocalCluster

    from fullfe.runs.cluster import local_worker_env

    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None, env=local_worker_env()) as cluster:
        killed, stop = [], threading.Event()
        killer = threading.Thread(target=_kill_a_busy_worker,
                                  args=(cluster.scheduler_address, killed, stop))
        killer.start()
        try:
            failures = run_sweep([get_profile(n) for n in PROFILES], cfg, tmp_path,
                                 scheduler=cluster.scheduler_address)
        finally:
            stop.set()
            killer.join()
    assert killed and failures == []  # the killed worker's profile ran again elsewhere
    _same_results(reference, tmp_path)


def test_staging_folders_carry_the_host_and_only_dead_local_ones_are_removed(tmp_path):
    fe = tmp_path / "fe"
    mine = staging_folder(fe / "L_A0.5")
    assert mine.name == f".tmp-L_A0.5-{host_tag()}-{os.getpid()}"
    dead_pid = 2 ** 22 + 12345  # above any pid_max this machine uses
    dead = staging_folder(fe / "NL5_A0.1", pid=dead_pid)
    other_host = fe / f".tmp-NL5_A0.1-another-host-{dead_pid}"
    for d in (mine, dead, other_host):
        d.mkdir(parents=True)
    assert remove_stale_staging(fe) == 1
    assert mine.is_dir() and other_host.is_dir() and not dead.exists()


def test_a_result_the_client_cannot_see_is_a_failure(cfg, tmp_path):
    from fullfe.runs.cluster import visible

    task = Task(cfg, get_profile("L_A0.5"), str(tmp_path))
    res = {"profile": {"name": "L_A0.5"}, "config_hash": "x", "host": "node7"}
    out = visible(res, task, wait_s=0.0)
    assert "failed" in out and "node7" in out["failed"] and "shared filesystem" in out["failed"]


def test_worker_env_caps_threads_and_keeps_other_flags(monkeypatch):
    from fullfe.runs.cluster import XLA_THREAD_FLAGS, worker_env

    monkeypatch.delenv("PENNATE_JAX_CACHE", raising=False)
    env = worker_env({"XLA_FLAGS": "--xla_dump_to=/tmp/x"})
    assert env["XLA_FLAGS"].split() == ["--xla_dump_to=/tmp/x", *XLA_THREAD_FLAGS]
    assert env["OMP_NUM_THREADS"] == "1"
    assert env["PENNATE_JAX_CACHE"].endswith(f"pennate-jax-{user_tag()}-{host_tag()}")


def test_a_local_clusters_workers_share_this_machines_cache(monkeypatch, tmp_path):
    from fullfe.runs.cluster import XLA_THREAD_FLAGS, local_worker_env

    monkeypatch.delenv("PENNATE_JAX_CACHE", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert local_worker_env()["PENNATE_JAX_CACHE"] == str(tmp_path / ".cache/pennate/jax")
    monkeypatch.setenv("PENNATE_JAX_CACHE", str(tmp_path / "jax"))
    env = local_worker_env()
    assert env["PENNATE_JAX_CACHE"] == str(tmp_path / "jax")
    assert set(XLA_THREAD_FLAGS) <= set(env["XLA_FLAGS"].split())


def test_the_nannys_malloc_trim_is_undone(monkeypatch):
    import sys

    from fullfe.runs.cluster import relax_malloc_trim

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    assert not relax_malloc_trim()  # nothing to undo
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")
    assert relax_malloc_trim() == sys.platform.startswith("linux")
