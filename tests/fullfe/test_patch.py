"""Patch test: a homogeneous finite deformation imposed on the boundary of a patch of
distorted elements is reproduced exactly inside, and F-bar equals F in every element.

A 4x4 patch with randomly perturbed interior nodes (20 % of h), every boundary node given
u = t (F - I) X, solved with :func:`fullfe.solve_quasistatic` in two steps. The stress of a
homogeneous deformation is homogeneous (the fibre stress too, under activation, and the
Prony history of a homogeneous history), so u = (F - I) X is an equilibrium.
"""

import numpy as np
import pytest
from skfem import MeshQuad

from fullfe import Problem, Support, solve_quasistatic
from fullfe.materials import load_materials

TOL = 5e-11  # measured 4.6e-14 to 7.2e-12 (fullfe/ENGINE.md, Verification 4): margin 7x
F_DIL = np.array([[1.08, 0.12], [-0.04, 0.96]])  # J = 1.0416
F_ISO = np.array([[1.15, 0.2], [0.0, 1 / 1.15]])  # J = 1


def distorted_patch(n=4, frac=0.2, seed=5):
    mesh = MeshQuad.init_tensor(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    p = mesh.p.copy()
    inner = np.flatnonzero((p[0] > 1e-9) & (p[0] < 1 - 1e-9) & (p[1] > 1e-9)
                           & (p[1] < 1 - 1e-9))
    rng = np.random.default_rng(seed)
    p[:, inner] += frac / n * rng.uniform(-1, 1, (2, inner.size))
    return MeshQuad(p, mesh.t).with_defaults(), inner


def run_patch(material, F, a=0.0):
    mesh, inner = distorted_patch()
    G = F - np.eye(2)
    bc = [Support(b, value=lambda t, X: t * (G @ X)) for b in ("left", "right", "top", "bottom")]
    prob = Problem(mesh, {"all": material}, supports=bc, thickness=0.4)
    fbars = []
    sol = solve_quasistatic(prob, [0.0, 0.5, 1.0], activation=lambda t: a * t,
                            callback=lambda k, t, u, s, fields, info: fbars.append(fields[0][0]))
    u_exact = (G @ mesh.p).T
    err_u = np.max(np.abs(sol.u[-1][inner] - u_exact[inner])) / np.max(np.abs(u_exact))
    err_F = float(np.max(np.abs(np.asarray(fbars[-1]) - F)))
    print(f"patch: |u - (F-I)X|/|u| = {err_u:.2e} (interior), max|Fbar - F| = {err_F:.2e}")
    assert np.max(np.abs(sol.u[-1][inner])) > 0.02  # the interior nodes really moved
    return err_u, err_F, sol


@pytest.fixture(scope="module")
def mats():
    return load_materials()


@pytest.mark.parametrize("F", [F_DIL, F_ISO], ids=["J!=1", "J=1"])
def test_patch_tendon(mats, F):
    err_u, err_F, _ = run_patch(mats["tendon"], F)
    assert err_u < TOL
    assert err_F < TOL


@pytest.mark.parametrize("a", [0.0, 0.8], ids=["passive", "active"])
@pytest.mark.parametrize("F", [F_DIL, F_ISO], ids=["J!=1", "J=1"])
def test_patch_muscle(mats, F, a):
    err_u, err_F, sol = run_patch(mats["muscle"], F, a)
    assert err_u < TOL
    assert err_F < TOL


def test_patch_detects_a_non_equilibrium():
    """Control: an inhomogeneous boundary field is *not* reproduced by (F - I) X inside, so
    the check above can fail."""
    mesh, inner = distorted_patch()
    G = F_ISO - np.eye(2)
    bc = [Support(b, value=lambda t, X: t * (G @ X + 0.05 * X**2))
          for b in ("left", "right", "top", "bottom")]
    prob = Problem(mesh, {"all": load_materials()["tendon"]}, supports=bc)
    sol = solve_quasistatic(prob, [0.0, 1.0])
    u_lin = (G @ mesh.p).T
    assert np.max(np.abs(sol.u[-1][inner] - u_lin[inner])) / np.max(np.abs(u_lin)) > 1e-4
