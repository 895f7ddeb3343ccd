"""As the step shrinks, the reduced model with every mode and every element converges to the
full model: the observed order of the diffrax-integrated reduced DAE (lagged fibre rate
included) against a fine full-model reference.

Run (about a minute; a coarse mesh so that the full basis is small)::

    python -m rom.convergence

It prints, per step count n, the force error against the full model at ``4 n_max`` steps
(sampled at the coarsest grid's instants, relative to the peak force), the observed order
log2(e_n / e_2n), and the difference from the full model at the same steps (the lag's error).
"""

from __future__ import annotations

import argparse

import numpy as np

from fullfe import enable_compilation_cache
from fullfe.config import load_config
from fullfe.model import build_model

from .reductor import GalerkinReductor
from .snapshots import fe_snapshots


def time_convergence(steps=(10, 20, 40, 80), profile: str = "NL10_A0.3",
                     mesh=(4, 8, 1)) -> list[dict]:
    nf, na, ns = mesh
    base = {"mesh": {"n_fibre": nf, "n_along": na, "n_strip": ns}}
    coarse = min(steps)
    ref_steps = 4 * max(steps)
    ref = fe_snapshots(build_model(load_config(**base, time={"steps": ref_steps})), profile)
    peak = float(np.max(np.abs(ref.force)))
    rows = []
    for n in steps:
        fom = build_model(load_config(**base, time={"steps": n}))
        red = GalerkinReductor(fom, np.eye(int((~fom.problem.constrained()).sum())))
        rom = red.reduce().solve(profile)
        fe = fe_snapshots(fom, profile)
        at = slice(None, None, n // coarse)
        ref_at = ref.force[:: ref_steps // coarse]
        rows.append({"steps": n, "rom_vs_ref": float(np.max(np.abs(rom["force"][at] - ref_at))
                                                     / peak),
                     "fe_vs_ref": float(np.max(np.abs(fe.force[at] - ref_at)) / peak),
                     "rom_vs_fe": float(np.max(np.abs(rom["force"] - fe.force)) / peak),
                     "converged": bool(rom["converged"].all())})
    for a, b in zip(rows, rows[1:], strict=False):
        b["order"] = float(np.log2(a["rom_vs_ref"] / b["rom_vs_ref"]))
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
