r"""Where a reduced solve's time goes, measured (``pennate bench rom``).

Each piece is jitted alone and evaluated at a state of the solve (its reduced coordinates
half way through, history-free internal states there: the cost of these pieces does not
depend on the values), timed (best of ``repeat``) beside XLA's own count of its
floating-point operations and bytes accessed:

- the reduced residual at the Newton points, with the parts that advance the states (per
  Newton evaluation);
- the same with the reduced tangent (the point tangents and their projection);
- the observers (:mod:`rom.reduced.observers`): the force, RoI and indicator points over
  the whole history, once per solve, after its loop (the grid's rows and the
  :data:`~rom.reduced.observers.SUBSTEPS` sub-step slots, as a solve evaluates them).

With the solve's Newton evaluations, and of them those with a tangent, they give what the
pieces cost in the solve. The rest of the solve's wall time is outside the pieces: the step
loop, the predictor, the state updates, the control flow, the outputs' post-processing. And
whatever the Newton variant, a step needs at least one residual: so ``steps`` residuals and
the observers are a floor under one profile at this cubature, which no change of the Newton
iteration can go below.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from rom.reduced import operator as opr
from rom.reduced.model import activation_history
from rom.reduced.observers import SUBSTEPS, observe_through


def best_wall(f, repeat: int) -> float:
    """The best wall time (s) of ``repeat`` calls of ``f()``."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def _cost(f, x, repeat: int) -> dict:
    """``{"ms", "mflop", "mb"}`` of the jitted ``f`` at ``x``: its best wall time of
    ``repeat``, XLA's count of its floating-point operations and of its bytes accessed."""
    f = jax.jit(f)
    jax.block_until_ready(f(x))
    best = best_wall(lambda: jax.block_until_ready(f(x)), repeat)
    c = f.lower(x).compile().cost_analysis()
    c = (c[0] if isinstance(c, (list, tuple)) and c else c) or {}
    return {"ms": 1e3 * best, "mflop": float(c.get("flops", np.nan)) / 1e6,
            "mb": float(c.get("bytes accessed", np.nan)) / 1e6}


def step_costs(model, profile, repeat: int = 30) -> dict:
    """The pieces of a step of ``model`` (a :class:`~rom.reduced.model.ReducedModel`) on ``profile``
    and the solve's evaluations. Returns ``pieces`` (name -> ``points``, ``ms``, ``mflop``,
    ``mb``), ``steps`` (attempted (sub)steps, at least: the grid's plus one per halving),
    ``evaluations``, ``tangents`` (the evaluations with a tangent), ``pieces_ms`` (what the
    pieces cost in this solve) and ``floor_ms`` (one residual per step, and the
    observers)."""
    op = model.op
    a_hist = activation_history(profile, model.times)
    sol = model.solve(a_hist)
    k = model.times.size // 2
    q, a = jnp.asarray(sol.q[k]), float(a_hist[k])
    h = float(model.times[k] - model.times[k - 1])
    frozen = tuple(opr.freeze(m, s, h) for m, s in
                   zip(op.materials, opr.newton_states(op, q), strict=True))
    # the observers as a solve evaluates them: the grid's rows and SUBSTEPS (unused) slots
    times, acts = jnp.asarray(model.times), jnp.asarray(a_hist)
    unused = jnp.full(SUBSTEPS, jnp.inf), jnp.zeros((SUBSTEPS, op.n_modes))
    observed = sum(p.size for p in (*op.force, op.roi, *op.indicator))
    calls = {  # whole results: a piece returns all that the solve uses of it
        "residual": (op.n_points, lambda x: opr.residual(op, x, frozen, a), q),
        "residual and tangent": (op.n_points,
                                 lambda x: opr.residual_tangent(op, x, frozen, a), q),
        OBSERVERS: (observed, lambda Q: observe_through(op, times, acts, Q, *unused),
                    jnp.asarray(sol.q)),
    }
    pieces = {name: {"points": int(n), **_cost(f, x, repeat)}
              for name, (n, f, x) in calls.items()}
    ms = {name: p["ms"] for name, p in pieces.items()}
    steps = int(model.times.size + np.sum(sol.cutbacks))
    evaluations, tangents = int(np.sum(sol.iterations)), int(np.sum(sol.tangents))
    return {"profile": str(profile), "pieces": pieces, "steps": steps,
            "evaluations": evaluations, "tangents": tangents,
            "pieces_ms": tangents * ms["residual and tangent"]
            + (evaluations - tangents) * ms["residual"] + ms[OBSERVERS],
            "floor_ms": steps * ms["residual"] + ms[OBSERVERS]}


OBSERVERS = "observers (force, RoI, indicator), whole history"
"""The cost table's row of :func:`rom.reduced.observers.observe` (once per solve, with the
sub-step slots)."""


def print_costs(c: dict, fe_s: float, solve_s: float) -> None:
    """The table of :func:`step_costs` (stdout), with the solve's and the FE's wall times of
    the same run."""
    print(f"\nwhere a reduced step's time goes ({c['profile']}; each piece jitted alone, best "
          f"wall time; XLA's counts)", flush=True)
    print(f"{'piece':<34} {'points':>7} {'ms':>8} {'MFLOP':>8} {'MB':>8} {'GFLOP/s':>8}")
    for name, p in c["pieces"].items():
        print(f"{name:<34} {p['points']:>7} {p['ms']:>8.3f} {p['mflop']:>8.2f} "
              f"{p['mb']:>8.2f} {p['mflop'] / p['ms']:>8.2f}")
    n = c["steps"]
    outside = 1e3 * solve_s - c["pieces_ms"]
    print(f"the solve: {c['evaluations']} Newton evaluations, {c['tangents']} of them with a "
          f"tangent, in at least {n} steps ({c['evaluations'] / n:.2f} evaluations and "
          f"{c['tangents'] / n:.2f} tangents per step), {1e3 * solve_s:.0f} ms; "
          + (f"the pieces {c['pieces_ms']:.0f} ms of it, outside them {outside:.0f} ms "
             f"({100 * outside / (1e3 * solve_s):.0f} %)" if outside >= 0 else
             f"the pieces, jitted alone, {c['pieces_ms']:.0f} ms: more than the whole solve, "
             f"so this run measures nothing outside them (a profile of the solve does)"))
    print(f"floor at these points (one residual per step, and the observers once): "
          f"{c['floor_ms']:.0f} ms, at most {1e3 * fe_s / c['floor_ms']:.0f}x the FE's "
          f"{fe_s:.2f} s (target: >= 100x)", flush=True)
