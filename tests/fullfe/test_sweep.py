"""`pennate fe`: output layout, resumability, atomic writes, failures and bad input."""

import csv
import json
import logging
import subprocess
import sys

import numpy as np
import pytest

from fullfe.base.config import config_hash
from fullfe.muscle.history import COLUMNS, LINE_NAMES
from fullfe.muscle.profiles import get_profile
from fullfe.runs.run import LINE_COLUMNS
from fullfe.runs.sweep import run_sweep
from tests.helpers import coarse_config

STEPS = 4


@pytest.fixture(scope="module")
def cfg():
    return coarse_config(steps=STEPS)


@pytest.fixture
def logs(caplog):
    """The messages logged during a test (what the user sees on stderr)."""
    caplog.set_level(logging.INFO)
    return caplog


@pytest.fixture(scope="module")
def swept(cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    failures = run_sweep([get_profile("L_A0.5"), get_profile("NL10_A0.3")], cfg, out, jobs=1)
    return out, failures


def test_layout(swept, cfg):
    out, failures = swept
    assert failures == []
    folder = out / "fe" / "L_A0.5"
    names = {p.name for p in folder.iterdir()}
    assert {"timeseries.csv", "lines.csv", "snapshots.npz", "fields.pvd", "meta.json",
            "fields"} <= names
    with open(folder / "timeseries.csv") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == COLUMNS
    assert len(rows) == STEPS + 2
    t = np.array([float(r[0]) for r in rows[1:]])
    assert np.allclose(t, np.linspace(0, 1, STEPS + 1))
    with open(folder / "lines.csv") as f:
        lines = list(csv.reader(f))
    assert tuple(lines[0]) == LINE_COLUMNS
    assert {r[1] for r in lines[1:]} == set(LINE_NAMES)
    assert len(lines) - 1 == (STEPS + 1) * 4 * 51
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["config_hash"] == config_hash(cfg) and meta["complete"]
    snap = np.load(folder / "snapshots.npz", allow_pickle=False)
    assert snap["u"].shape[0] == STEPS + 1 and snap["p"].shape[0] == STEPS + 1
    pvd = (folder / "fields.pvd").read_text()
    assert pvd.count("<DataSet") == STEPS + 1
    assert len(list((folder / "fields").glob("*.vtu"))) == STEPS + 1
    import meshio

    vtu = meshio.read(folder / "fields" / f"step_{STEPS:04d}.vtu")
    assert np.allclose(vtu.point_data["displacement"][:, :2], snap["u"][-1])
    with open(out / "fe" / "summary.csv") as f:
        summary = list(csv.DictReader(f))
    assert {r["profile"] for r in summary} == {"L_A0.5", "NL10_A0.3"}
    assert not list((out / "fe").glob(".tmp-*"))  # no staging leftovers


def test_resume_skips_complete(swept, cfg, logs):
    out, _ = swept
    before = (out / "fe" / "L_A0.5" / "meta.json").stat().st_mtime_ns
    run_sweep([get_profile("L_A0.5")], cfg, out, jobs=1)
    assert "skipping 1 complete" in logs.messages[0]
    assert (out / "fe" / "L_A0.5" / "meta.json").stat().st_mtime_ns == before
    # another configuration is not "complete"
    other = coarse_config(steps=STEPS, fibre={"sigma_max": 25.0})
    logs.clear()
    run_sweep([get_profile("L_A0.5")], other, out, jobs=1)
    assert not any("skipping" in line for line in logs.messages)
    meta = json.loads((out / "fe" / "L_A0.5" / "meta.json").read_text())
    assert meta["config_hash"] == config_hash(other)


def test_interrupted_write_leaves_nothing(cfg, tmp_path, monkeypatch):
    import fullfe.runs.run as run

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(run, "write_pvd", boom)
    with pytest.raises(KeyboardInterrupt):
        run_sweep([get_profile("L_A0.1")], cfg, tmp_path, jobs=1)
    fe = tmp_path / "fe"
    assert not (fe / "L_A0.1").exists()
    assert not list(fe.glob(".tmp-*")) and not list(fe.glob(".*"))


def test_failure_is_reported_and_others_go_on(cfg, tmp_path, logs):
    hard = coarse_config(steps=STEPS, solver={"max_iter": 1, "max_cutbacks": 0})
    failures = run_sweep([get_profile("L_A1.0"), get_profile("L_A0.1")], hard, tmp_path, jobs=1)
    assert [f["profile"]["name"] for f in failures] == ["L_A1.0", "L_A0.1"]
    assert any("FAILED at t = " in line and "residual history" in line
               for line in logs.messages)


def test_bad_configuration_is_refused_before_any_profile_runs(cfg, tmp_path, monkeypatch):
    import fullfe.runs.sweep as sweep

    ran = []
    monkeypatch.setattr(sweep, "run_one", lambda *a, **k: ran.append(a))
    bad = coarse_config(steps=STEPS, fibre={"sigma_max": -30.0})
    with pytest.raises(ValueError, match="sigma_max.*-30"):
        run_sweep([get_profile("L_A0.1"), get_profile("L_A0.5")], bad, tmp_path, jobs=2)
    assert ran == [] and not (tmp_path / "fe").exists()


def test_cli_exit_codes(tmp_path):
    toml = tmp_path / "coarse.toml"
    toml.write_text("[mesh]\nn_fibre = 4\nn_along = 8\nn_strip = 1\n")
    cmd = [sys.executable, "-m", "analysis.cli", "fe", "--config", str(toml), "--out",
           str(tmp_path / "o"), "--steps", "2", "--jobs", "1"]
    ok = subprocess.run(cmd + ["--profiles", "linear:A0=0.2"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "o" / "fe" / "linear_A0.2" / "timeseries.csv").is_file()
    bad = subprocess.run(cmd + ["--profiles", "L_A0.9"], capture_output=True, text=True)
    assert bad.returncode == 2 and "L_A0.9" in bad.stderr
    bad = subprocess.run(cmd + ["--profiles", "all", "--steps", "0"], capture_output=True,
                         text=True)
    assert bad.returncode == 2 and "steps" in bad.stderr


def test_edited_csv_profile_is_rerun(cfg, tmp_path, logs):
    csv_path = tmp_path / "mine.csv"
    csv_path.write_text("t,a\n0,0\n1,0.2\n")
    out = tmp_path / "o"
    run_sweep([get_profile(str(csv_path))], cfg, out, jobs=1)
    csv_path.write_text("t,a\n0,0\n1,0.4\n")  # same name, other content
    logs.clear()
    run_sweep([get_profile(str(csv_path))], cfg, out, jobs=1)
    assert not any("skipping" in line for line in logs.messages)


def test_unexpected_error_is_reported_and_others_go_on(cfg, tmp_path, monkeypatch, logs):
    import fullfe.runs.run as run

    real = run.solve_quasistatic

    def flaky(problem, times, activation=None, **kw):
        if activation.name == "L_A0.3":
            raise RuntimeError("disk full")
        return real(problem, times, activation=activation, **kw)

    monkeypatch.setattr(run, "solve_quasistatic", flaky)
    failures = run_sweep([get_profile("L_A0.3"), get_profile("L_A0.1")], cfg, tmp_path, jobs=1)
    assert [f["profile"]["name"] for f in failures] == ["L_A0.3"]
    assert (tmp_path / "fe" / "L_A0.1" / "meta.json").is_file()
    assert any("RuntimeError: disk full" in line for line in logs.messages)


def test_profile_duration_must_match_the_model(cfg):
    from fullfe.muscle.model import build_model
    from fullfe.runs.run import run_profile

    with pytest.raises(ValueError, match="duration=1.0"):
        run_profile(build_model(cfg), get_profile("L_A0.5", duration=2.0))


def _tree(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_a_rerun_keeps_the_old_result_until_the_new_one_is_in_place(cfg, tmp_path,
                                                                    monkeypatch):
    """A profile run again (here: its meta.json edited, so not complete) whose new folder
    fails to go into place: the old folder is still there, whole; and when it goes into
    place, every file and folder was flushed to the disk first (a crash leaves no complete
    meta.json beside empty data)."""
    import os

    import fullfe.base.io
    import fullfe.runs.run as run

    run_sweep([get_profile("L_A0.1")], cfg, tmp_path, jobs=1)
    folder = tmp_path / "fe" / "L_A0.1"
    (folder / "meta.json").write_text("{}")  # not complete: it will be run again
    before = _tree(folder)

    def crash(*a, **k):
        raise KeyboardInterrupt  # killed as the new folder goes into place

    monkeypatch.setattr(run, "exchange", crash, raising=False)
    monkeypatch.setattr(os, "rename", crash)
    with pytest.raises(KeyboardInterrupt):
        run_sweep([get_profile("L_A0.1")], cfg, tmp_path, jobs=1)
    assert _tree(folder) == before
    monkeypatch.undo()
    flushed = []
    real = fullfe.base.io.fsync_path
    monkeypatch.setattr(fullfe.base.io, "fsync_path", lambda p: (flushed.append(str(p)), real(p)))
    monkeypatch.setattr(run, "fsync_path", fullfe.base.io.fsync_path)
    run_sweep([get_profile("L_A0.1")], cfg, tmp_path, jobs=1)
    assert json.loads((folder / "meta.json").read_text())["profile"]["name"] == "L_A0.1"
    names = {os.path.basename(p) for p in flushed}
    files = [p for p in folder.rglob("*") if p.is_file()]
    assert files and all(any(n.endswith(f.name) for n in names) for f in files)
    assert str(tmp_path / "fe") in flushed  # the folder's new entry
    assert not list((tmp_path / "fe").glob(".tmp-*"))


def test_outputs_respect_the_umask(cfg, tmp_path):
    import os
    import stat

    from fullfe.base.io import write_json

    old = os.umask(0o077)
    try:
        write_json(tmp_path / "private.json", {"a": 1})
        run_sweep([get_profile("L_A0.1")], cfg, tmp_path, jobs=1, outputs=())
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "private.json").stat().st_mode) == 0o600
    assert stat.S_IMODE((tmp_path / "fe" / "L_A0.1" / "meta.json").stat().st_mode) == 0o600
    assert stat.S_IMODE((tmp_path / "fe" / "L_A0.1").stat().st_mode) == 0o700


def test_a_full_disk_is_a_clear_error_before_any_fe_runs(cfg, tmp_path, monkeypatch):
    import shutil
    from collections import namedtuple

    import fullfe.runs.run as run

    ran = []
    monkeypatch.setattr(run, "run_profile", lambda *a, **k: ran.append(1))
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**9, 10**9 - 10**5, 10**5))
    with pytest.raises(ValueError, match=r"not enough free space .* 0 MiB free, about \d+ MiB"):
        run_sweep([get_profile("L_A0.1"), get_profile("L_A0.3")], cfg, tmp_path, jobs=1)
    assert ran == []


