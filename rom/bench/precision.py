"""Single against double precision for the online stage, measured side by side
(``pennate bench rom``).

The operator, the materials' constants, the time grid and the activation are cast to float32
(:func:`rom.reduced.operator.cast`; the offline stage stays float64) and the same solve is run
under Newton tolerances from the full model's to looser ones. Newton's absolute floors are
float32's own (:data:`FLOORS`): the float64 floors (1e-9 N, 1e-10 cm) lie below single
precision's round-off. Each row gives whether every step converged, the wall time (best of
``repeat``) and the largest deviation of the force and of the RoI pressure from the float64
answer, relative to the float64 answer's largest value.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from rom.bench.costs import best_wall
from rom.reduced import operator as opr
from rom.reduced.dynamics import solve
from rom.reduced.model import activation_history

FLOORS = {"ratol": 1e-6, "xatol": 1e-7}
"""Newton's absolute floors in single precision: the residual (N) and the correction (cm)."""


def _timed(args, ctl, repeat: int):
    out = jax.block_until_ready(solve(*args, ctl))  # compiles
    best = best_wall(lambda: jax.block_until_ready(solve(*args, ctl)), repeat)
    return jax.tree.map(np.asarray, out), best


def _deviation(x, ref) -> float:
    x, ref = np.asarray(x, float), np.asarray(ref, float)
    scale = np.max(np.abs(ref))
    return float(np.max(np.abs(x - ref)) / scale) if np.all(np.isfinite(x)) else np.inf


def compare_precision(model, profiles, xtols=(1e-8, 1e-5, 1e-4), repeat: int = 3
                      ) -> list[dict]:
    """Rows ``{profile, precision, xtol, converged, ms, force, p}`` (deviations from the
    float64 answer at the model's own tolerance) for each profile: float64, then float32 at
    each of ``xtols``."""
    rows, op32 = [], opr.cast(model.op, jnp.float32)
    for profile in profiles:
        a = activation_history(profile, model.times)
        ref, ms = _timed((model.op, jnp.asarray(model.times), jnp.asarray(a)), model.control,
                         repeat)
        p_ref = ref["fields"][2][..., 0]  # S_vol's first component at the RoI points
        rows.append({"profile": str(profile), "precision": "float64",
                     "xtol": model.control.xtol, "converged": bool(ref["converged"].all()),
                     "ms": 1e3 * ms, "force": 0.0, "p": 0.0})
        args = (op32, jnp.asarray(model.times, jnp.float32), jnp.asarray(a, jnp.float32))
        for xtol in xtols:
            out, ms = _timed(args, model.control._replace(xtol=xtol, **FLOORS), repeat)
            ok = bool(out["converged"].all())
            rows.append({"profile": str(profile), "precision": "float32", "xtol": xtol,
                         "converged": ok, "ms": 1e3 * ms,
                         "force": _deviation(out["force"], ref["force"]) if ok else np.inf,
                         "p": _deviation(out["fields"][2][..., 0], p_ref) if ok else np.inf})
    return rows


def print_precision(rows: list[dict]) -> None:
    """The table of :func:`compare_precision` (stdout)."""
    print("\nsingle against double precision, the same solve (deviations from the float64 "
          "answer, relative to its largest value)", flush=True)
    print(f"{'profile':<28} {'precision':<9} {'xtol':>7} {'converged':>9} {'ms':>8} "
          f"{'force':>9} {'S_vol,11':>9}")
    for r in rows:
        print(f"{r['profile']:<28} {r['precision']:<9} {r['xtol']:>7.0e} "
              f"{'yes' if r['converged'] else 'no':>9} {r['ms']:>8.1f} {r['force']:>9.1e} "
              f"{r['p']:>9.1e}", flush=True)
