r"""Cook's membrane in finite strain, nearly incompressible neo-Hookean: a locking benchmark.

Tapered panel with corners (0, 0), (48, 44), (48, 60), (0, 44) (mm), clamped on the left edge,
loaded on the right edge (length 16) by a uniform vertical dead-load shear traction of
6.25 N/mm^2 (total 100 N per unit thickness), plane strain, thickness 1. Output: the vertical
displacement of the top-right corner (48, 60).

Material: the nearly incompressible neo-Hookean law
:math:`W = \tfrac{\mu}{2}(\bar I_1 - 3) + \tfrac{K}{2}(J - 1)^2`, which is
:class:`fullfe.materials.laws.Tendon` with ``c = (mu/2, 0, 0)`` and ``bulk = K``.

Reference
---------
The finite-strain version of the test is from de Souza Neto, Peric, Dutko & Owen (1996),
"Design of simple low order finite elements for large strain analysis of nearly incompressible
solids", IJSS 33:3277-3296, repeated with F-bar NURBS by Elguedj, Bazilevs, Calo & Hughes
(2008), CMAME 197:2732-2762: E = 240.565, nu = 0.4999 (mu = 80.1938, K = 40.0942e4).
Those papers' tip values could not be retrieved for this module (not in the sources at
hand), so the tabulated values used here are the
OpenGeoSys verification benchmark of the same problem (W. Wang & T. Nagel, 2024,
``ufz/ogs``: ``Tests/Data/LargeDeformation/CooksMembrane/CooksMembrane.prj`` and its
notebook), which runs E = 240.565, **nu = 0.499** (mu = 80.2418, K = 4.00942e4, the
``OGS`` parameters below), the same neo-Hookean energy, traction 6.25 (F = 100/16),
and reports for the top-right corner ``u_y``, per number of elements per side::

    n               4       10      15      20      25      30
    Q1 F-bar      6.1414  6.7463  6.8242  6.8589  6.8731  6.8914   (reference: 6.89 mm)
    Q1 (no F-bar) 2.2867  2.8407  3.3746  3.8812  4.2429  4.7028   (locking)

(m and Pa in the notebook, the same numbers in mm and MPa). Their meshes and F-bar variant
(element-centre F) differ from ours, so only the converged value is a target. Measured here
(structured n x n mesh, 5 load steps, nu = 0.499)::

    n             2       4       8       16      32      64
    Q1/P0       4.7312  6.1263  6.6642  6.8353  6.8960  6.9197
    Q1          2.1424  2.2870  2.6363  3.4800  4.8352  6.0068

i.e. Q1/P0 within 1 % of 6.8914 from n = 16 on (0.07 % at n = 32, 0.4 % at n = 64;
Richardson extrapolation of 16/32/64 gives about 6.935), while Q1 is at 33 % of it at n = 4
(OGS: 2.2867, ours 2.2870) and still 13 % low at n = 64. With nu = 0.4999 (``DSN``):
Q1/P0 6.1192 / 6.8290 / 6.9137 and Q1 2.1634 / 2.3808 / 3.9035 at n = 4 / 16 / 64.
Run ``python -m fullfe.verification.cook`` for the table.

Displacement-only Q1 (the locking comparison) is implemented here from fullfe's pieces
(:func:`fullfe.fem.element.deformation_gradients`, the material's ``stress``,
:func:`fullfe.fem.assembly.quad_geometry`, :class:`fullfe.fem.assembly._csr_pattern`) and plugged
into
:class:`fullfe.QuasiStatic`, so Newton and load stepping are the production ones.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from skfem import MeshQuad

from fullfe import Problem, QuasiStatic, Support, Traction
from fullfe.fem.assembly import InvertedElementError, _csr_pattern, element_dofs, quad_geometry
from fullfe.fem.element import deformation_gradients, generalised
from fullfe.fem.newton import NewtonOptions
from fullfe.materials.kinematics import det2, plane_strain_c
from fullfe.materials.laws import Tendon

CORNERS = ((0.0, 0.0), (48.0, 44.0), (48.0, 60.0), (0.0, 44.0))
TIP = (48.0, 60.0)
TRACTION = 6.25  # N/mm^2 on the right edge (length 16): 100 N per unit thickness


def moduli(E: float, nu: float) -> tuple[float, float]:
    """Shear and bulk moduli ``(mu, K)`` of ``E``, ``nu``."""
    return E / (2.0 * (1.0 + nu)), E / (3.0 * (1.0 - 2.0 * nu))


OGS = moduli(240.565, 0.499)  # (80.2418, 4.00942e4): the OpenGeoSys benchmark
DSN = moduli(240.565, 0.4999)  # (80.1938, 40.0942e4): de Souza Neto et al. 1996
REFERENCE_TIP = 6.8914  # mm, OGS Q1 F-bar, 30 elements per side (nu = 0.499)
OGS_FBAR = {4: 6.1414, 10: 6.7463, 15: 6.8242, 20: 6.8589, 25: 6.8731, 30: 6.8914}
OGS_Q1 = {4: 2.2867, 10: 2.8407, 15: 3.3746, 20: 3.8812, 25: 4.2429, 30: 4.7028}


def neo_hookean(mu: float, bulk: float) -> Tendon:
    r""":math:`W = \tfrac{\mu}{2}(\bar I_1-3) + \tfrac{K}{2}(J-1)^2` as a Tendon law."""
    return Tendon(c=jnp.array([0.5 * mu, 0.0, 0.0]), bulk=float(bulk))


def cook_mesh(n: int) -> MeshQuad:
    """``n`` x ``n`` structured quads on the panel; boundaries ``left`` and ``right``."""
    s = np.linspace(0.0, 1.0, n + 1)
    ref = MeshQuad.init_tensor(s, s)
    xi, eta = ref.p
    y0, y1 = 44.0 * xi, 44.0 + 16.0 * xi  # bottom and top edges at x = 48 xi
    p = np.stack([48.0 * xi, y0 + eta * (y1 - y0)])
    mesh = MeshQuad(p, ref.t)
    return mesh.with_boundaries({"left": lambda x: np.isclose(x[0], 0.0),
                                 "right": lambda x: np.isclose(x[0], 48.0)})


def cook_problem(n: int, params=OGS, traction: float = TRACTION) -> Problem:
    """The Cook's membrane :class:`Problem`; the load ramps linearly with ``t`` in [0, 1]."""
    mu, bulk = params
    return Problem(cook_mesh(n), {"all": neo_hookean(mu, bulk)},
                   supports=[Support("left")],
                   tractions=[Traction("right", lambda t: (0.0, traction * t))],
                   thickness=1.0)