def _without_wall_times(path):
    """A file's content for comparison: JSON without its wall times, the summary CSV
    without its wall-time column, anything else as bytes."""
    if path.suffix == ".json":
        data = json.loads(path.read_text())
        return {k: v for k, v in data.items() if "wall" not in k}
    if path.name == "summary.csv":
        rows = list(csv.reader(path.read_text().splitlines()))
        keep = [i for i, h in enumerate(rows[0]) if "wall" not in h]
        return [[r[i] for i in keep] for r in rows]
    return path.read_bytes()


def test_a_sweep_killed_mid_run_resumes_to_the_same_files(cfg, tmp_path):
    """`pennate fe` killed with SIGKILL at a random point after its first profile was
    written, then run again: every file equals an uninterrupted run's (wall times apart),
    and no staging folder is left."""
    import os
    import random
    import signal
    import time

    names = ["L_A0.1", "NL5_A0.5", "NL10_A0.3"]
    whole = tmp_path / "whole"
    run_sweep([get_profile(n) for n in names], cfg, whole, jobs=1)
    toml = tmp_path / "coarse.toml"
    toml.write_text("[mesh]\n" + "".join(f"{k} = {v}\n" for k, v in cfg["mesh"].items())
                    + f"[time]\nsteps = {STEPS}\n")
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "analysis.cli", "fe", "--config", str(toml), "--profiles",
           ",".join(names), "--jobs", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 240
    while not (out / "fe" / names[0] / "meta.json").exists() and proc.poll() is None \
            and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(random.Random(os.getpid()).uniform(0.0, 0.3))  # somewhere in what follows
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    a = {p.relative_to(whole): p for p in (whole / "fe").rglob("*") if p.is_file()}
    b = {p.relative_to(out): p for p in (out / "fe").rglob("*") if p.is_file()}
    assert sorted(a) == sorted(b)
    for rel, p in a.items():
        assert _without_wall_times(p) == _without_wall_times(b[rel]), rel
    assert not [p for p in (out / "fe").rglob(".*")]


