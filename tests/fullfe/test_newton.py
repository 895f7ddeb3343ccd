"""Newton-Raphson: quadratic convergence, the convergence test, cut-back and its failure report.

Observed order of iteration k: ``p_k = log(r_{k+1}/r_k) / log(r_k/r_{k-1})`` from the residual
norms, over the iterations whose ``r_{k+1}`` lies above the round-off floor (taken as 10x the
level the residual stagnates at when Newton is run past convergence). The estimate is noisy
(pre-asymptotic iterations, and with K/mu ~ 1e4-1e5 the residual norm mixes stiff volumetric
and soft deviatoric modes), so the last estimate above the floor is asserted >= 1.75 and
below 3; a linearly converging Newton (an inconsistent tangent) gives about 1.
"""

import numpy as np
import pytest
from skfem import MeshQuad

from fullfe import (
    NewtonOptions,
    Problem,
    QuasiStatic,
    StepFailure,
    Support,
    Traction,
    solve_quasistatic,
)
from fullfe.fem.newton import newton
from fullfe.materials import load_materials

PAST_CONVERGENCE = NewtonOptions(atol=1e-300, rtol=0.0, max_iter=14, line_search=False)


@pytest.fixture(scope="module")
def mats():
    return load_materials()


def block(n=4):
    return MeshQuad.init_tensor(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1)).with_defaults()


def one_newton_solve(prob, t=1.0, a=0.0, dt=1.0, opts=PAST_CONVERGENCE):
    """One Newton solve from rest to the loads at ``t`` (no history)."""
    asm = prob.assembler()
    free = ~prob.constrained()
    u0 = np.zeros(asm.ndof)
    states = asm.init_states(u0)
    evaluate = lambda v: asm.residual_tangent(v, states, dt, a)  # noqa: E731
    return newton(evaluate, u0, prob.prescribed(t, u0), free, prob.external_force(t), opts)


def observed_orders(res):
    r = np.asarray(res)
    floor = 10.0 * r[-3:].max()  # stagnation level after convergence, x10
    above = np.flatnonzero(r > floor)
    orders = []
    for k in range(1, above[-1]):
        if r[k + 1] > floor and r[k] < r[k - 1]:
            orders.append(np.log(r[k + 1] / r[k]) / np.log(r[k] / r[k - 1]))
    return orders, floor