# ---------------------------------------------------------------- displacement-only Q1


def _c3(u, dNdX):
    """In-plane ``(C11, C22, C12)`` of the standard (not F-bar) F at each Gauss point."""
    F = deformation_gradients(u.reshape(4, 2), dNdX)
    c11 = F[:, 0, 0] ** 2 + F[:, 1, 0] ** 2
    c22 = F[:, 0, 1] ** 2 + F[:, 1, 1] ** 2
    c12 = F[:, 0, 0] * F[:, 0, 1] + F[:, 1, 0] * F[:, 1, 1]
    return jnp.stack([c11, c22, c12], axis=-1)


def _g(material, c3, dt, a):
    S, _, _ = material.stress(plane_strain_c(c3), (), dt, a)  # stateless (hyperelastic) law
    return generalised(S)


def q1_residual_tangent(material, u_e, dNdX, wdet, dt, a):
    """Displacement-only Q1 (2x2 Gauss) of a stateless law: residual (8,), tangent (8, 8),
    min J. The same variational form as :func:`fullfe.fem.element.element_residual_tangent`
    with F in place of F-bar."""
    u = u_e.ravel()
    c = _c3(u, dNdX)
    B = jax.jacfwd(_c3)(u, dNdX)  # (q, 3, 8)
    g = jax.vmap(lambda ci: _g(material, ci, dt, a))(c)
    dg = jax.vmap(jax.jacfwd(lambda ci: _g(material, ci, dt, a)))(c)
    wg = g * wdet[:, None]
    res = jnp.einsum("qi,qij->j", wg, B)
    K_mat = jnp.einsum("qia,qij,qjb->ab", B, dg * wdet[:, None, None], B)
    K_geo = jax.hessian(lambda v: jnp.sum(wg * _c3(v, dNdX)))(u)
    return res, K_mat + K_geo, jnp.min(det2(deformation_gradients(u_e, dNdX)))


_q1_batch = jax.jit(jax.vmap(q1_residual_tangent, in_axes=(None, 0, 0, 0, None, None)))


