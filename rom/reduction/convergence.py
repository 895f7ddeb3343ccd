"""As the step shrinks, the reduced model with every mode and every element converges to the
full model: the observed order of the diffrax-integrated reduced DAE (lagged fibre rate
included) against a fine full-model reference.

Run (about a minute; a coarse mesh so that the full basis is small)::

    python -m rom.reduction.convergence

It prints, per step count n, the force error against the full model at ``4 n_max`` steps
(sampled at the coarsest grid's instants, relative to the peak force), the observed order
log2(e_n / e_2n), and the difference from the full model at the same steps (the lag's error).
"""

from __future__ import annotations

import argparse

import numpy as np

from fullfe import enable_compilation_cache
from fullfe.base.config import load_config
from fullfe.muscle.model import build_model
from rom.reduction.reductor import GalerkinReductor
from rom.reduction.snapshots import fe_snapshots


def time_convergence(steps=(10, 20, 40, 80), profile: str = "NL10_A0.3",
                     mesh=(4, 8, 1)) -> list[dict]:
    nf, na, ns = mesh
    base = {"mesh": {"n_fibre": nf, "n_along": na, "n_strip": ns}}
    coarse = min(steps)
    ref_steps = 4 * max(steps)
    ref = fe_snapshots(build_model(load_config(**base, time={"steps": ref_steps})), profile)
    peak = float(np.max(np.abs(ref.history.force)))
    rows = []
    for n in steps:
        fom = build_model(load_config(**base, time={"steps": n}))
        red = GalerkinReductor(fom, np.eye(int((~fom.problem.constrained()).sum())))
        rom = red.reduce().solve(profile)
        fe = fe_snapshots(fom, profile)
        at = slice(None, None, n // coarse)
        ref_at = ref.history.force[:: ref_steps // coarse]
        force = rom.history.force
        rows.append({"steps": n, "rom_vs_ref": float(np.max(np.abs(force[at] - ref_at)) / peak),
                     "fe_vs_ref": float(np.max(np.abs(fe.history.force[at] - ref_at)) / peak),
                     "rom_vs_fe": float(np.max(np.abs(force - fe.history.force)) / peak),
                     "converged": rom.all_converged})
    for a, b in zip(rows, rows[1:], strict=False):
        b["order"] = float(np.log2(a["rom_vs_ref"] / b["rom_vs_ref"]))
    return rows


def successive_orders(steps=(10, 20, 40), profile: str = "NL10_A0.3", mesh=(4, 8, 1)
                      ) -> list[dict]:
    """As :func:`time_convergence` without a fine reference: the force at the coarsest grid's
    instants for each step count, the order from successive differences
    log2(|f_n - f_2n| / |f_2n - f_4n|), and the difference from the FE at the same steps."""
    nf, na, ns = mesh
    base = {"mesh": {"n_fibre": nf, "n_along": na, "n_strip": ns}}
    coarse = min(steps)
    rows, forces = [], []
    for n in steps:
        fom = build_model(load_config(**base, time={"steps": n}))
        red = GalerkinReductor(fom, np.eye(int((~fom.problem.constrained()).sum())))
        sol = red.reduce().solve(profile)
        fe = fe_snapshots(fom, profile).history.force
        force = sol.history.force
        forces.append(force[:: n // coarse])
        rows.append({"steps": n, "converged": sol.all_converged,
                     "rom_vs_fe": float(np.max(np.abs(force - fe)) / np.max(np.abs(fe)))})
    diffs = [np.max(np.abs(b - a)) for a, b in zip(forces, forces[1:], strict=False)]
    for k in range(1, len(diffs)):
        rows[k + 1]["order"] = float(np.log2(diffs[k - 1] / diffs[k]))
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", default="10,20,40,80")
    args = ap.parse_args(argv)
    enable_compilation_cache()
    rows = time_convergence(tuple(int(s) for s in args.steps.split(",")))
    print(f"{'steps':>6} {'ROM vs ref':>12} {'order':>6} {'FE vs ref':>12} {'ROM vs FE':>12}")
    for r in rows:
        print(f"{r['steps']:>6} {r['rom_vs_ref']:>12.3e} {r.get('order', float('nan')):>6.2f} "
              f"{r['fe_vs_ref']:>12.3e} {r['rom_vs_fe']:>12.3e}")


if __name__ == "__main__":
    main()