CASES = {
    "tendon-stretch-shear": lambda m: Problem(
        block(), {"all": m["tendon"]},
        supports=[Support("left"), Support("right", value=(0.4, 0.3))]),
    "tendon-traction": lambda m: Problem(
        block(), {"all": m["tendon"]}, supports=[Support("left")],
        tractions=[Traction("right", (1.0, 3.0))]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_quadratic_convergence(mats, case):
    res = one_newton_solve(CASES[case](mats))
    orders, floor = observed_orders(res.residuals)
    print(f"{case}: residuals {[f'{x:.2e}' for x in res.residuals]}")
    print(f"{case}: floor {floor:.1e}, observed orders {[f'{p:.2f}' for p in orders]}")
    assert res.residuals[-1] < 1e-9 * max(res.residuals)  # it did converge to round-off
    assert len(orders) >= 2
    assert orders[-1] >= 1.75  # the last iteration above the floor is quadratic
    assert max(orders[-2:]) < 3.0  # ... and not faster: the estimate is meaningful


def test_quadratic_convergence_muscle_active(mats):
    """Activated muscle with Prony history and the fibre rate in the tangent (a soft bulk
    modulus, so the residual is not dominated by the volumetric mode and the floor is low)."""
    m = load_materials(matrix={"bulk": 1.0e3})["muscle"]
    prob = Problem(block(), {"all": m}, supports=[Support("left"),
                                                  Support("right", value=(0.2, 0.05))])
    res = one_newton_solve(prob, a=0.7, dt=0.1)
    orders, floor = observed_orders(res.residuals)
    print(f"muscle: residuals {[f'{x:.2e}' for x in res.residuals]}")
    print(f"muscle: floor {floor:.1e}, observed orders {[f'{p:.2f}' for p in orders]}")
    assert len(orders) >= 2 and orders[-1] >= 1.75 and max(orders[-2:]) < 3.0


def test_quadratic_convergence_muscle_error_norm(mats):
    """Passive muscle with its real bulk modulus (K/mu ~ 4e4) under a traction. The residual
    norm of the last iterations mixes the stiff volumetric and soft deviatoric modes (its
    order estimate is about 1 here: 2.3e-1, 7.9e-5, 1.8e-8, floor 1e-10), so the order is
    taken from the error |u_k - u_final| of the iterates instead."""
    prob = Problem(block(), {"all": mats["muscle"]}, supports=[Support("left")],
                   tractions=[Traction("right", (1.0, 0.5))])
    asm = prob.assembler()
    free = ~prob.constrained()
    u0 = np.zeros(asm.ndof)
    states = asm.init_states(u0)
    iterates = []

    def evaluate(v):
        iterates.append(v.copy())
        return asm.residual_tangent(v, states, 1.0, 0.0)

    opts = NewtonOptions(atol=1e-300, rtol=0.0, max_iter=14, line_search=False)
    res = newton(evaluate, u0, prob.prescribed(1.0, u0), free, prob.external_force(1.0), opts)
    assert len(iterates) == len(res.residuals)  # one evaluation per iterate
    err = [np.linalg.norm(u - iterates[-1]) for u in iterates[:-1]]
    err = [e for e in err if e > 1e-13 * np.linalg.norm(iterates[-1])]  # above round-off
    orders = [np.log(err[k + 1] / err[k]) / np.log(err[k] / err[k - 1])
              for k in range(1, len(err) - 1) if err[k] < err[k - 1]]
    print(f"muscle error norms {[f'{e:.1e}' for e in err]}")
    print(f"muscle error-norm orders {[f'{p:.2f}' for p in orders]}")
    assert orders[-1] >= 1.75


# ----------------------------------------------------------------- the convergence test


def test_zero_load_converges_in_zero_iterations(mats):
    prob = Problem(block(), {"all": mats["tendon"]}, supports=[Support("left")])
    sol = solve_quasistatic(prob, [0.0, 1.0])
    info = sol.info[1]
    assert info.iterations == 0 and info.substeps == 1
    assert info.residuals[0] <= NewtonOptions().atol
    assert np.max(np.abs(sol.u)) == 0.0


def test_atol_rtol(mats):
    prob = CASES["tendon-traction"](mats)
    r0 = float(np.linalg.norm(prob.external_force(1.0)[~prob.constrained()]))
    # the initial residual is |f_ext| on the free dofs: a floor above it, or rtol = 1
    # (scale = |f_ext| at rest), accept the rest state
    for opts in (NewtonOptions(atol=1.01 * r0, rtol=0.0), NewtonOptions(atol=0.0, rtol=1.0)):
        res = one_newton_solve(prob, opts=opts)
        assert res.converged and res.iterations == 0 and np.all(res.u == 0)
    # a floor just below it does not
    res = one_newton_solve(prob, opts=NewtonOptions(atol=0.99 * r0, rtol=0.0))
    assert res.converged and res.iterations >= 1
    # the stop is the first iterate with |r| <= atol + rtol * scale
    counts = []
    for atol, rtol in ((1e-2, 0.0), (1e-6, 0.0), (0.0, 1e-10), (1e-9, 1e-9)):
        res = one_newton_solve(prob, opts=NewtonOptions(atol=atol, rtol=rtol))
        f_ext = prob.external_force(1.0)
        scale = max(np.linalg.norm(res.f_int), np.linalg.norm(f_ext))
        assert res.converged
        assert res.residuals[-1] <= atol + rtol * scale
        assert min(res.residuals[:-1]) > atol + rtol * scale * (1 - 1e-6)
        counts.append(res.iterations)
    assert counts[0] < counts[1]
    with pytest.raises(ValueError):
        NewtonOptions(atol=0.0, rtol=0.0)
    with pytest.raises(ValueError):
        NewtonOptions(atol=-1.0)


# ----------------------------------------------------------------- cut-back


def hard_problem(mats):
    """A 60 % stretch with shear in one step."""
    return Problem(block(), {"all": mats["tendon"]},
                   supports=[Support("left"),
                             Support("right", value=lambda t, X: (0.6 * t, 0.3 * t))])


def test_cut_back_recovers(mats):
    prob = hard_problem(mats)
    opts = NewtonOptions(max_iter=6)
    direct = one_newton_solve(prob, opts=opts)
    assert not direct.converged  # the full step fails ...
    sol = solve_quasistatic(prob, [0.0, 1.0], options=opts)
    assert sol.info[1].substeps > 1  # ... and succeeds after cut-back
    fine = solve_quasistatic(prob, np.linspace(0.0, 1.0, 9))
    assert all(i.substeps == 1 for i in fine.info[1:])
    # hyperelastic: the same end state whatever the path
    assert np.max(np.abs(sol.u[-1] - fine.u[-1])) < 1e-8


def test_step_failure_message(mats):
    prob = hard_problem(mats)
    with pytest.raises(StepFailure) as exc:
        solve_quasistatic(prob, [0.0, 2.0], options=NewtonOptions(max_iter=1, max_cutbacks=1))
    err = exc.value
    msg = str(err)
    print(msg)
    assert err.step == 1
    assert err.dt == pytest.approx(1.0)  # one halving of the 2 s step
    assert err.t == pytest.approx(1.0)
    assert "step 1" in msg and "t = 1 s" in msg and "dt = 1 s" in msg
    assert len(err.residuals) == 2  # max_iter + 1 residual norms
    assert "residual history" in msg
    for r in err.residuals:
        assert f"{r:.2e}" in msg
    assert err.reason and err.reason in msg


# ----------------------------------------------------------------- the initial equilibrium


def test_start_is_an_equilibrium_of_its_states(mats):
    """A load at the initial instant: the returned (u, states, f_int) must agree."""
    prob = Problem(block(), {"all": mats["muscle"]},
                   supports=[Support("left"), Support("right", value=(0.05, 0.0))])
    qs = QuasiStatic(prob)
    u, states, f_start = qs.start(0.0)
    f = qs.asm.residual_tangent(u, states, 1e-3, 0.0)[0]  # dt is immaterial: no history
    r = np.linalg.norm(f[qs.free])
    fixed = ~qs.free
    mismatch = np.linalg.norm((f - f_start)[fixed]) / np.linalg.norm(f[fixed])
    print(f"initial state: free |r| = {r:.2e} N, reactions: returned "
          f"{np.linalg.norm(f_start[fixed]):.4g} N vs of the returned states "
          f"{np.linalg.norm(f[fixed]):.4g} N")
    assert r <= 1e-8 * np.linalg.norm(f)
    assert mismatch < 1e-8


# ----------------------------------------------------------------- the predictor


def test_extrapolation_is_exact_for_polynomials_of_its_order():
    """Third order after three equal steps: u_{n+1} of a cubic is exact; second order after
    two (a quadratic), first after one (a line); a cubic is not exact at second order."""
    from fullfe.fem.quasistatic import extrapolation_rate

    dt, t = 0.1, np.arange(5) * 0.1
    for order, u in ((1, lambda t: 2 - 3 * t), (2, lambda t: 1 + t - 4 * t**2),
                     (3, lambda t: 1 + t - 4 * t**2 + 7 * t**3)):
        v = [np.array([(u(t[k + 1]) - u(t[k])) / dt]) for k in range(3 - order, 3)]
        assert len(v) == order
        guess = u(t[3]) + dt * extrapolation_rate(v)[0]
        assert guess == pytest.approx(u(t[4]), abs=1e-12)
    cubic = lambda t: 7 * t**3  # noqa: E731
    v2 = [np.array([(cubic(t[k + 1]) - cubic(t[k])) / dt]) for k in (1, 2)]
    assert abs(cubic(t[3]) + dt * extrapolation_rate(v2)[0] - cubic(t[4])) > 1e-3


def test_guess_order_follows_the_activation(mats):
    """A smooth activation gets the third-order guess; at the edge of a ramp that stops (a
    kink), the order whose activation extrapolation is exact: the first."""
    prob = Problem(block(2), {"all": mats["muscle"]}, supports=[Support("left")])
    dt = 0.1
    for act, expect in ((lambda t: t**2, 3), (lambda t: min(t, 0.3) ** 2, 1)):
        qs = QuasiStatic(prob, act)
        qs.rates = [np.full(qs.asm.ndof, x) for x in (1.0, 2.0, 4.0)]
        qs.act_rates = [(act(k * dt) - act((k - 1) * dt)) / dt for k in (1, 2, 3)]
        qs.last_a, qs.last_dt = act(0.3), dt
        rate = qs._guess_rate(0.4, dt)[0]
        assert rate == {1: 4.0, 2: 6.0, 3: 7.0}[expect]


def test_carried_quadratic_constant_saves_a_tangent(mats):
    """With the r1/r0^2 of a similar solve, a first correction predicted to converge is
    checked with the residual alone: one tangent fewer, the same converged state."""
    prob = Problem(block(), {"all": mats["muscle"]},
                   supports=[Support("left"), Support("right", value=lambda t, X: (0.02 * t, 0.0))])
    asm = prob.assembler()
    free = ~prob.constrained()
    states = asm.init_states(np.zeros(asm.ndof))
    ref = solve_quasistatic(prob, [0.0, 1.0])
    guess = ref.u[-1].ravel() * (1 + 1e-5)  # a good predictor: close to the solution
    counts = {"T": 0, "r": 0}

    def evaluate(v):
        counts["T"] += 1
        return asm.residual_tangent(v, states, 1.0, 0.0)

    def residual(v):
        counts["r"] += 1
        return asm.residual(v, states, 1.0, 0.0)

    f_ext = prob.external_force(1.0)
    runs = []
    for q in (None, "carried"):
        counts.update(T=0, r=0)
        if q == "carried":  # the constant of the first solve, as the stepper carries it
            q = runs[0][1].residuals[1] / runs[0][1].residuals[0] ** 2
        res = newton(evaluate, guess, guess, free, f_ext, NewtonOptions(), residual=residual,
                     quadratic=q)
        assert res.converged
        runs.append((dict(counts), res))
    assert runs[0][0] == {"T": 2, "r": 0} and runs[1][0] == {"T": 1, "r": 1}
    np.testing.assert_array_equal(runs[0][1].u, runs[1][1].u)
