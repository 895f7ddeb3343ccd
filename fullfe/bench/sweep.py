"""``pennate bench fe``: the default-mesh sweep timed, and where one profile's time goes.

Prints (1) the wall time of the whole sweep (all profiles, in parallel over processes, fresh
output folder), (2) per profile: wall time, Newton iterations per step, sub-steps, and (3) a
profile of one run in this process split into material/element kernels, sparse scatter,
linear solve, state update, output sampling and file writing.
"""

from __future__ import annotations

import cProfile
import os
import pstats
import tempfile
import time
from pathlib import Path

from fullfe.base.config import load_config
from fullfe.base.io import read_json
from fullfe.base.layout import profile_folder
from fullfe.muscle.profiles import PROFILE_NAMES, get_profile

TARGET_SWEEP_S = 60.0
TARGET_PROFILE_S = 8.0
# (label, function names whose cumulative time is that part), most specific first
PARTS = [
    ("element kernels (JAX: material + element)", [("assembly.py", "element_blocks")]),
    ("linear solve (SuperLU)", [("newton.py", "__call__"), ("linsolve.py", "spsolve")]),
    ("state update after convergence", [("assembly.py", "update_states")]),
    ("output sampling (RoIs, lines, fields)", [("run.py", "__call__"), ("run.py", "_outputs")]),
    ("writing files (CSV, NPZ, VTU)", [("run.py", "write_profile")]),
]


def _cum(stats: pstats.Stats, where: tuple[str, str]) -> float:
    """Cumulative time of the function ``name`` defined in a file ending with ``suffix``."""
    suffix, func = where
    return sum(ct for (file, _, name), (_, _, _, ct, _) in stats.stats.items()
               if name == func and file.endswith(suffix))


def _calls(stats: pstats.Stats, where: tuple[str, str]) -> int:
    """How many times the function ``name`` in a file ending with ``suffix`` was called."""
    suffix, func = where
    return sum(nc for (file, _, name), (_, nc, _, _, _) in stats.stats.items()
               if name == func and file.endswith(suffix))


def _breakdown(profile: str, cfg) -> tuple[list[tuple[str, float]], dict]:
    from fullfe.muscle.model import build_model
    from fullfe.runs.run import run_profile

    model = build_model(cfg)
    run_profile(model, get_profile(profile))  # compile (or load the compiled kernels)
    pr = cProfile.Profile()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        pr.enable()
        run_profile(model, get_profile(profile), out=Path(tmp))
        pr.disable()
        total = time.perf_counter() - t0
    st = pstats.Stats(pr)
    rows, accounted = [], 0.0
    sampled = _cum(st, ("run.py", "_outputs"))  # the recorder samples when the files are written
    for label, funcs in PARTS:
        t = max(_cum(st, f) for f in funcs)
        if label.startswith("output sampling"):
            t = sum(_cum(st, f) for f in funcs)
        elif label.startswith("writing files"):
            t -= sampled
        rows.append((label, t))
        accounted += t
    residual_total = _cum(st, ("assembly.py", "residual_tangent"))
    kern = rows[0][1]
    rows.insert(1, ("sparse scatter + Python around the kernels", max(residual_total - kern, 0)))
    accounted += rows[1][1]
    rows.append(("other (Newton loop, predictor, Python)", max(total - accounted, 0.0)))
    rows.append(("total", total))
    calls = {"residual + tangent evaluations": _calls(st, ("assembly.py", "element_blocks")),
             "residual-only evaluations": _calls(st, ("assembly.py", "residual")),
             "linear solves": _calls(st, ("newton.py", "__call__"))}
    return rows, calls


def bench_fe(jobs: int | None = None, profiles: str = "all", steps: int | None = None) -> int:
    from fullfe.runs.sweep import run_sweep

    overrides = {} if steps is None else {"time": {"steps": steps}}
    cfg = load_config(**overrides)
    names = list(PROFILE_NAMES) if profiles == "all" else profiles.split(",")
    jobs = jobs or os.cpu_count() or 1
    print(f"pennate bench fe: {len(names)} profiles, {cfg['time']['steps']} steps, default mesh "
          f"({cfg['mesh']}), {jobs} process(es), {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        failures = run_sweep([get_profile(n) for n in names], cfg, Path(tmp), jobs=jobs)
        sweep = time.perf_counter() - t0
        metas = [read_json(profile_folder(tmp, n) / "meta.json") for n in names]
    print(f"\n{'profile':12s} {'wall s':>8s} {'Newton/step':>12s} {'sub-steps':>10s}")
    for n, m in zip(names, metas, strict=True):
        if m:
            print(f"{n:12s} {m['wall_s']:8.2f} {m['newton_iterations'] / m['steps']:12.2f} "
                  f"{m['substeps']:10d}")
    done = [m for m in metas if m]
    mean = sum(m["wall_s"] for m in done) / max(len(done), 1)
    print(f"\nsweep wall time (processes started, kernels loaded or compiled, files written): "
          f"{sweep:.1f} s   target {TARGET_SWEEP_S:.0f} s   ratio {sweep / TARGET_SWEEP_S:.2f}")
    print(f"mean solve time per profile (in its process): {mean:.2f} s   target "
          f"{TARGET_PROFILE_S:.0f} s   ratio {mean / TARGET_PROFILE_S:.2f}")
    if failures:
        print(f"FAILED: {[f['profile']['name'] for f in failures]}")
    print(f"\nwhere the time goes, one profile ({names[-1]}) in this process, after compilation:")
    rows, calls = _breakdown(names[-1], cfg)
    for label, t in rows:
        print(f"  {label:46s} {t:7.2f} s")
    print("  " + ", ".join(f"{label}: {n}" for label, n in calls.items()))
    return 1 if failures else 0
