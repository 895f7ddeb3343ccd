"""``pennate bench rom``: the reduced model's speed against the FE, measured side by side.

In one run on one machine, with the trained model under ``--out``: the FE's wall time for
one profile (serial, this process); the reduced model's online time for the same profile
(after compilation); its slowest history of the validation set; a batch of random histories
of the what-if family (``random:seed=N``) in one call, and how many converged; the first
call in a new process (start-up, loading the compiled program, the solve); a warm
``pennate query`` (a new process); one force inference (``pennate infer``'s fit, after
compilation, and the command in a new process) from the main job's FE strains of
:data:`INFER_PROFILE`. It prints the table with the ratios and the targets,
then where a step's time goes and the floor that puts under a profile (:mod:`rom.bench.costs`),
and the online stage in single precision beside double (:mod:`rom.bench.precision`).
With ``validate``, also the trust on the validation set (:mod:`rom.training.validate`).
"""

from __future__ import annotations

import logging
import subprocess
import sys
import time
from pathlib import Path

from fullfe.base.layout import rom_file
from fullfe.muscle.model import MuscleModel
from fullfe.muscle.profiles import get_profile
from rom.bench.costs import best_wall, print_costs, step_costs
from rom.bench.precision import compare_precision, print_precision
from rom.reduced.model import activation_history
from rom.reduction.io import load_reductor
from rom.reduction.snapshots import fe_snapshots
from rom.training.greedy import validation_specs
from rom.training.pipeline import TIMED_PROFILE

log = logging.getLogger(__name__)

INFER_PROFILE, INFER_COLUMNS = "NL10_A0.5", ("D_e1", "E_e1")
"""The inference rows fit the FE's strains of this profile (``pennate infer``'s example)."""

PRECISION_PROFILES = (TIMED_PROFILE, "NL10_A1.0", "random:seed=3")
"""Where single precision is measured against double."""

FIRST_CALL = ("import time; t0 = time.perf_counter(); from fullfe import "
              "enable_compilation_cache; enable_compilation_cache(); from rom.reduction.io import "
              "load_rom; m = load_rom({path!r}); s = m.solve_exported({name!r}); "
              "print(time.perf_counter() - t0)")


