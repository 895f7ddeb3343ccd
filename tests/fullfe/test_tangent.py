"""The assembled Q1/P0 tangent is the derivative of the assembled residual.

On a 4x4 quad mesh with randomly perturbed interior nodes (20 % of h) and a random finite
deformation (about 5 % strain), the free-free and free-constrained blocks of the tangent are
compared with central finite differences of the internal force (step 1e-6 h). Error norm:
``max |K - K_FD| / max |K|`` over the block.
"""

import numpy as np
import pytest
from skfem import MeshQuad

import fullfe  # noqa: F401  (x64)
from fullfe.fem.assembly import Assembler, Group
from fullfe.materials import load_materials

N = 4
H = 1.0 / N
TOL = 1e-8  # measured 1.3e-10 to 1.9e-9 (fullfe/ENGINE.md, Verification 2): margin 5x
THICK = 0.4


def distorted_mesh(n=N, frac=0.2, seed=0):
    mesh = MeshQuad.init_tensor(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    p = mesh.p.copy()
    interior = np.flatnonzero((p[0] > 1e-9) & (p[0] < 1 - 1e-9) & (p[1] > 1e-9)
                              & (p[1] < 1 - 1e-9))
    rng = np.random.default_rng(seed)
    p[:, interior] += frac * (1.0 / n) * rng.uniform(-1, 1, (2, interior.size))
    return MeshQuad(p, mesh.t).with_defaults()


def random_deformation(mesh, seed=1, amp=0.05):
    """u = (F0 - I) X + nodal noise: strains of a few per cent, J != 1."""
    rng = np.random.default_rng(seed)
    F0 = np.array([[1.04, 0.03], [-0.02, 0.97]])
    u = ((F0 - np.eye(2)) @ mesh.p).T + amp * H * rng.uniform(-1, 1, (mesh.p.shape[1], 2))
    return u.ravel()


def left_fixed(mesh):
    free = np.ones(2 * mesh.p.shape[1], dtype=bool)
    nodes = np.unique(mesh.facets[:, mesh.boundaries["left"]])
    free[2 * nodes] = free[2 * nodes + 1] = False
    return free


def fd_blocks(asm, u, states, dt, a, step):
    """Central differences of f_int[free] w.r.t. every dof: (nfree, ndof)."""
    cols = []
    for j in range(asm.ndof):
        up, um = u.copy(), u.copy()
        up[j] += step
        um[j] -= step
        fp = asm.residual_tangent(up, states, dt, a)[0]
        fm = asm.residual_tangent(um, states, dt, a)[0]
        cols.append((fp - fm)[asm.free] / (2 * step))
    D = np.stack(cols, axis=1)
    return D[:, asm.free], D[:, ~asm.free]


def rel_err(K, D):
    K = K.toarray()
    return np.max(np.abs(K - D)) / np.max(np.abs(K))


def check(asm, u, states, dt, a):
    _, K_ff, K_fd = asm.residual_tangent(u, states, dt, a)
    D_ff, D_fd = fd_blocks(asm, u, states, dt, a, 1e-6 * H)
    e_ff, e_fd = rel_err(K_ff, D_ff), rel_err(K_fd, D_fd)
    print(f"tangent FD error: K_ff {e_ff:.2e}, K_fd {e_fd:.2e}")
    assert K_fd.shape == (int(asm.free.sum()), int((~asm.free).sum()))
    assert e_ff < TOL
    assert e_fd < TOL
    return e_ff, e_fd


@pytest.fixture(scope="module")
def mats():
    return load_materials()


@pytest.fixture(scope="module")
def mesh():
    return distorted_mesh()


def test_tangent_tendon(mats, mesh):
    asm = Assembler(mesh, [Group("all", mats["tendon"], np.arange(mesh.t.shape[1]))],
                    left_fixed(mesh), THICK)
    u = random_deformation(mesh)
    check(asm, u, asm.init_states(u), 1.0, 0.0)


def test_tangent_muscle_with_history(mats, mesh):
    """Activated muscle (a = 0.7) after a few real steps: nonzero Prony history H, L,
    a fibre stretch history, and a nonzero fibre rate in the checked step."""
    asm = Assembler(mesh, [Group("all", mats["muscle"], np.arange(mesh.t.shape[1]))],
                    left_fixed(mesh), THICK)
    target = random_deformation(mesh, seed=2)
    u = np.zeros_like(target)
    states = asm.init_states(u)
    dt, a = 0.05, 0.7
    for k in (1, 2, 3):
        u = k / 3 * target
        states, _ = asm.update_states(u, states, dt, a)
    s = states[0]
    assert float(np.max(np.abs(s.H))) > 1e-2 and float(np.max(np.abs(s.L))) > 1.0
    assert float(np.max(np.abs(s.lam - 1.0))) > 1e-3
    print(f"history: max|H| {float(np.max(np.abs(s.H))):.3g}, max|L| "
          f"{float(np.max(np.abs(s.L))):.3g}, max|lam-1| {float(np.max(np.abs(s.lam - 1))):.3g}")
    check(asm, 1.1 * target, states, dt, a)


@pytest.mark.parametrize("a", [0.0, 0.7])
def test_tangent_muscle_soft_bulk(mesh, a):
    """The same with a soft bulk modulus (K = 10): the max-norm above is dominated by the
    volumetric stiffness; here the deviatoric, fibre (active, rate-dependent) and Prony parts
    dominate the tangent and are checked to the same tolerance."""
    mat = load_materials(matrix={"bulk": 10.0})["muscle"]
    asm = Assembler(mesh, [Group("all", mat, np.arange(mesh.t.shape[1]))], left_fixed(mesh),
                    THICK)
    target = random_deformation(mesh, seed=2)
    states = asm.init_states(0 * target)
    for k in (1, 2, 3):
        states, _ = asm.update_states(k / 3 * target, states, 0.05, a)
    check(asm, 1.1 * target, states, 0.05, a)


def test_fd_check_detects_a_wrong_tangent(mats, mesh):
    """The check is sensitive: a tangent off by 1e-5 (relative) in one entry fails it."""
    asm = Assembler(mesh, [Group("all", mats["tendon"], np.arange(mesh.t.shape[1]))],
                    left_fixed(mesh), THICK)
    u = random_deformation(mesh)
    states = asm.init_states(u)
    _, K_ff, _ = asm.residual_tangent(u, states, 1.0, 0.0)
    D_ff, _ = fd_blocks(asm, u, states, 1.0, 0.0, 1e-6 * H)
    K_bad = K_ff.tolil()
    K_bad[3, 5] += 1e-5 * np.max(np.abs(K_ff.toarray()))
    assert rel_err(K_ff, D_ff) < TOL
    assert rel_err(K_bad.tocsr(), D_ff) > TOL
