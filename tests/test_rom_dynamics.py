"""The reduced model's time integration (rom/dynamics.py): the diffrax solver, the lag of the
fibre stretch rate (the DAE's treatment) and its error, measured against the full model."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fullfe.model import build_model
from rom import galerkin
from rom.dynamics import Y, rates, solve
from rom.reductor import GalerkinReductor
from rom.snapshots import fe_snapshots

from .helpers import rel

PROFILE = "NL10_A0.3"


@pytest.fixture(scope="module")
def full_rank(coarse_cfg):
    fom = build_model(coarse_cfg)
    fe = fe_snapshots(fom, PROFILE)
    return fom, fe, GalerkinReductor(fom, np.eye(int((~fom.problem.constrained()).sum())))



def test_default_lag_reproduces_the_fe_force(full_rank):
    """The issue's consistency check: all modes, every element, the default lag eps."""
    fom, fe, red = full_rank
    rom = red.reduce().solve(PROFILE)
    assert fom.cfg["rom"]["rate_lag"] > 0
    assert rom.all_converged
    err = rel(rom.history.force, fe.history.force)
    assert 0 < err < 3e-4, err  # measured 6.4e-5 (README, Verification 10): margin 5x


def test_lag_error_is_first_order_in_eps(full_rank):
    """The DAE's only error against the full model is the lag: O(eps) as eps -> 0."""
    _, fe, red = full_rank
    errs = [rel(red.reduce(rate_lag=eps).solve(PROFILE).history.force, fe.history.force)
            for eps in (1e-2, 1e-3)]
    assert 8 < errs[0] / errs[1] < 12.5, errs  # order 0.9 to 1.1 (measured ratio 9.4)


def test_a_step_integrates_the_continuous_prony_form(full_rank):
    r"""Over a short step the change of :math:`z = H - \tilde S` is the trapezoidal mean of
    the vector field :func:`rom.dynamics.rates` at both ends (the exponential integrator is
    second order), and :math:`\ell` follows its implicit-Euler update."""
    _, _, red = full_rank
    model = red.reduce(rate_lag=1e-3)
    op, ctl = model.op, galerkin.DEFAULT_CONTROL
    step = jax.jit(galerkin.step, static_argnames="ctl")
    st, states, *_ = jax.jit(galerkin.start, static_argnames="ctl")(op, 0.0, ctl)
    for k in range(3):  # build up a history
        st, states, *_ = step(op, st, states, 0.1, 0.1 * (k + 1), ctl)
    h = 1e-3
    st1, states1, f, fl, it, ok = step(op, st, states, h, 0.305, ctl)
    assert bool(ok)
    y = [Y(s, q, f, fl, jnp.asarray(0.0), jnp.asarray(1.0)) for s, q in
         ((states, st.q), (states1, st1.q))]
    r0, r1 = (rates(op, yy).states[0] for yy in y)
    z0, z1 = (s[0].H - s[0].S_dev[:, :, None, :] for s in (states, states1))
    mean = 0.5 * (r0.H + r1.H)
    np.testing.assert_allclose((z1 - z0) / h, mean, atol=1e-3 * float(jnp.max(jnp.abs(mean))))
    lam = states1[0].lam + 1e-3 * r1.lam  # l1 + eps (lambda1 - l1)/eps = lambda1
    dl = (states1[0].lam - states[0].lam) / h
    np.testing.assert_allclose(dl, r1.lam, rtol=1e-8, atol=1e-12)  # implicit Euler
    assert float(jnp.max(jnp.abs(lam - states[0].lam))) > 0


def test_a_failed_step_is_reported_not_raised(full_rank):
    """A NaN activation from step 4 on makes every Newton attempt fail there: the solve
    returns, with that step and all later ones flagged not converged."""
    _, _, red = full_rank
    model = red.reduce()
    a = np.linspace(0.0, 0.3, model.times.size)
    a[4:] = np.nan
    out = solve(model.op, jnp.asarray(model.times), jnp.asarray(a), model.control)
    ok = np.asarray(out["converged"])
    assert ok[:4].all() and not ok[4:].any()


@pytest.mark.slow
def test_batched_solve_in_vmap_chunks_equals_single_solves(full_rank):
    _, _, red = full_rank
    model = red.reduce()
    names = ["NL10_A0.3", "L_A0.5", "NL5_A1.0"]
    many = model.solve_many(names, batch_size=2)  # a chunk of 2 and a remainder of 1
    for name, out in zip(names, many, strict=True):
        one = model.solve(name)
        np.testing.assert_allclose(out.history.force, one.history.force, rtol=1e-9,
                                   atol=1e-12)
        np.testing.assert_allclose(out.history["C_p"], one.history["C_p"], rtol=1e-7,
                                   atol=1e-10)


def test_time_step_convergence_is_first_order():
    """README item 11 in the suite: with every mode and element, the reduced model's force
    converges at first order in the step (as the FE's backward-difference fibre rate), and at
    each step count it stays within its lag error of the FE at the same steps."""
    from rom.convergence import successive_orders

    rows = successive_orders(steps=(10, 20, 40))
    assert all(r["converged"] for r in rows)
    assert 0.8 <= rows[-1]["order"] <= 1.3, rows  # measured 1.10 (README: 1.10-1.23)
    assert max(r["rom_vs_fe"] for r in rows) < 5e-4, rows  # measured 6e-5 to 1e-4
