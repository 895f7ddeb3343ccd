"""ECSW: sampling every element with weight 1 is the unreduced term; the NNLS fit."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import nnls

from fullfe.model import build_model
from fullfe.profiles import get_profile
from fullfe.quasistatic import solve_quasistatic
from rom import galerkin
from rom.ecsw import ecsw_system, greedy_nnls
from rom.reductor import GalerkinReductor

residual_tangent = jax.jit(galerkin.residual_tangent)


@pytest.fixture(scope="module")
def stepped(coarse_cfg):
    """A full-model state after two steps (non-trivial Prony and fibre states)."""
    fom = build_model(coarse_cfg)
    states = []
    sol = solve_quasistatic(fom.problem, fom.times()[:3], get_profile("NL10_A1.0"), fom.options,
                            callback=lambda k, t, u, s, f, i: states.append(s))
    return fom, sol, states


def test_every_element_with_weight_one_is_the_unreduced_projection(stepped):
    fom, sol, states = stepped
    asm = fom.problem.assembler()
    free = ~fom.problem.constrained()
    rng = np.random.default_rng(0)
    basis = rng.standard_normal((free.sum(), 5))  # not orthonormal: any basis must work
    red = GalerkinReductor(fom, basis)
    q = np.linalg.lstsq(basis, sol.u[2].ravel()[free], rcond=None)[0]
    u = red.reconstruct(q).ravel()
    dt, a = 0.1, 0.5
    f, K, _ = asm.residual_tangent(u, states[1], dt, a)
    op = red.reduce(rate_lag=0.0, bucket=1).op  # the assembler's fibre rate, no padding
    rstates = tuple(states[1][g] for g in range(len(red.groups)))  # every element, group order
    R, Kr, _ = residual_tangent(op, jnp.asarray(q), rstates, dt, a)
    np.testing.assert_allclose(R, basis.T @ f[free], rtol=1e-10, atol=1e-10 * np.abs(f).max())
    np.testing.assert_allclose(Kr, basis.T @ (K @ basis), rtol=1e-9)
    op2 = red.__class__(fom, basis, weights=np.eye(fom.mesh.t.shape[1])[0] + 1).reduce(
        rate_lag=0.0, bucket=1).op
    R2, _, _ = residual_tangent(op2, jnp.asarray(q), rstates, dt, a)
    assert np.max(np.abs(R2 - R)) > 1e-6 * np.abs(R).max()  # the weights do enter


def test_greedy_nnls_reaches_its_tolerance_with_few_columns():
    rng = np.random.default_rng(1)
    G = np.abs(rng.standard_normal((200, 60)))
    w_true = np.zeros(60)
    w_true[[3, 17, 42]] = [1.0, 2.5, 0.7]
    w, res = greedy_nnls(G, G @ w_true, rtol=1e-8)
    assert res <= 1e-8 and np.all(w >= 0)
    assert np.count_nonzero(w) <= 3
    np.testing.assert_allclose(w, w_true, atol=1e-6)


def test_greedy_nnls_at_zero_tolerance_is_the_nnls_optimum():
    rng = np.random.default_rng(2)
    G, b = rng.standard_normal((40, 25)), rng.standard_normal(40)
    w, res = greedy_nnls(G, b, rtol=0.0)
    w_ref, r_ref = nnls(G, b)
    assert np.all(w >= 0)
    np.testing.assert_allclose(res * np.linalg.norm(b), r_ref, rtol=1e-8)


def test_ecsw_system_scales_each_block_and_drops_empty_ones():
    blocks = [np.ones((2, 3)), 1e3 * np.ones((2, 3)), np.zeros((2, 3))]
    G, b = ecsw_system(blocks)
    assert G.shape == (4, 3)
    np.testing.assert_allclose(b, np.full(4, 0.5 ** 0.5))
    np.testing.assert_allclose(G @ np.ones(3), b)
