"""Accuracy and speed of the reduced model against the full one on held-out profiles.

Run, e.g. (the coarse model of fullfe/MODEL.md's notes: 212 elements, 50 steps)::

    python -m rom.study --mesh 8,16,2 --steps 50 --modes 8,20 --out study.json

Errors are, per output, the largest deviation over time divided by the largest magnitude of
the full model's history (for a RoI quantity: the worst of the five RoIs).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from fullfe import enable_compilation_cache
from fullfe.config import load_config
from fullfe.model import build_model
from fullfe.profiles import PROFILE_NAMES

from .ecsw import ecsw_weights
from .errors import output_errors as errors_by_output
from .errors import summary
from .evaluate import TIMED_PROFILE
from .pod import pod
from .products import energy_product, mass_product
from .reductor import GalerkinReductor
from .settings import RomSettings
from .snapshots import fe_snapshots, snapshot_matrix

ERROR_GROUPS = {"force": ("force",), "p": ("p",), "p_hyd": ("p_hyd",),
                "strain": ("e1", "e3", "gmax", "evol")}


def output_errors(sol, fe) -> dict[str, float]:
    """Worst relative errors of the force, the pressures and the strains (over the RoIs) of
    a reduced solution against FE snapshots."""
    worst = summary(errors_by_output(sol.history, fe.history))
    return {name: max(worst[q] for q in qs) for name, qs in ERROR_GROUPS.items()}


def product_matrix(name: str, problem):
    return {"euclidean": lambda p: None, "mass": mass_product, "energy": energy_product}[name](
        problem)


def timed_solve(rom, profile, repeat: int = 2) -> tuple[dict, float]:
    """The outputs of ``profile`` and the best wall time after the first (compiling) call."""
    out = rom.solve(profile)
    best = np.inf
    for _ in range(repeat):
        out = rom.solve(profile)
        best = min(best, out.wall_s)
    return out, float(best)


def batch_timing(rom, profiles=PROFILE_NAMES) -> dict:
    """Wall time per profile of one vmapped solve of ``profiles`` (after compilation), and
    whether every step of every profile converged."""
    rom.solve_many(list(profiles))
    t0 = time.perf_counter()
    outs = rom.solve_many(list(profiles))
    wall = time.perf_counter() - t0
    return {"profiles": len(profiles), "per_profile_s": wall / len(profiles),
            "converged": bool(all(o.all_converged for o in outs))}


def accuracy_study(fom, train=None, test=(TIMED_PROFILE,), modes=(8, 20),
                   ecsw_rtol: float | None = None, product: str = "euclidean",
                   batch: bool = True, normalize: bool = False) -> dict:
    """POD-Galerkin (and ECSW) errors on ``test`` profiles for each basis size in ``modes``;
    ``train`` defaults to the configuration's ``[rom] training``."""
    t0 = time.perf_counter()
    settings = RomSettings.from_config(fom.cfg)
    train = settings.training if train is None else train
    ecsw_rtol = settings.ecsw_rtol if ecsw_rtol is None else ecsw_rtol
    train_s = [fe_snapshots(fom, p) for p in train]
    test_s = [fe_snapshots(fom, p) for p in test]
    fe_time = float(np.mean([s.wall_s for s in train_s + test_s]))
    free = ~fom.problem.constrained()
    basis_all, sv = pod(snapshot_matrix(train_s, free, normalize),
                        product_matrix(product, fom.problem), rtol=1e-14)
    rows, batches = [], []
    for r in modes:
        basis = basis_all[:, :r]
        variants = [("galerkin", None, {})]
        if ecsw_rtol > 0:
            w, info = ecsw_weights(GalerkinReductor(fom, basis), train_s, ecsw_rtol)
            variants.append(("ecsw", w, info))
        for name, w, info in variants:
            red = GalerkinReductor(fom, basis, w)
            rom = red.reduce()
            for fe in test_s:
                out, wall = timed_solve(rom, fe.name)
                row = {"modes": int(r), "hyper": name, "profile": fe.name,
                       "evaluated": int(sum(g.weight.shape[0] for g in rom.op.groups)),
                       "converged": out.all_converged, "rom_s": wall,
                       "fe_s": fe.wall_s, **output_errors(out, fe)}
                if info:
                    row.update(sampled=int(info["sampled"].size),
                               ecsw_residual=float(info["residual"]))
                rows.append(row)
                print(json.dumps(row), flush=True)
            if batch and r == max(modes):
                timing = {"modes": int(r), "hyper": name, **batch_timing(rom)}
                print(json.dumps(timing), flush=True)
                batches.append(timing)
    return {"n_elements": int(fom.mesh.t.shape[1]), "steps": int(fom.times().size - 1),
            "n_free": int(free.sum()), "train": list(train), "test": list(test),
            "product": product, "normalize": normalize, "singular_values": sv[:60].tolist(),
            "fe_mean_s": fe_time,
            "total_s": time.perf_counter() - t0, "rows": rows,
            "batch": batches}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default="4,8,1", help="n_fibre,n_along,n_strip")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--modes", default="8,20")
    ap.add_argument("--test", default=TIMED_PROFILE, help="comma-separated profiles")
    ap.add_argument("--ecsw-rtol", type=float, default=None,
                    help="default: the configuration's; <= 0: no ECSW")
    ap.add_argument("--product", default="euclidean", choices=["euclidean", "mass", "energy"])
    ap.add_argument("--normalize", action="store_true", help="unit-norm snapshots in the POD")
    ap.add_argument("--no-batch", action="store_true", help="skip the vmapped timing")
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    args = ap.parse_args(argv)
    enable_compilation_cache()
    nf, na, ns = (int(x) for x in args.mesh.split(","))
    fom = build_model(load_config(mesh={"n_fibre": nf, "n_along": na, "n_strip": ns},
                                  time={"steps": args.steps}))
    res = accuracy_study(fom, test=tuple(args.test.split(",")),
                         modes=tuple(int(m) for m in args.modes.split(",")),
                         ecsw_rtol=args.ecsw_rtol,
                         product=args.product, batch=not args.no_batch,
                         normalize=args.normalize)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
