"""``pennate bench rom``: the reduced model's speed against the FE, measured side by side.

In one run on one machine: the FE wall time per profile (serial, this process), the reduced
model's online time per profile after compilation (the model's 100 steps), its compile time
(first call), the throughput of a batch of random profiles (one call; ``vmap`` chunks or a
sequential loop inside the call), and the wall time of a CLI query with a warm compilation
cache (a fresh ``pennate query`` process). It needs a trained model under ``--out``
(``pennate rom train``) and prints a table with the ratios.
"""

from __future__ import annotations

import logging
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from fullfe.model import MuscleModel

from .evaluate import TIMED_PROFILE
from .io import load_reductor
from .snapshots import fe_snapshots
from .train import rom_path

log = logging.getLogger(__name__)


def random_profiles(n: int, times: np.ndarray, seed: int = 0) -> np.ndarray:
    """``n`` random activation histories (n, nt) of the Table-4 families and between them:
    linear ``A0 t/T`` or non-linear ``A0 (1 - exp(-k t/T))`` with ``k`` uniform in [5, 10],
    ``A0`` uniform in [0.1, 1] (inside the default training envelope)."""
    rng = np.random.default_rng(seed)
    s = ((times - times[0]) / (times[-1] - times[0]))[None, :]
    A0 = rng.uniform(0.1, 1.0, n)[:, None]
    k = rng.uniform(5.0, 10.0, n)[:, None]
    linear = rng.random(n)[:, None] < 1 / 3
    return A0 * np.where(linear, s, 1.0 - np.exp(-k * s))


def _best(f, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def bench_rom(fom: MuscleModel, out: Path, batch: int = 1000, batch_sizes=(None,),
              repeat: int = 3, cli: bool = True) -> dict:
    """Measure and print the table (stdout); returns the numbers."""
    path = rom_path(out)
    if not path.is_file():
        raise ValueError(f"no reduced model at '{path}': run `pennate rom train --from {out}`")
    model = load_reductor(path, fom).reduce()
    name = TIMED_PROFILE
    log.info(f"reduced model {path}: {model.n_modes} modes, "
        f"{sum(model.op.n_weighted)} weighted elements (padded) of {fom.mesh.t.shape[1]}")
    fe_snapshots(fom, name)  # compiles the FE kernels
    fe_s = min(fe_snapshots(fom, name).wall_s for _ in range(repeat))
    t0 = time.perf_counter()
    model.solve(name)
    first = time.perf_counter() - t0
    rom_s = _best(lambda: model.solve(name), repeat)
    print(f"\n{'':<62} {'wall (s)':>10} {'FE / this':>10}")

    def row(label, wall, ratio):
        print(f"{label:<62} {wall:>10.3f} {ratio:>10.1f}", flush=True)

    row("FE, one profile (serial)", fe_s, 1.0)
    row("reduced, one profile (after compilation)", rom_s, fe_s / rom_s)
    row("reduced, first call (compilation + solve)", first, fe_s / first)
    res = {"profile": name, "fe_s": fe_s, "rom_s": rom_s, "compile_s": first - rom_s,
           "speedup": fe_s / rom_s}
    A = random_profiles(batch, model.times)
    for bs in batch_sizes:
        t0 = time.perf_counter()  # includes compiling for this batch shape (first row: ~15 s)
        outs = model.solve_many(A, batch_size=bs)
        wall = time.perf_counter() - t0
        ok = int(sum(o.all_converged for o in outs))
        label = "one at a time" if bs is None else f"vmap chunks of {bs}"
        row(f"reduced, {batch} random profiles ({label}; {ok} converged; incl. compile)", wall,
            fe_s * batch / wall)
        res[f"batch_s[{label}]"] = wall
    if cli:
        cmd = [sys.executable, "-m", "analysis.cli", "query", "--profile", name, "--out",
               str(out)]
        subprocess.run(cmd, check=True, capture_output=True)  # warms the cache
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        res["cli_s"] = time.perf_counter() - t0
        row("CLI query, warm compilation cache (new process)", res["cli_s"],
            fe_s / res["cli_s"])
    print("\ntargets: reduced >= 100x the FE per profile; 1,000 profiles < 10 s; CLI query < 3 s")
    return res
