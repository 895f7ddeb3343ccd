"""The closed-form F-bar kinematics and the fast linear solver against their references; the
element kernels compiled once per material group through a run."""

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from skfem import MeshQuad

import fullfe  # noqa: F401  (float64)
import fullfe.fem.assembly as assembly
from fullfe.fem.assembly import quad_geometry
from fullfe.fem.element import cbar, fbar_geometric, fbar_kinematics
from fullfe.fem.newton import TangentSolver


def _element(seed=0):
    mesh = MeshQuad.init_tensor(np.array([0.0, 0.3, 1.0]), np.array([0.0, 0.7]))
    p = mesh.p + 0.05 * np.random.default_rng(seed).standard_normal(mesh.p.shape)
    dNdX, wdet = quad_geometry(MeshQuad(p, mesh.t))
    u = 0.1 * np.random.default_rng(seed + 1).standard_normal((4, 2))
    return jnp.asarray(u), jnp.asarray(dNdX[1]), jnp.asarray(wdet[1])


def test_fbar_B_and_geometric_term_match_autodiff():
    u, dNdX, wdet = _element()
    cfun = lambda v: cbar(v.reshape(4, 2), dNdX, wdet)  # noqa: E731
    wg = jnp.asarray(np.random.default_rng(2).standard_normal((4, 3)))
    B, parts = fbar_kinematics(u, dNdX, wdet)
    np.testing.assert_allclose(B, jax.jacfwd(cfun)(u.ravel()), rtol=1e-12, atol=1e-13)
    K_ad = jax.hessian(lambda v: jnp.sum(wg * cfun(v)))(u.ravel())
    np.testing.assert_allclose(fbar_geometric(wg, dNdX, wdet, parts), K_ad, rtol=1e-12,
                               atol=1e-12 * float(jnp.max(jnp.abs(K_ad))))


def test_tangent_solver_matches_direct_and_falls_back():
    rng = np.random.default_rng(0)
    A = sp.random(60, 60, density=0.1, random_state=1)
    K = (A + A.T + sp.eye(60) * 10).tocsr()
    b = rng.standard_normal(60)
    solve = TangentSolver()
    for _ in range(2):  # first call orders, the second reuses the ordering
        np.testing.assert_allclose(K @ solve(K, b), b, atol=1e-10)
    # symmetric indefinite with a zero diagonal: LU without row pivoting fails, the fallback not
    Z = sp.csr_matrix(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 2.0], [0.0, 2.0, 1.0]]))
    np.testing.assert_allclose(Z @ TangentSolver()(Z, np.ones(3)), np.ones(3), atol=1e-12)


def test_a_run_calls_each_element_kernel_with_one_signature_per_group(coarse_cfg, monkeypatch):
    """A jitted kernel compiles once for each signature of its arguments (shapes, dtypes and
    weak types): the start's equilibrium and the steps must call it alike, or each element
    kernel compiles twice in every FE process (4-5 s of a run on the default mesh)."""
    from fullfe.muscle.model import build_model
    from fullfe.muscle.profiles import get_profile
    from fullfe.runs.run import run_profile

    seen = {}

    def spying(name):
        kernel = getattr(assembly, name)

        def spy(*args):
            seen.setdefault(name, set()).add(
                tuple(str(jax.typeof(x)) for x in jax.tree.leaves(args)))
            return kernel(*args)
        return spy

    for name in ("batch_residual_tangent", "batch_residual", "batch_state"):
        monkeypatch.setattr(assembly, name, spying(name))
    model = build_model(coarse_cfg)
    run_profile(model, get_profile("NL10_A0.5"))
    groups = len(model.problem.groups())
    assert set(seen) == {"batch_residual_tangent", "batch_residual", "batch_state"}
    for name, signatures in seen.items():  # the groups differ in their materials' shapes
        assert len(signatures) == groups, f"{name}: {len(signatures)} signatures, {groups} groups"
