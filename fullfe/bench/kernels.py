"""``pennate bench engine``: wall times of the FE engine on a mesh of about 2,000 Q1/P0 elements.

For each material (the muscle: visco-hyperelastic with Prony history and active fibre; the
tendon: hyperelastic) on a block clamped on the left and stretched on the right, it measures

- one residual + tangent assembly (:meth:`Assembler.residual_tangent`), split into the batched
  element kernel (JAX, device to host included) and the global CSR scatter (numpy);
- one linear solve of the free-dof tangent (:func:`fullfe.fem.newton.solve_tangent`);
- one Newton iteration: the wall time of a whole load step divided by its linear solves, so
  that the predictor, the line-search bookkeeping and the final residual check are included;
- the Newton iterations per load step,

each the median of ``repeats`` runs after a warm-up (compilation excluded), and prints them with
their ratios to the targets (assembly < 20 ms, Newton iteration < 40 ms).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable

import numpy as np
from skfem import MeshQuad

from fullfe.fem.newton import NewtonOptions, newton, solve_tangent
from fullfe.fem.problem import Problem, Support
from fullfe.fem.quasistatic import QuasiStatic
from fullfe.materials import load_materials

TARGET_ASSEMBLY_MS = 20.0
TARGET_ITERATION_MS = 40.0
STRETCH_PER_STEP = 0.01  # right-edge displacement per load step, cm (1 % of the length)
DT = 0.01  # s, one load step
# Fibre activation of the muscle, held constant from its equilibrium at t = 0. The kernel costs
# the same for any value (the active term is always evaluated, times a), and with a > 0 Newton
# diverges on coarse blocks (0.05 fails on 200 elements): so a passive stretch step.
ACTIVATION = 0.0


def block_mesh(elements: int) -> MeshQuad:
    """A 1.25 x 1 cm block of about ``elements`` square quads (50 x 40 for 2,000)."""
    ny = max(1, round(math.sqrt(elements / 1.25)))
    nx = max(1, round(elements / ny))
    return MeshQuad.init_tensor(np.linspace(0, 1.25, nx + 1), np.linspace(0, 1.0, ny + 1))


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn()`` in ms, after one untimed warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


class _Counting:
    """Wraps ``solve_tangent`` into a counter of the linear solves of one Newton run."""

    def __init__(self):
        self.calls = 0

    def __call__(self, K, b):
        self.calls += 1
        return solve_tangent(K, b)


def bench_material(name: str, material, mesh: MeshQuad, repeats: int) -> dict[str, float]:
    """Timings (ms) and Newton iterations per step of one material on ``mesh``."""
    prob = Problem(mesh.with_defaults(), {"all": material}, supports=[
        Support("left"), Support("right", value=lambda t, X: [STRETCH_PER_STEP * t / DT, 0.0])])
    asm, free = prob.assembler(), ~prob.constrained()
    # a step of a running history: from the equilibrium at t = 0, at constant activation
    a = ACTIVATION
    u0, states, _ = QuasiStatic(prob, activation=lambda t: a).start(0.0)
    opts = NewtonOptions()

    def step(counter=solve_tangent):
        evaluate = lambda v: asm.residual_tangent(v, states, DT, a)  # noqa: E731
        return newton(evaluate, u0, prob.prescribed(DT, u0), free, prob.external_force(DT), opts,
                      solve=counter)

    res = step()
    if not res.converged:
        raise RuntimeError(f"bench: Newton failed for the {name}: {res.reason}")
    u = res.u  # a deformed, equilibrated state: what a real assembly sees
    r, K = asm.element_blocks(u, states, DT, a)
    f, K_ff, _ = asm.scatter(r, K)
    rhs = -f[free]
    counter = _Counting()
    step(counter)
    return {
        "assembly": median_ms(lambda: asm.residual_tangent(u, states, DT, a), repeats),
        "kernel": median_ms(lambda: asm.element_blocks(u, states, DT, a), repeats),
        "scatter": median_ms(lambda: asm.scatter(r, K), repeats),
        "solve": median_ms(lambda: solve_tangent(K_ff, rhs), repeats),
        "iteration": median_ms(step, max(3, repeats // 4)) / counter.calls,
        "iters": float(res.iterations),
        "solves": float(counter.calls),
    }


def _table(rows: dict[str, dict[str, float]]) -> str:
    head = (f"{'material':9s} {'assembly':>9s} {'kernel':>8s} {'scatter':>8s} {'solve':>8s} "
            f"{'iteration':>10s} {'iters/step':>10s} {'asm/target':>11s} {'iter/target':>12s}")
    lines = [head, "-" * len(head)]
    for name, t in rows.items():
        lines.append(
            f"{name:9s} {t['assembly']:9.2f} {t['kernel']:8.2f} {t['scatter']:8.2f} "
            f"{t['solve']:8.2f} {t['iteration']:10.2f} {t['iters']:10.0f} "
            f"{t['assembly'] / TARGET_ASSEMBLY_MS:11.2f} "
            f"{t['iteration'] / TARGET_ITERATION_MS:12.2f}")
    return "\n".join(lines)


def bench_engine(elements: int = 2000, repeats: int = 20) -> int:
    """Print the engine timings for a mesh of about ``elements`` elements; returns 0."""
    if elements < 1 or repeats < 1:
        raise ValueError(f"need elements >= 1 and repeats >= 1, got {elements}, {repeats}")
    import jax

    mesh = block_mesh(elements)
    mats = load_materials()
    print(f"pennate bench engine: {mesh.t.shape[1]} Q1/P0 elements, {2 * mesh.p.shape[1]} dofs, "
          f"median of {repeats} runs, jax {jax.__version__} on {jax.devices()[0].platform}, "
          f"{os.cpu_count()} CPU cores, load average {os.getloadavg()[0]:.1f} (other work on "
          "the cores inflates every time)")
    rows = {name: bench_material(name, mats[name], mesh, repeats) for name in ("muscle", "tendon")}
    print("times in ms per call; iteration = load-step wall time / linear solves "
          f"(a {STRETCH_PER_STEP} cm, {DT} s stretch step at activation {ACTIVATION})")
    print(_table(rows))
    print(f"targets: assembly < {TARGET_ASSEMBLY_MS:g} ms, Newton iteration < "
          f"{TARGET_ITERATION_MS:g} ms (ratio < 1 meets the target)")
    return 0