def _process(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return time.perf_counter() - t0


class Table:
    """The printed table: label, wall time, ratio to the FE, target."""

    def __init__(self):
        print(f"\n{'':<58} {'wall (s)':>10} {'FE / this':>10}  target", flush=True)

    def row(self, label: str, wall: float, ratio: float | None, target: str = "") -> None:
        """``ratio`` None: a row that is not a stand-in for an FE run (no ratio)."""
        r = "" if ratio is None else f"{ratio:.1f}"
        print(f"{label:<58} {wall:>10.3f} {r:>10}  {target}", flush=True)


def bench_rom(fom: MuscleModel, out: Path, batch: int = 1000, repeat: int = 3,
              cli: bool = True, validate: bool = False) -> dict:
    """Measure and print the table (stdout); returns the numbers."""
    path = rom_file(out)
    if not path.is_file():
        raise ValueError(f"no reduced model at '{path}': run `pennate rom train --from {out}`")
    model = load_reductor(path, fom).reduce()
    log.info(f"reduced model {path}: {model.n_modes} modes, {model.op.n_points} cubature "
             f"points of {4 * fom.mesh.t.shape[1]}")
    name = TIMED_PROFILE
    fe_snapshots(fom, name)  # compiles the FE kernels
    fe_s = min(fe_snapshots(fom, name).wall_s for _ in range(repeat))
    model.solve(name)  # compiles the reduced solve
    rom_s = best_wall(lambda: model.solve(name), repeat)
    table, res = Table(), {"profile": name, "fe_s": fe_s, "rom_s": rom_s}
    table.row(f"FE, one profile ({name}, serial)", fe_s, 1.0)
    table.row("reduced, the same profile (after compilation)", rom_s, fe_s / rom_s, ">= 50")
    walls = {}
    for spec in validation_specs():
        a = activation_history(get_profile(spec), model.times)
        walls[spec] = best_wall(lambda a=a: model.solve(a), 1)
    slow = max(walls, key=walls.get)
    res.update(slowest=slow, slowest_s=walls[slow])
    table.row(f"reduced, slowest validation history ({slow})", walls[slow],
              fe_s / walls[slow], ">= 25")
    res.update(_batch(model, batch, fe_s, table))
    data = out / "fe" / INFER_PROFILE / "timeseries.csv"  # the main job's: what a scan measures
    if data.is_file():
        res.update(_infer(model, data, repeat, table))
    else:
        log.info(f"no {data}: the inference rows need the main job's FE results")
        data = None
    if cli:
        res.update(_processes(path, out, fe_s, table, data))
    res["costs"] = step_costs(model, name)
    print_costs(res["costs"], fe_s, rom_s)
    res["precision"] = compare_precision(model, PRECISION_PROFILES)
    print_precision(res["precision"])
    if validate:
        from rom.training.validate import validate as run_validation

        res["validation"] = run_validation(model, fom, out)
        v = res["validation"]
        print(f"\nvalidation: {v['within']} of {v['histories']} within the targets "
              f"({v['within_share']:.0%}); {v['misses']} misses; {v['false_alarms']} flagged "
              f"within the targets ({v['false_alarm_share']:.0%}); {v['flagged']} flagged")
        print_bounds(v["bounds"])
    return res


def print_bounds(b: dict) -> None:
    """The validation's coverage and effectivity per group (stdout)."""
    print(f"{'group':<8} {'histories':>9} {'no bound':>9} {'coverage':>9} "
          f"{'median bound/error':>19} {'largest finite':>15}   targets: coverage >= 95 %, "
          f"median <= 10")
    for g, v in b.items():
        print(f"{g:<8} {v['histories']:>9} {v['outside']:>9} {v['coverage']:>9.0%} "
              f"{v['median_effectivity']:>19.2f} {v['max_finite_effectivity']:>15.3g}",
              flush=True)


def _batch(model, n: int, fe_s: float, table: Table) -> dict:
    specs = [f"random:seed={100000 + i}" for i in range(n)]
    A = [activation_history(get_profile(s), model.times) for s in specs]
    t0 = time.perf_counter()
    outs = model.solve_many(A)
    wall = time.perf_counter() - t0
    ok = int(sum(o.all_converged for o in outs))
    table.row(f"reduced, {n} random histories in one call ({ok} converged)", wall,
              fe_s / wall, f"<= {20 * fe_s:.0f} s (20 FE)")
    return {"batch": n, "batch_s": wall, "batch_converged": ok}


def _infer(model, data: Path, repeat: int, table: Table) -> dict:
    """One force inference (:class:`~rom.inference.force.ForceInference`, noise estimated as
    ``pennate infer`` does) from the FE's strains in ``data``, after its compilation."""
    from fullfe.muscle.history import History
    from rom.inference.force import ForceInference
    from rom.inference.measurements import Measurements

    m = Measurements.from_history(History.from_csv(data), INFER_COLUMNS)
    ForceInference(model).fit(m)  # compiles the solve and the fit's Jacobian
    wall = best_wall(lambda: ForceInference(model).fit(m), repeat)
    table.row(f"one `pennate infer` fit ({', '.join(INFER_COLUMNS)} of {INFER_PROFILE})", wall,
              None, "<= 3 s")
    return {"infer_s": wall}


def _processes(path: Path, out: Path, fe_s: float, table: Table,
               data: Path | None = None) -> dict:
    first = [sys.executable, "-c", FIRST_CALL.format(path=str(path), name=TIMED_PROFILE)]
    _process(first)  # the compiled program into the cache
    first_s = _process(first)
    table.row("first call in a new process (start, load, solve)", first_s, fe_s / first_s,
              "<= 3 s")
    cmd = [sys.executable, "-m", "analysis.cli", "query", "--profile", TIMED_PROFILE, "--out",
           str(out), "--no-fallback"]
    subprocess.run(cmd, capture_output=True)  # warms the cache
    t0 = time.perf_counter()
    subprocess.run(cmd, capture_output=True)  # exit status 1 if untrusted: still timed
    cli_s = time.perf_counter() - t0
    table.row("warm `pennate query` (a new process)", cli_s, fe_s / cli_s, f"<= {fe_s / 2:.1f} s")
    served_s = _served_query(cmd)
    table.row("`pennate query`, a new process, `pennate serve` resident", served_s,
              fe_s / served_s, f"<= {min(3.0, fe_s / 2):.1f} s")
    res = {"first_call_s": first_s, "cli_s": cli_s, "served_s": served_s}
    if data is not None:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            infer = [sys.executable, "-m", "analysis.cli", "infer", "--data", str(data),
                     "--columns", ",".join(INFER_COLUMNS), "--rom", str(path), "--out", tmp]
            _process(infer)  # the exported programs into the cache
            res["infer_cli_s"] = _process(infer)
        table.row("`pennate infer` in a new process (start, load, fit, files)",
                  res["infer_cli_s"], None)
    return res


def _served_query(cmd: list[str]) -> float:
    """The wall time of the query ``cmd`` (a new process) answered by a resident process
    (``pennate serve``, started here on a private socket folder and stopped after)."""
    import os
    import signal
    import tempfile

    with tempfile.TemporaryDirectory() as run:
        env = {**os.environ, "XDG_RUNTIME_DIR": run}
        i = cmd.index("query")
        serve = cmd[:i] + ["serve", "--out", cmd[cmd.index("--out") + 1], "--idle", "600"]
        server = subprocess.Popen(serve, env=env, stderr=subprocess.PIPE, text=True)
        try:
            for line in server.stderr:  # its log: ready when it says where it serves
                if line.startswith("serving"):
                    log.info(line.rstrip())
                    break
            else:
                raise RuntimeError(f"`pennate serve` stopped (status {server.wait()})")
            subprocess.run(cmd, env=env, capture_output=True)  # the first query: not timed
            t0 = time.perf_counter()
            done = subprocess.run(cmd, env=env, capture_output=True, text=True)
            wall = time.perf_counter() - t0
        finally:
            server.send_signal(signal.SIGTERM)
            server.communicate(timeout=60)
    if "answered by `pennate serve`" not in done.stderr or done.returncode not in (0, 1):
        raise RuntimeError(f"the served query failed: {done.stderr}")
    return wall