def test_the_warm_pool_keeps_its_workers_between_sweeps():
    """A second parallel sweep in the same process takes the same worker processes (which
    keep the model they built and its compiled FE); a pool of another size, or one whose
    worker was killed, is replaced."""
    import os
    import signal
    from concurrent.futures.process import BrokenProcessPool

    from fullfe.runs.sweep import shutdown_pool, worker_pool

    shutdown_pool()
    try:
        pool = worker_pool(2)
        first = {pool.submit(os.getpid).result() for _ in range(6)}
        assert worker_pool(2) is pool and os.getpid() not in first
        again = {worker_pool(2).submit(os.getpid).result() for _ in range(6)}
        assert again <= set(pool._processes)
        other = worker_pool(1)
        assert other is not pool and worker_pool(1) is other
        victim = other.submit(os.getpid).result()
        os.kill(victim, signal.SIGKILL)
        with pytest.raises(BrokenProcessPool):
            other.submit(os.getpid).result()
        fresh = worker_pool(1)
        assert fresh is not other and fresh.submit(os.getpid).result() != victim
    finally:
        shutdown_pool()


def test_a_worker_builds_its_model_again_when_any_table_of_the_configuration_changes():
    """A warm worker serves later sweeps: a configuration that differs only in tables the FE
    results' hash leaves out (``[rom]``, ``[length]``) still gets a model of its own, so its
    runs record, and check their length histories against, their own configuration."""
    from fullfe.runs.task import _model

    a = coarse_config(steps=STEPS)
    b = coarse_config(steps=STEPS, rom={"modes": 7})
    assert config_hash(a) == config_hash(b)
    first = _model(a)
    assert _model(a) is first
    assert _model(b) is not first and _model(b).cfg["rom"]["modes"] == 7