class DisplacementAssembler:
    """Drop-in for :class:`fullfe.fem.assembly.Assembler` (one material, no internal state)
    with the displacement-only Q1 element."""

    def __init__(self, mesh: MeshQuad, material, free: np.ndarray, thickness: float):
        self.mesh, self.material, self.thickness = mesh, material, float(thickness)
        self.ndof = 2 * mesh.p.shape[1]
        dNdX, wdet = quad_geometry(mesh)
        self.dNdX, self.wdet = jnp.asarray(dNdX), jnp.asarray(wdet)
        self.dofs = element_dofs(mesh)
        self.free = np.asarray(free, dtype=bool)
        nfree = int(self.free.sum())
        fmap = np.full(self.ndof, -1)
        fmap[self.free] = np.arange(nfree)
        cmap = np.full(self.ndof, -1)
        cmap[~self.free] = np.arange(self.ndof - nfree)
        rows = np.repeat(fmap[self.dofs][:, :, None], 8, axis=2).ravel()
        self._ff = _csr_pattern(rows, np.repeat(fmap[self.dofs][:, None, :], 8, axis=1).ravel(),
                                (nfree, nfree))
        self._fd = _csr_pattern(rows, np.repeat(cmap[self.dofs][:, None, :], 8, axis=1).ravel(),
                                (nfree, self.ndof - nfree))

    def init_states(self, u):
        return [()]

    def update_states(self, u, states, dt, a):
        return states, [None]

    def residual_tangent(self, u, states, dt, a):
        u_e = jnp.asarray(u.reshape(-1, 2)[self.mesh.t.T])
        r, K, jmin = _q1_batch(self.material, u_e, self.dNdX, self.wdet, dt, a)
        jmin = float(jnp.min(jmin))
        if not jmin > 0:
            raise InvertedElementError(f"det F = {jmin:.3g} <= 0")
        r = np.asarray(r) * self.thickness
        f = np.bincount(self.dofs.ravel(), r.ravel(), minlength=self.ndof)
        if not np.all(np.isfinite(f)):
            raise InvertedElementError("non-finite internal force")
        blocks = np.asarray(K).reshape(-1) * self.thickness
        return f, self._ff.fill(blocks), self._fd.fill(blocks)


# ---------------------------------------------------------------- runner


@dataclass
class CookResult:
    n: int
    element: str  # 'q1p0' (production F-bar) or 'q1' (displacement-only)
    tip_uy: float  # mm
    tip_ux: float
    iterations: int
    seconds: float


def tip_node(mesh: MeshQuad) -> int:
    return int(np.argmin(np.hypot(mesh.p[0] - TIP[0], mesh.p[1] - TIP[1])))


def solve_cook(n: int, element: str = "q1p0", params=OGS, steps: int = 5,
               traction: float = TRACTION, options: NewtonOptions | None = None) -> CookResult:
    """Tip displacement of Cook's membrane on an ``n`` x ``n`` mesh, the load applied in
    ``steps`` equal increments."""
    if element not in ("q1p0", "q1"):
        raise ValueError(f"element must be 'q1p0' or 'q1', got {element!r}")
    t0 = time.perf_counter()
    prob = cook_problem(n, params, traction)
    qs = QuasiStatic(prob, options=options)
    if element == "q1":
        qs.asm = DisplacementAssembler(prob.mesh, prob.materials["all"], qs.free,
                                       prob.thickness)
    times = np.linspace(0.0, 1.0, steps + 1)
    u, states, _ = qs.start(times[0])
    iters = 0
    for k in range(1, times.size):
        u, states, _, _, info = qs.step(u, states, times[k - 1], times[k], k)
        iters += info.iterations
    tip = tip_node(prob.mesh)
    uy, ux = float(u[2 * tip + 1]), float(u[2 * tip])
    return CookResult(n, element, uy, ux, iters, time.perf_counter() - t0)


def convergence_table(ns=(2, 4, 8, 16, 32), params=OGS, steps: int = 5,
                      elements=("q1p0", "q1")) -> list[CookResult]:
    return [solve_cook(n, e, params, steps) for e in elements for n in ns]


def format_table(results: list[CookResult], reference: float = REFERENCE_TIP) -> str:
    lines = [f"Cook's membrane, tip u_y (mm); reference {reference:.4f} mm",
             f"{'element':8s} {'n':>4s} {'u_y':>9s} {'u_y/ref':>8s} {'iters':>6s} {'s':>7s}"]
    for r in results:
        lines.append(f"{r.element:8s} {r.n:4d} {r.tip_uy:9.4f} {r.tip_uy / reference:8.4f} "
                     f"{r.iterations:6d} {r.seconds:7.2f}")
    return "\n".join(lines)


def main(argv=None):  # pragma: no cover - benchmark entry point
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[2, 4, 8, 16, 32])
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--nu", choices=["0.499", "0.4999"], default="0.499")
    args = ap.parse_args(argv)
    params = OGS if args.nu == "0.499" else DSN
    print(format_table(convergence_table(args.n, params, args.steps)))


if __name__ == "__main__":  # pragma: no cover
    main()
