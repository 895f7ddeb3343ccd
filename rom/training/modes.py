"""The cubature points a reduced model needs, against its modes and its error.

For each number of POD modes and each cubature tolerance: the Gauss points the empirical
cubature selects (and in how many elements), its training residual, the worst errors on the
held-out Table-4 profiles, and the online time per profile. It reads the FE results of an
output folder (``pennate fe --out OUT`` first)::

    python -m rom.training.modes --from out --modes 10,20,30,40 --rtol 1e-3,3e-4,1e-4

and prints one JSON row per combination (rom/ROM.md's table comes from it).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from fullfe import enable_compilation_cache
from fullfe.base.config import load_config
from fullfe.base.layout import profile_folder
from fullfe.muscle.model import build_model
from fullfe.muscle.profiles import PROFILE_NAMES
from rom.estimate.errors import TARGETS, output_errors, summary
from rom.reduction.cubature import cubature_weights, training_forces
from rom.reduction.pod import pod
from rom.reduction.reductor import GalerkinReductor
from rom.reduction.settings import RomSettings
from rom.reduction.snapshots import snapshot_matrix
from rom.training.fit import fe_results


def points_study(fom, out: Path, modes=(10, 20, 30, 40), rtols=(1e-3, 3e-4, 1e-4)) -> list:
    """One row per (modes, rtol): points, elements, residual, worst held-out errors, time."""
    settings = RomSettings.from_config(fom.cfg)
    names = [n for n in PROFILE_NAMES if (profile_folder(out, n) / "snapshots.npz").is_file()]
    snaps = dict(zip(names, fe_results(fom, out, names), strict=True))
    train = [snaps[n] for n in settings.training]
    held = [n for n in names if n not in settings.training]
    forces = training_forces(fom, train, settings.cubature_stride)
    basis_all, _ = pod(snapshot_matrix(train, ~fom.problem.constrained(), settings.normalize),
                       modes=max(modes), rtol=settings.pod_rtol)
    rows = []
    for r in modes:
        basis = basis_all[:, :r]
        for rtol in rtols:
            w, info = cubature_weights(GalerkinReductor(fom, basis), forces, rtol)
            rom = GalerkinReductor(fom, basis, w).reduce()
            worst, walls = {q: 0.0 for q in TARGETS}, []
            for name in held:
                rom.solve(name)  # compile
                sol = rom.solve(name)
                walls.append(sol.wall_s)
                e = summary(output_errors(sol.history, snaps[name].history))
                worst = {q: max(worst[q], e[q] if sol.all_converged else np.inf)
                         for q in TARGETS}
            row = {"modes": r, "rtol": rtol, "points": info["points"],
                   "elements": info["elements"], "residual": info["residual"],
                   "worst": worst, "rom_s": float(np.median(walls))}
            print(json.dumps(row), flush=True)
            rows.append(row)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="out", default="out", help="folder with the FE results")
    ap.add_argument("--config", default=None, help="the configuration of the FE results")
    ap.add_argument("--modes", default="10,20,30,40")
    ap.add_argument("--rtol", default="1e-3,3e-4,1e-4")
    args = ap.parse_args(argv)
    enable_compilation_cache()
    t0 = time.perf_counter()
    points_study(build_model(load_config(args.config)), Path(args.out),
                 tuple(int(m) for m in args.modes.split(",")),
                 tuple(float(x) for x in args.rtol.split(",")))
    print(json.dumps({"total_s": time.perf_counter() - t0}))


if __name__ == "__main__":
    main()
