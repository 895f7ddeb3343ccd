"""Mesh and time-step convergence of the muscle model (issue: verified, with numbers).

``python -m fullfe.verification.convergence [mesh|steps|all]`` prints the tables that
fullfe/ENGINE.md quotes: peak force and the RoI strains at t = 1 on a sequence of meshes (each
refined twice in each direction), and the peak force for 50, 100, 200, 400 steps.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from fullfe.base.config import load_config
from fullfe.muscle.history import ROI_NAMES, roi_column
from fullfe.muscle.model import build_model
from fullfe.muscle.profiles import get_profile
from fullfe.runs.run import run_profile

STRAINS = ("e1", "gmax", "evol")


def _run(profile: str, mesh_scale: float = 1.0, steps: int | None = None, **overrides) -> dict:
    base = load_config()
    m = base["mesh"]
    mesh = {k: max(1, round(m[k] * mesh_scale)) for k in ("n_fibre", "n_along", "n_strip")}
    over = {"mesh": mesh, **overrides}
    if steps is not None:
        over["time"] = {"steps": steps}
    model = build_model(load_config(**over))
    rec = {}
    t0 = time.perf_counter()
    s = run_profile(model, get_profile(profile), progress=None, recorder=rec)
    h = rec["history"]
    out = {"elements": s["n_elements"], "peak_force": s["peak_force"], "wall_s":
           time.perf_counter() - t0, "iterations": s["newton_iterations"]}
    for r in ROI_NAMES:
        for q in STRAINS:
            out[roi_column(r, q)] = float(h.series(q, r)[-1])
    return out


def mesh_study(profiles=("NL10_A1.0", "L_A0.5"), scales=(0.5, 1.0, 2.0)) -> list[dict]:
    results = []
    for p in profiles:
        runs = [_run(p, s) for s in scales]
        ref = runs[-1]
        for s, r in zip(scales, runs, strict=True):
            err_f = abs(r["peak_force"] / ref["peak_force"] - 1)
            err_s = max(abs(r[k] / ref[k] - 1) for k in ref if k[2:] in STRAINS)
            results.append({"profile": p, "scale": s, **r, "force_rel_err": err_f,
                            "strain_max_rel_err": err_s})
            print(f"{p:10s} mesh x{s:<4} {r['elements']:5d} elements  peak force "
                  f"{r['peak_force']:.6g} N  rel. diff. to finest: force {err_f:.2e}, "
                  f"RoI strains (max) {err_s:.2e}   [{r['wall_s']:.1f} s]", flush=True)
    return results


def step_study(profile="NL10_A1.0", steps=(25, 50, 100, 200, 400)) -> list[dict]:
    runs = [_run(profile, steps=n) for n in steps]
    ref = runs[-1]
    out = []
    for n, r in zip(steps, runs, strict=True):
        err = abs(r["peak_force"] / ref["peak_force"] - 1)
        out.append({"steps": n, **r, "force_rel_err": err})
        print(f"{profile} {n:4d} steps  peak force {r['peak_force']:.8g} N  rel. diff. to "
              f"{steps[-1]} steps {err:.2e}   [{r['wall_s']:.1f} s]", flush=True)
    forces = np.array([r["peak_force"] for r in runs])
    diffs = np.abs(np.diff(forces))  # successive differences: no reference solution needed
    if diffs.size >= 2 and np.all(diffs > 0):
        orders = np.log(diffs[:-1] / diffs[1:]) / np.log(np.array(steps[1:-1]) / steps[:-2])
        print("observed order from successive differences: "
              + ", ".join(f"{o:.2f}" for o in orders))
    return out


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "all"
    if what in ("mesh", "all"):
        mesh_study()
    if what in ("steps", "all"):
        step_study()
