"""The reduced model with every mode and every Gauss point at its exact weight (and no lag
of the fibre rate) is the full model."""

import numpy as np
import pytest

from fullfe.muscle.history import ROI_NAMES
from fullfe.muscle.model import build_model
from fullfe.muscle.profiles import get_profile
from rom.reduced.newton import NewtonControl
from rom.reduction.reductor import GalerkinReductor
from rom.reduction.snapshots import fe_snapshots
from tests.helpers import rel

PROFILE = "NL10_A0.3"


@pytest.fixture(scope="module")
def full_rank(coarse_cfg):
    fom = build_model(coarse_cfg)
    fe = fe_snapshots(fom, PROFILE)
    reductor = GalerkinReductor(fom, np.eye(int((~fom.problem.constrained()).sum())))
    # rate_lag = 0: the full model's backward-difference fibre rate, the same discrete
    # equations; a tight Newton tolerance, so that what remains is the FE's own tolerance
    control = NewtonControl(xtol=1e-12)
    return fe, reductor, reductor.reduce(rate_lag=0.0, control=control).solve(PROFILE)


def test_full_rank_rom_reproduces_the_fe_force(full_rank):
    fe, _, rom = full_rank
    assert rom.all_converged
    assert np.max(fe.history.force) > 0.1  # a real contraction, not a trivial zero
    assert rel(rom.history.force, fe.history.force) < 5e-9  # measured 6.2e-10


def test_full_rank_rom_reproduces_displacements_and_roi_outputs(full_rank):
    fe, reductor, rom = full_rank
    assert rel(reductor.reconstruct(rom.q), fe.u) < 5e-9  # measured 7.7e-10
    for roi in ROI_NAMES:
        for q in ("p", "p_hyd", "e1", "gmax", "evol"):
            # measured at most 4.3e-9 (A, p_hyd): the FE's Newton tolerance; margin 7x
            assert rel(rom.history[f"{roi}_{q}"], fe.history[f"{roi}_{q}"]) < 3e-8, (roi, q)


def test_reconstruct_is_zero_on_the_supports(full_rank):
    _, reductor, rom = full_rank
    u = reductor.reconstruct(rom.q).reshape(rom.q.shape[0], -1)
    assert np.all(u[:, ~reductor.free] == 0.0)
    np.testing.assert_allclose(reductor.project(reductor.reconstruct(rom.q)), rom.q,
                               atol=1e-14)


def test_reductor_refuses_bad_input(coarse_cfg):
    fom = build_model(coarse_cfg)
    n_free = int((~fom.problem.constrained()).sum())
    with pytest.raises(ValueError, match="basis"):
        GalerkinReductor(fom, np.eye(n_free + 2))
    with pytest.raises(ValueError, match="weights"):
        GalerkinReductor(fom, np.eye(n_free), weights=-np.ones((fom.mesh.t.shape[1], 4)))
    with pytest.raises(ValueError, match="weights"):
        GalerkinReductor(fom, np.eye(n_free), weights=np.ones(fom.mesh.t.shape[1]))


def test_the_lifting_of_the_grip_is_exact_in_the_full_rank_limit(coarse_cfg):
    """A length history enters the reduced model through the lifting u = Φq + ΔL e_grip
    (issue 28's reduced model, its kernel): with every mode and point it is the FE under the
    same history; with ΔL = 0 it is the isometric solve, bit for bit; its answer is never
    trusted by a model not trained on length histories; a model built without the lifting
    refuses. The history is a lengthening ramp from rest at mid-contraction: at its onset the
    reduced Newton starts from the full model's consistent predictor (without it the first
    trial inverted the elements at the grip, and the step was cut back: 8e-4 off the FE)."""
    from fullfe.muscle.lengths import get_length
    from fullfe.runs.run import run_profile

    fom = build_model(coarse_cfg)
    n_free = int((~fom.problem.constrained()).sum())
    control = NewtonControl(xtol=1e-12)
    rom = GalerkinReductor(fom, np.eye(n_free), lifted=True).reduce(rate_lag=0.0,
                                                                     control=control)
    lengthening = get_length("ramp:v=0.5,onset=0.5")
    rec = {}
    run_profile(fom, get_profile(PROFILE), recorder=rec, length=lengthening)
    sol = rom.solve(PROFILE, length=lengthening)
    assert sol.all_converged and np.sum(sol.cutbacks) == 0
    assert rel(sol.history.force, rec["history"].force) < 5e-9  # measured 7.0e-10
    # the pressure is K times the small volume change: the FE's own residual tolerance
    # (1e-9) shows in it most; measured 2.9e-8 (5.6e-10 on a shortening ramp), far below any
    # truncation error of a reduced basis (1e-4 and more)
    assert rel(sol.history["D_p"], rec["history"]["D_p"]) < 1e-7
    assert not sol.estimate.trusted and "length history" in sol.estimate.reasons[-1]
    still = rom.solve(PROFILE, length=np.zeros(rom.times.size))
    iso = rom.solve(PROFILE)
    assert np.array_equal(still.history.force, iso.history.force)
    flat = GalerkinReductor(fom, np.eye(n_free)[:, :4]).reduce()
    with pytest.raises(ValueError, match="no lifting of the grip"):
        flat.solve(PROFILE, length=lengthening)


