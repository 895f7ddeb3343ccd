"""The per-point form of the Q1/P0 element (rom/reduced/pointwise.py): on distorted quadrilaterals
the element's mean dilatation is J at its centre, so the point's and the centre's deformation
gradients give the element's C-bar exactly; the point force's tangent is its derivative."""

import jax
import jax.numpy as jnp
import numpy as np

import fullfe  # noqa: F401  (x64)
from fullfe.fem.assembly import centre_gradients, quad_geometry
from fullfe.fem.element import cbar as element_cbar
from fullfe.fem.element import deformation_gradients, fbar2
from fullfe.materials import load_materials
from fullfe.materials.kinematics import plane_strain_c
from rom.reduced.pointwise import IDENTITY, cbar, fbar, point_force, point_force_tangent
from tests.fullfe.test_tangent import distorted_mesh


def _f(u_e, dN_point, dN_centre):
    """``f`` (8,) of one element's nodal displacements at a point and the centre."""
    F = deformation_gradients(u_e, jnp.stack([dN_point, dN_centre]))
    return F.reshape(8)


def test_the_mean_dilatation_of_a_bilinear_element_is_j_at_its_centre():
    """30 % distorted elements, random finite deformations (about 10 % strain): C-bar and
    F-bar of the per-point form equal the element's (fullfe.fem.element) to round-off."""
    mesh = distorted_mesh(n=3, frac=0.3, seed=2)
    dNdX, wdet = quad_geometry(mesh)
    dN_c = centre_gradients(mesh)
    rng = np.random.default_rng(0)
    worst = 0.0
    for e in range(mesh.t.shape[1]):
        u_e = jnp.asarray(0.1 * rng.standard_normal((4, 2)) / 3)
        want_c = element_cbar(u_e, dNdX[e], wdet[e])  # (4, 3)
        want_F = fbar2(u_e, dNdX[e], wdet[e])
        for k in range(4):
            f = _f(u_e, dNdX[e, k], dN_c[e])
            worst = max(worst, float(np.max(np.abs(cbar(f) - want_c[k]))),
                        float(np.max(np.abs(fbar(f) - want_F[k]))))
    assert worst < 1e-13  # measured 8.9e-16
    # and it is the centre, not any point: a Gauss point's J differs on these elements
    u_e = jnp.asarray(0.1 * rng.standard_normal((4, 2)))
    f = _f(u_e, dNdX[0, 0], dNdX[0, 1])
    assert np.max(np.abs(cbar(f) - element_cbar(u_e, dNdX[0], wdet[0])[0])) > 1e-6


def test_the_point_tangent_is_the_derivative_of_the_point_force():
    """The muscle with a history (Prony terms and a fibre rate), active: A = dd/df against
    central differences of d, and d the same from both functions."""
    muscle = load_materials()["muscle"]
    rng = np.random.default_rng(1)
    f = jnp.asarray(IDENTITY) + 0.05 * jnp.asarray(rng.standard_normal(8))
    f0 = jnp.asarray(IDENTITY) + 0.05 * jnp.asarray(rng.standard_normal(8))
    state = muscle.init_state(plane_strain_c(cbar(f0)))
    _, _, state = muscle.stress(plane_strain_c(cbar(0.5 * (f + f0))), state, 0.01, 0.4)
    frozen = muscle.freeze(state, 0.01)
    w, a = 0.37, 0.6
    d, A, _, jmin = jax.jit(point_force_tangent)(muscle, f, w, frozen, a)
    d2 = point_force(muscle, f, w, frozen, a)[0]
    np.testing.assert_allclose(d2, d, rtol=1e-13, atol=1e-13 * np.abs(d).max())
    h = 1e-6
    force = jax.jit(lambda x: point_force(muscle, x, w, frozen, a)[0])
    fd = np.stack([(force(f + h * e) - force(f - h * e)) / (2 * h) for e in np.eye(8)], axis=1)
    err = np.max(np.abs(A - fd)) / np.max(np.abs(A))
    assert err < 1e-8, err  # measured 1.1e-10
    assert np.max(np.abs(A)) > 0 and jmin > 0


def test_the_closed_form_kinematic_derivatives_are_autodiffs():
    """C-bar's Jacobian and the Hessian of w . C-bar (the tangent's geometric part) in closed
    form equal jax.jacfwd and jax.hessian of cbar to round-off, at random finite
    deformations with both determinants away from 1."""
    from rom.reduced.pointwise import cbar_derivatives

    rng = np.random.default_rng(3)
    for _ in range(5):
        f = jnp.asarray(IDENTITY) + 0.2 * jnp.asarray(rng.standard_normal(8))
        w = jnp.asarray(rng.standard_normal(3))
        c, dc, H = jax.jit(cbar_derivatives)(f, w)
        want_H = jax.hessian(lambda x, w=w: jnp.dot(w, cbar(x)))(f)
        np.testing.assert_allclose(c, cbar(f), rtol=1e-14)
        np.testing.assert_allclose(dc, jax.jacfwd(cbar)(f), rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(H, want_H, rtol=1e-12, atol=1e-13 * np.abs(want_H).max())
        assert np.abs(H).max() > 0.1
