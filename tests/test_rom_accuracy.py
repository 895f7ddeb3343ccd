"""POD-Galerkin and ECSW on held-out profiles of a coarse model (slow: trains on six runs)."""

import numpy as np
import pytest

from fullfe.config import load_config
from fullfe.model import build_model
from rom.ecsw import ecsw_weights, replay_contributions
from rom.pod import pod
from rom.reductor import GalerkinReductor
from rom.snapshots import HELD_OUT_PROFILE, TRAINING_PROFILES, fe_snapshots, snapshot_matrix
from rom.study import output_errors

pytestmark = pytest.mark.slow

TINY = {"mesh": {"n_fibre": 4, "n_along": 8, "n_strip": 1}, "time": {"steps": 20}}


@pytest.fixture(scope="module")
def trained():
    fom = build_model(load_config(**TINY))
    train = [fe_snapshots(fom, p) for p in TRAINING_PROFILES]
    test = fe_snapshots(fom, HELD_OUT_PROFILE)
    basis, _ = pod(snapshot_matrix(train, ~fom.problem.constrained()), modes=20)
    return fom, train, test, basis


def test_twenty_modes_predict_a_held_out_profile(trained):
    fom, _, test, basis = trained
    out = GalerkinReductor(fom, basis).reduce().solve(test.name)
    err = output_errors(out, test)
    assert out["converged"].all()
    assert err["force"] < 1e-2 and err["strain"] < 1e-3 and err["p"] < 0.2, err


def test_ecsw_samples_few_elements_and_keeps_the_accuracy(trained):
    fom, train, test, basis = trained
    w, info = ecsw_weights(GalerkinReductor(fom, basis), train, rtol=1e-4)
    assert info["residual"] <= 1e-4
    assert 0 < info["sampled"].size < fom.mesh.t.shape[1]
    hyper = GalerkinReductor(fom, basis, w).reduce().solve(test.name)
    plain = GalerkinReductor(fom, basis).reduce().solve(test.name)
    assert hyper["converged"].all()
    assert np.max(np.abs(hyper["force"] - plain["force"])) < 1e-3 * np.max(plain["force"])


def test_fibre_and_rest_contributions_cancel_only_in_sum(trained):
    """MODEL.md's pitfall: at a reduced equilibrium the reduced internal force is ~0 (a fit of
    it is degenerate), while its fibre and rest blocks are not."""
    fom, train, _, basis = trained
    red = GalerkinReductor(fom, basis)
    rom = red.reduce()
    s = train[-1]
    q = rom.solve(s.name)["q"]
    fib, rest = (np.concatenate([np.asarray(g[b]) for g in replay_contributions(
        rom.op, s.times, s.activation, q)], axis=1) for b in (0, 1))
    total = (fib + rest).sum(axis=1)[-1]
    assert np.linalg.norm(fib.sum(axis=1)[-1]) > 1e3 * np.linalg.norm(total)


def test_batched_solve_equals_single_solves(trained):
    fom, _, test, basis = trained
    rom = GalerkinReductor(fom, basis[:, :8]).reduce()
    many = rom.solve_many([test.name, "L_A0.5"])
    for mu, out in zip([test.name, "L_A0.5"], many, strict=True):
        one = rom.solve(mu)
        np.testing.assert_allclose(out["force"], one["force"], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(out["D_p"], one["D_p"], rtol=1e-8, atol=1e-10)


def test_newton_falls_back_when_the_guess_is_bad(trained):
    """A wild guess makes plain Newton fail; the restart from the last state converges to the
    same solution as a good guess does."""
    import jax
    import jax.numpy as jnp

    from rom import galerkin

    fom, _, test, basis = trained
    red = GalerkinReductor(fom, basis[:, :8])
    op = red.reduce().op
    newton = jax.jit(galerkin.newton, static_argnames="ctl")
    qs = red.project(test.u)
    states = galerkin.init_states(op, jnp.asarray(qs[0]))
    a0 = float(test.activation[0])
    K0 = galerkin.residual_tangent(op, jnp.asarray(qs[0]), states, 1e30, a0)[1]
    args = (states, 1e30, a0, K0, galerkin.DEFAULT_CONTROL)
    good, _, n_good, ok_good = newton(op, jnp.asarray(qs[0]), jnp.asarray(qs[0]), *args)
    wild = jnp.asarray(qs[0]) + 50.0 * jnp.ones(8)
    bad, _, n_bad, ok_bad = newton(op, wild, jnp.asarray(qs[0]), *args)
    assert bool(ok_good) and bool(ok_bad)
    assert int(n_bad) > int(n_good)
    np.testing.assert_allclose(bad, good, atol=1e-10)