def test_a_single_precision_operator_evaluates_in_single_precision(full_rank):
    """rom.reduced.operator.cast: every array of the operator and the materials in float32,
    so the residual and its tangent are float32 (nothing promotes them back), and equal the
    float64 ones to single precision's round-off, away from equilibrium."""
    import jax
    import jax.numpy as jnp

    from rom.reduced import operator as opr
    from rom.reduced.pointwise import point_force

    _, reductor, rom = full_rank
    # a 20-column basis that holds the full-rank state of step 5 exactly (its first column),
    # so the check is at a real deformed state without the full-rank operator's cost
    u = np.asarray(rom.q[5])
    basis = np.column_stack([u / np.linalg.norm(u), np.eye(u.size)[:, :19]])
    op64 = GalerkinReductor(reductor.fom, basis).reduce(rate_lag=0.0).op
    op32 = opr.cast(op64, jnp.float32)
    q = np.r_[np.linalg.norm(u), np.zeros(19)]

    def at(op, dtype):  # jitted: eager op-by-op states over every point take seconds
        x = jnp.asarray(q, dtype)
        states = jax.jit(opr.newton_states)(op, x)
        frozen = jax.jit(lambda s: tuple(opr.freeze(m, z, jnp.asarray(0.01, dtype))
                                         for m, z in zip(op.materials, s, strict=True)))(states)
        return x, frozen, jax.jit(opr.residual_tangent)(op, x, frozen, jnp.asarray(0.9, dtype))

    x, frozen, (R64, K64, *_) = at(op64, jnp.float64)
    _, _, (R32, K32, *_) = at(op32, jnp.float32)
    assert R32.dtype == K32.dtype == jnp.float32
    assert np.linalg.norm(R64) > 1e-3  # away from equilibrium: a = 0.9 at a state of a = 0.3
    # the residual is a sum of point forces; in float32 each carries the volumetric
    # stress's round-off, K (J - 1) with J from F to float32's epsilon: K eps per unit
    # stress, K / c10 = 4.5e4 times the deviatoric stresses' (rom/ROM.md, Speed)
    forces = jax.jit(jax.vmap(point_force, in_axes=(None, 0, 0, 0, None)))
    terms = sum(jnp.abs(jnp.einsum("pk,pkr->pr", forces(m, opr.point_f(p, x), p.weight, fz,
                                                        0.9)[0], p.G)).sum(axis=0)
                for m, p, fz in zip(op64.materials, op64.newton, frozen, strict=True))
    err = np.max(np.abs(R32 - R64) / (op64.thickness * np.asarray(terms)))
    eps = float(jnp.finfo(jnp.float32).eps)
    # far above float32's epsilon (the amplification above: K eps / c10 = 5e-3 per unit of
    # the belly's stress scale), far below a wrong answer's 1: measured 0.037 and 0.054 on
    # two states
    assert 100 * eps < err < 0.2, err
    assert np.abs(K32 - K64).max() < 1e-4 * np.abs(K64).max()  # measured 7.9e-7


def test_the_grip_derivative_of_the_reduced_residual_is_its_jvp(coarse_cfg):
    """The consistent predictor's ∂R/∂ΔL (``residual_tangent(..., lift=True)``, from the
    points' tangents and the lifting's rows) equals the forward-mode derivative of the
    residual in ΔL, at a deformed state with the grip moved."""
    import jax
    import jax.numpy as jnp

    from rom.reduced import operator as opr

    fom = build_model(coarse_cfg)
    n_free = int((~fom.problem.constrained()).sum())
    rng = np.random.default_rng(3)
    basis = np.linalg.qr(rng.standard_normal((n_free, 12)))[0]
    op = GalerkinReductor(fom, basis, lifted=True).reduce(rate_lag=0.0).op
    q = jnp.asarray(0.02 * rng.standard_normal(12))
    states = jax.jit(opr.newton_states)(op, q)
    frozen = tuple(opr.freeze(m, z, jnp.asarray(0.01)) for m, z in
                   zip(op.materials, states, strict=True))
    a, L = jnp.asarray(0.6), jnp.asarray(0.03)
    _, _, RL, _, jmin = jax.jit(opr.residual_tangent, static_argnames="lift")(
        op, q, frozen, (a, L), lift=True)
    _, jvp = jax.jit(lambda x: jax.jvp(lambda y: opr.residual(op, q, frozen, (a, y))[0],
                                       (x,), (jnp.ones_like(x),)))(L)
    assert float(jmin) > 0 and float(jnp.linalg.norm(jvp)) > 1.0  # a real derivative
    assert rel(np.asarray(RL), np.asarray(jvp)) < 1e-12
