"""The reduced model's time integration (rom/reduced/dynamics.py): the diffrax solver, the lag of
the fibre stretch rate (the DAE's treatment) and its error, measured against the full model."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fullfe.materials.laws import Muscle
from fullfe.muscle.model import build_model
from rom.reduced import dynamics as dyn
from rom.reduced import operator as opr
from rom.reduced.dynamics import Y, rates
from rom.reduced.newton import NewtonControl
from rom.reduction.reductor import GalerkinReductor
from rom.reduction.snapshots import fe_snapshots
from tests.helpers import coarse_config, rel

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
    assert 0 < err < 3e-4, err  # measured 6.4e-5 (fullfe/ENGINE.md, Verification 10): margin 5x


def test_lag_error_is_first_order_in_eps(full_rank):
    """The DAE's only error against the full model is the lag: O(eps) as eps -> 0."""
    _, fe, red = full_rank
    errs = [rel(red.reduce(rate_lag=eps).solve(PROFILE).history.force, fe.history.force)
            for eps in (1e-2, 1e-3)]
    assert 8 < errs[0] / errs[1] < 12.5, errs  # order 0.9 to 1.1 (measured ratio 9.4)


def test_the_start_is_the_first_step_and_leaves_the_history_free_state(full_rank):
    """The start is a step of the solve's own loop: an infinitely slow step from rest. The
    states it leaves are the history-free ones at its solution (what the full model sets
    after its start): the Prony terms vanish and the lagged stretch is the stretch."""
    _, _, red = full_rank
    model = red.reduce()
    op, ctl, a0 = model.op, model.control, 0.02  # from rest: 0.05 is too far (as before)
    c, st, (n, nt), cuts, ok = jax.jit(dyn.start, static_argnames="ctl")(op, a0, ctl)
    assert bool(ok) and int(cuts) == 0 and int(n) >= 2 and 1 <= int(nt) <= int(n)
    assert not bool(c.first) and float(jnp.linalg.norm(c.q)) > 0
    belly = [i for i, m in enumerate(op.materials) if isinstance(m, Muscle)]
    assert len(belly) == 1
    free = opr.newton_states(op, c.q)[belly[0]]  # at the belly's Newton points
    got = st.newton[belly[0]]
    scale = float(jnp.max(jnp.abs(free.S_dev)))
    assert scale > 0
    np.testing.assert_allclose(got.S_dev, free.S_dev, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(got.lam, free.lam, rtol=1e-14, atol=0)
    assert float(jnp.max(jnp.abs(got.H))) < 1e-20 * scale
    sol = model.solve(np.full(model.times.shape, a0))  # the loop's first saved instant
    np.testing.assert_allclose(sol.q[0], c.q, rtol=1e-12, atol=1e-15)
    assert sol.iterations[0] == n and sol.tangents[0] == nt


def test_the_chord_reuses_kept_factors_and_meets_the_same_test(full_rank):
    """``[rom] tangent = "chord"`` and ``"secant"`` (rom/reduced/newton.py): from near a
    solution, with the inverse a Newton solve left there, the chord converges on residuals
    alone (no tangent), where Newton takes one, and so does the secant form; all meet the same
    test, so they agree to the tolerance. A whole solve with the model's default (the secant
    form, the adaptive predictor) agrees with Newton's far below the model's errors."""
    from rom.reduced.newton import Factors, robust

    fom, fe, red = full_rank
    model = red.reduce()
    default = model.control
    assert default.chord and default.secant and default.predictor == "adaptive"
    ctl = default._replace(chord=False)  # Newton
    model.control = ctl
    sol = model.solve(PROFILE)
    op, k = model.op, 5
    q = jnp.asarray(sol.q[k])
    states = opr.newton_states(op, q)
    frozen = tuple(opr.freeze(m, x, 0.1) for m, x in zip(op.materials, states, strict=True))
    a = float(sol.history.activation[k])
    step = jax.jit(robust, static_argnames="ctl")
    qn, fac, _, n, nt, ok = step(op, q * 1.001, frozen, a, ctl, Factors.none(q.size, q.dtype),
                                 True)
    assert bool(ok) and int(nt) >= 1
    near = qn * (1 + 1e-5)
    for variant in (ctl._replace(chord=True, secant=False), default):
        qc, _, _, n, nt, ok = step(op, near, frozen, a, variant, fac, False)
        assert bool(ok) and int(nt) == 0 and int(n) >= 2
        assert float(jnp.linalg.norm(qc - qn)) <= 2 * ctl.xtol * float(jnp.linalg.norm(qn))
    assert int(step(op, near, frozen, a, ctl, fac, False)[4]) >= 1  # Newton: a tangent
    model.control = default
    whole = model.solve(PROFILE)
    assert whole.all_converged and np.all(whole.tangents <= whole.iterations)
    assert rel(whole.history.force, sol.history.force) < 1e-8  # measured 1.7e-10
    assert max(rel(whole.history.roi[x], sol.history.roi[x]) for x in sol.history.roi) < 1e-7


@pytest.mark.slow  # 40-60 s from a cold compilation cache (CI's 8-minute budget)
def test_a_step_integrates_the_continuous_prony_form(full_rank):
    r"""Over a short step the change of :math:`z = H - \tilde S` is the trapezoidal mean of
    the vector field :func:`rom.reduced.dynamics.rates` at both ends (the exponential integrator is
    second order), and :math:`\ell` follows its implicit-Euler update."""
    _, _, red = full_rank
    model = red.reduce(rate_lag=1e-3)
    op, ctl = model.op, model.control
    step = jax.jit(dyn.robust_step, static_argnames=("ctl", "activation"))
    c, st, *_ = jax.jit(dyn.start, static_argnames="ctl")(op, 0.0, ctl)
    ramp = lambda t: 1.0 * t  # noqa: E731
    for k in range(3):  # build up a history
        c, st, *_ = step(op, c, st, 0.1 * k, 0.1 * (k + 1), ramp, ctl)
    h = 1e-3
    c1, st1, it, cuts, ok = step(op, c, st, 0.3, 0.3 + h, ramp, ctl)
    assert bool(ok) and int(cuts) == 0
    zero = jnp.asarray(0.0)
    y = [Y(s, q, zero, zero, zero, jnp.asarray(1.0))
         for s, q in ((st, c.q), (st1, c1.q))]
    r0, r1 = (rates(op, yy).states.newton[0] for yy in y)
    z0, z1 = (s.newton[0].H - s.newton[0].S_dev[:, None, :] for s in (st, st1))
    mean = 0.5 * (r0.H + r1.H)
    np.testing.assert_allclose((z1 - z0) / h, mean, atol=1e-3 * float(jnp.max(jnp.abs(mean))))
    dl = (st1.newton[0].lam - st.newton[0].lam) / h
    np.testing.assert_allclose(dl, r1.lam, rtol=1e-8, atol=1e-12)  # implicit Euler
    assert float(jnp.max(jnp.abs(dl))) > 0


def test_a_failed_step_is_reported_not_raised(full_rank):
    """A NaN activation from step 4 on makes every Newton attempt fail there, cut-backs
    included: the solve returns, with that step and all later ones flagged not converged."""
    _, _, red = full_rank
    model = red.reduce()
    a = np.linspace(0.0, 0.3, model.times.size)
    a[4:] = np.nan
    out = dyn.solve(model.op, jnp.asarray(model.times), jnp.asarray(a), model.control)
    ok = np.asarray(out["converged"])
    assert ok[:4].all() and not ok[4:].any()


def test_newton_gives_up_at_its_divergence_guard(full_rank):
    """Newton from rest to a jump of the activation to 1 diverges: it gives up where |R|
    exceeds the guard's multiple of its smallest value, sooner at the guess's guard
    (``EARLY_DIVERGENCE``, where a retry follows) than at the full model's."""
    from rom.reduced import newton

    _, _, red = full_rank
    model = red.reduce(rate_lag=0.0)
    op, ctl = model.op, model.control
    _, st = dyn.rest(op, 0.0)
    frozen = dyn._frozen(op, st, 0.01)
    q0 = jnp.zeros(op.n_modes)
    run = jax.jit(lambda guard: newton.robust(op, q0, frozen, 1.0, ctl,
                                              newton.Factors.none(q0.size, q0.dtype), True,
                                              guard)[3:])
    early, full = (run(g) for g in (newton.EARLY_DIVERGENCE, newton.DIVERGENCE))
    assert not bool(early[2]) and not bool(full[2])
    assert 1 < int(early[0]) < int(full[0]) < ctl.max_iter  # measured 4 and 11


def test_a_step_it_cannot_solve_is_cut_back(full_rank):
    """With Newton held to 6 evaluations, the step where the activation jumps from 0 to 1
    fails at full size; halving it converges. The halves are real shorter steps: the answer
    is closer to the FE on a 4x finer grid than the FE's own full step is."""
    fom, _, red = full_rank
    from fullfe.muscle.profiles import Profile

    prof = Profile(name="jump", family="csv", A0=1.0, times=(0.0, 0.2, 0.3, 1.0),
                   values=(0.0, 0.0, 1.0, 1.0))
    model = red.reduce(rate_lag=0.0, control=NewtonControl(xtol=1e-8, max_iter=6))
    sol = model.solve(prof)
    assert sol.all_converged and sol.cutbacks[3] > 0
    coarse = fe_snapshots(fom, prof).history.force
    fine_model = build_model(coarse_config(steps=40))
    fine = fe_snapshots(fine_model, prof).history.force[::4]
    assert rel(sol.history.force, fine) < rel(coarse, fine)


@pytest.mark.slow
def test_batched_solve_in_vmap_chunks_equals_single_solves(full_rank):
    _, _, red = full_rank
    model = red.reduce()
    names = ["NL10_A0.3", "L_A0.5", "NL5_A1.0"]
    many = model.solve_many(names, vectorize=True)  # vmapped, fixed Newton evaluations
    for name, out in zip(names, many, strict=True):
        one = model.solve(name)  # the robust path: the two agree to Newton's tolerance
        np.testing.assert_allclose(out.history.force, one.history.force, rtol=1e-6,
                                   atol=1e-9)
        np.testing.assert_allclose(out.history["C_p"], one.history["C_p"], rtol=1e-5,
                                   atol=1e-8)


@pytest.mark.slow  # 40-60 s from a cold compilation cache (CI's 8-minute budget)
def test_time_step_convergence_is_first_order():
    """fullfe/ENGINE.md's Verification 11 in the suite: with every mode and element, the
    reduced model's force converges at first order in the step (as the FE's backward-difference
    fibre rate), and at each step count it stays within its lag error of the FE at the same
    steps."""
    from rom.reduction.convergence import successive_orders

    rows = successive_orders(steps=(10, 20, 40))
    assert all(r["converged"] for r in rows)
    assert 0.8 <= rows[-1]["order"] <= 1.3, rows  # measured 1.10 (fullfe/ENGINE.md: 1.10-1.23)
    assert max(r["rom_vs_fe"] for r in rows) < 5e-4, rows  # measured 6e-5 to 1e-4
