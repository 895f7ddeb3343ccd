"""The Gauss-point cubature: every point at its exact weight is the unreduced projection; the
point kernel summed over an element is the element; the greedy NNLS; the fitted cubature
integrates the training forces for any activation."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import nnls

from fullfe.fem.element import element_residual_tangent
from fullfe.fem.point import point_residual
from fullfe.fem.quasistatic import solve_quasistatic
from fullfe.muscle.model import build_model
from fullfe.muscle.profiles import get_profile
from rom.reduced import operator as opr
from rom.reduction.cubature import (
    STATE_FLOOR,
    all_points,
    cubature_weights,
    fit_system,
    point_forces,
)
from rom.reduction.nnls import _ActiveQR, _factor, greedy_nnls
from rom.reduction.reductor import GalerkinReductor, null_indicator, point_sizes
from rom.reduction.snapshots import fe_snapshots
from rom.training.greedy import BUCKET, HEADROOM, GreedyState, screen_modes, screen_sizes

residual_tangent = jax.jit(opr.residual_tangent)


@pytest.fixture(scope="module")
def stepped(coarse_cfg):
    """A full-model state after two steps (non-trivial Prony and fibre states)."""
    fom = build_model(coarse_cfg)
    states = []
    sol = solve_quasistatic(fom.problem, fom.times()[:3], get_profile("NL10_A1.0"), fom.options,
                            callback=lambda k, t, u, s, f, i: states.append(s))
    return fom, sol, states


def _point_states(red, states, group_states):
    """The assembler's element states (per group) at the reductor's Newton points."""
    out = []
    for g, grp in enumerate(red.groups):
        e, q = np.nonzero(red.weights[grp.elements] > 0)
        out.append(jax.tree.map(lambda x, e=e, q=q: x[e, q], group_states[g]))
    return out


def test_every_point_at_its_exact_weight_is_the_unreduced_projection(stepped):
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
    op = red.reduce(rate_lag=0.0).op  # the assembler's fibre rate
    pst = _point_states(red, None, states[1])
    frozen = tuple(opr.freeze(m, s, dt) for m, s in zip(op.materials, pst, strict=True))
    R, Kr, _, _ = residual_tangent(op, jnp.asarray(q), frozen, a)
    np.testing.assert_allclose(R, basis.T @ f[free], rtol=1e-10, atol=1e-10 * np.abs(f).max())
    np.testing.assert_allclose(Kr, basis.T @ (K @ basis), rtol=1e-9)
    w = red.wdet.copy()
    w[0] *= 2.0
    op2 = GalerkinReductor(fom, basis, w).reduce(rate_lag=0.0).op
    R2 = residual_tangent(op2, jnp.asarray(q), frozen, a)[0]
    assert np.max(np.abs(R2 - R)) > 1e-6 * np.abs(R).max()  # the weights do enter


def _sparse_reductor(fom, rng):
    """A reductor of 4 random orthonormal modes with about 5 % of the points weighted."""
    free = ~fom.problem.constrained()
    basis = np.linalg.qr(rng.standard_normal((free.sum(), 4)))[0]
    wdet = GalerkinReductor(fom, basis).wdet
    return GalerkinReductor(fom, basis, np.where(rng.random(wdet.shape) < 0.05, wdet, 0.0))


def test_padding_to_an_earlier_models_sizes_adds_only_weightless_points(stepped):
    """A model padded to at least the point sets of an earlier one (so that the two share a
    compilation) has those sizes and the same reduced residual."""
    fom, sol, states = stepped
    rng = np.random.default_rng(4)
    red = _sparse_reductor(fom, rng)
    plain = red.operator(0.0, bucket=8)
    newton, _ = point_sizes(plain)
    assert all(n % 8 == 0 for n in newton)
    bigger = tuple(n + 13 for n in newton)
    padded = red.operator(0.0, bucket=8, at_least=(bigger, (0,) * len(bigger)))
    assert point_sizes(padded)[0] == bigger
    assert point_sizes(red.operator(0.0, bucket=8, at_least=point_sizes(plain))) == \
        point_sizes(plain)  # what fits is not padded further
    q = jnp.asarray(rng.standard_normal(4) * 1e-3)
    st = [opr.init_states(m, p, q) for m, p in zip(plain.materials, plain.newton, strict=True)]
    grown = [jax.tree.map(lambda x, k=k: jnp.concatenate([x, jnp.repeat(x[:1], k, axis=0)]), s)
             for s, k in zip(st, np.subtract(bigger, newton), strict=True)]  # the pads' copies
    R = []
    for op, states in ((plain, st), (padded, grown)):
        frozen = tuple(opr.freeze(m, x, 0.1) for m, x in zip(op.materials, states, strict=True))
        R.append(np.asarray(opr.residual(op, q, frozen, 0.5)[0]))  # eager: no compilation
    np.testing.assert_allclose(R[1], R[0], rtol=1e-12, atol=1e-14 * np.abs(R[0]).max())


def test_a_model_without_an_indicator_padded_to_a_screened_ones_sizes_has_its_shapes(stepped):
    """A cross-validation fold has no error indicator; with a null one (zero extra modes, no
    points) padded to a screened model's sizes its operator has that model's structure and
    array shapes (what a jitted solve is compiled for), and its indicator's point sets
    are weightless padding alone."""
    fom = stepped[0]
    rng = np.random.default_rng(6)
    red = _sparse_reductor(fom, rng)
    free = ~fom.problem.constrained()
    spare = np.where((red.weights == 0) & (rng.random(red.weights.shape) < 0.05), red.wdet, 0.0)
    red.indicator = (rng.standard_normal((free.sum(), 2)), spare)
    screened = red.operator(0.0, bucket=8, modes=4)
    fold = GalerkinReductor(fom, red.basis, red.weights)  # no indicator
    assert fold.operator(0.0, bucket=8).indicator == ()
    fold.indicator = null_indicator(red)
    op = fold.operator(0.0, bucket=8, at_least=point_sizes(screened), modes=4)
    assert jax.tree.structure(op) == jax.tree.structure(screened)
    assert [jax.typeof(x) for x in jax.tree.leaves(op)] == \
        [jax.typeof(x) for x in jax.tree.leaves(screened)]
    assert all(p.size > 0 and not np.any(p.weight) and not np.any(p.G[..., 4:])
               for p in op.indicator)  # weightless, and the extra modes zero


def test_a_screening_pads_to_the_last_sizes_or_makes_room(stepped):
    """The greedy's screenings share a compilation: padded to as many modes as the last one,
    a screening pads to its sizes; else (a compilation anyway) it pads to HEADROOM times its
    own, times the ratio of the modes it pads to, so that the next ones fit."""
    red = _sparse_reductor(stepped[0], np.random.default_rng(5))
    own = point_sizes(red.operator(0.0, bucket=BUCKET))[0]
    state = GreedyState([])
    first = screen_sizes(red, state)
    assert screen_modes(red, state) == 4
    assert all(n >= HEADROOM * k for n, k in zip(first[0], own, strict=True))
    state.sizes, state.modes = ((99, 98), (0, 0)), 4
    assert screen_sizes(red, state) == ((99, 98), (0, 0))  # as many modes: the last sizes
    state.modes = 5
    assert screen_sizes(red, state) == first  # another basis size: room again
    capped = GreedyState([], cap=6)  # the settings' modes: a 4-mode basis pads to 6
    assert screen_modes(red, capped) == 6
    assert all(n >= HEADROOM * 1.5 * k
               for n, k in zip(screen_sizes(red, capped)[0], own, strict=True))


def test_zero_modes_padded_leave_the_residual_and_tangent_and_are_decoupled(stepped):
    """A basis padded with zero modes (a screening's, to share the compiled solve of the
    larger bases after it): the residual is the unpadded one with zeros after it, the
    tangent the unpadded one with the identity on the padded block, so Newton leaves the
    padded coordinates at zero."""
    fom = stepped[0]
    rng = np.random.default_rng(7)
    red = _sparse_reductor(fom, rng)
    plain, padded = red.operator(0.0), red.operator(0.0, modes=7)
    assert plain.idle is None and padded.n_modes == 7
    np.testing.assert_array_equal(padded.idle, [0, 0, 0, 0, 1, 1, 1])
    wider = GalerkinReductor(fom, np.pad(red.basis, ((0, 0), (0, 3)), constant_values=0.1),
                             red.weights).operator(0.0, modes=7)  # 7 modes of its own
    assert jax.tree.structure(wider) == jax.tree.structure(padded)  # one compilation
    assert [jax.typeof(x) for x in jax.tree.leaves(wider)] == \
        [jax.typeof(x) for x in jax.tree.leaves(padded)]
    assert not np.any(wider.idle)
    q = jnp.asarray(rng.standard_normal(4) * 1e-3)
    out = []
    for op, x in ((plain, q), (padded, jnp.concatenate([q, jnp.zeros(3)]))):
        st = [opr.init_states(m, p, x) for m, p in zip(op.materials, op.newton, strict=True)]
        frozen = tuple(opr.freeze(m, s, 0.1) for m, s in zip(op.materials, st, strict=True))
        out.append([np.asarray(v) for v in residual_tangent(op, x, frozen, 0.5)[:2]])
    (R, K), (Rp, Kp) = out
    np.testing.assert_allclose(Rp[:4], R, rtol=1e-12, atol=1e-14 * np.abs(R).max())
    np.testing.assert_allclose(Kp[:4, :4], K, rtol=1e-12, atol=1e-14 * np.abs(K).max())
    np.testing.assert_array_equal(Rp[4:], 0.0)
    np.testing.assert_array_equal(Kp[4:, 4:], np.eye(3))
    np.testing.assert_array_equal(Kp[:4, 4:], 0.0)
    np.testing.assert_array_equal(Kp[4:, :4], 0.0)


def test_the_four_points_of_an_element_are_the_element(stepped):
    """The point kernel of the cubature's training forces (fullfe/fem/point.py), summed
    over an element's four points at their exact weights, is the element's residual."""
    fom, sol, states = stepped
    mat = fom.problem.groups()[0].material  # the muscle
    asm = fom.problem.assembler()
    e = 5
    u_e = asm.element_u(sol.u[2].ravel(), 0)[e]
    dNdX, wdet = asm.geo[0][0][e], asm.geo[0][1][e]
    st = jax.tree.map(lambda x: x[e], states[1][0])
    r, _, _ = eqx.filter_jit(element_residual_tangent)(mat, u_e, dNdX, wdet, st, 0.1, 0.6)
    rs = 0.0
    point = eqx.filter_jit(point_residual)  # one compilation for the four points
    for k in range(4):
        fz = mat.freeze(jax.tree.map(lambda x, k=k: x[k], st), 0.1)
        rs = rs + point(mat, u_e, dNdX, wdet, jnp.eye(4)[k], wdet[k], fz, 0.6)[0]
    # the same arithmetic up to its order: round-off, amplified in the volumetric stress by
    # bulk / c10 ~ 4.5e4 (a structural error would be of order one)
    np.testing.assert_allclose(rs, r, rtol=1e-9, atol=1e-9 * np.abs(r).max())


def _normal(G, b):
    return G.T @ G, G.T @ b, float(b @ b)


def test_greedy_nnls_reaches_its_tolerance_with_few_columns():
    rng = np.random.default_rng(1)
    G = np.abs(rng.standard_normal((200, 60)))
    w_true = np.zeros(60)
    w_true[[3, 17, 42]] = [1.0, 2.5, 0.7]
    # from the normal equations, a residual is resolved down to about sqrt(eps) ~ 1e-8
    w, res = greedy_nnls(*_normal(G, G @ w_true), rtol=1e-6)
    assert res <= 1e-6 and np.all(w >= 0)
    assert np.count_nonzero(w) <= 3
    np.testing.assert_allclose(w, w_true, atol=1e-6)


def test_greedy_nnls_at_zero_tolerance_is_the_nnls_optimum():
    rng = np.random.default_rng(2)
    G, b = rng.standard_normal((40, 25)), rng.standard_normal(40)
    w, res = greedy_nnls(*_normal(G, b), rtol=0.0)
    _, r_ref = nnls(G, b)
    assert np.all(w >= 0)
    np.testing.assert_allclose(res * np.linalg.norm(b), r_ref, rtol=1e-6)


def test_the_updated_qr_solves_as_a_new_least_squares_after_adds_and_drops():
    """The NNLS's QR, updated column by column and downdated by Givens rotations, gives the
    least squares of a factorisation from scratch, whatever the order of changes."""
    rng = np.random.default_rng(3)
    M, b = rng.standard_normal((60, 30)), rng.standard_normal(60)
    qr = _ActiveQR(M, b)
    active: list[int] = []
    for step in range(40):
        if active and step % 3 == 2:  # drop one or two, anywhere in the set
            for j in rng.choice(active, size=min(len(active), 1 + step % 2), replace=False):
                active.remove(int(j))
        else:
            active.append(int(rng.choice([j for j in range(30) if j not in active])))
        idx = np.sort(active)
        z = qr.solve(idx)
        ref = np.linalg.lstsq(M[:, idx], b, rcond=None)[0]
        np.testing.assert_allclose(z, ref, rtol=1e-9, atol=1e-12)


def test_the_qr_of_more_active_columns_than_the_gram_has_rank_solves_by_least_squares():
    """When the active set outgrows the Gram's rank (M has as many rows as that rank), the
    QR of its columns is wide: the solve is the minimum-norm least squares, as a fresh one
    (it raised: a cubature fit of the model of length histories stopped there)."""
    rng = np.random.default_rng(5)
    M, b = rng.standard_normal((4, 9)), rng.standard_normal(4)
    qr = _ActiveQR(M, b)
    for idx in (np.arange(3), np.arange(6), np.array([0, 2, 4, 5, 7, 8])):  # 2 added: a new QR
        z = qr.solve(idx)
        np.testing.assert_allclose(z, np.linalg.lstsq(M[:, idx], b, rcond=None)[0],
                                   rtol=1e-9, atol=1e-12)
    qr = _ActiveQR(M, b)
    for idx in [np.arange(k) for k in range(1, 8)] + [np.array([0, 1, 2, 4, 5, 6]),
                                                        np.array([0, 2, 4]), np.array([2])]:
        z = qr.solve(idx)  # a column at a time past the rank, then drops from a wide QR
        np.testing.assert_allclose(M[:, idx] @ z, M[:, idx] @ np.linalg.lstsq(
            M[:, idx], b, rcond=None)[0], rtol=1e-9, atol=1e-12)


def test_the_cubature_integrates_the_training_forces_at_any_activation(coarse_cfg):
    """Fitted on one history's three blocks, the weights reproduce the exact projection of
    the internal force at a training displacement for activations the history never had."""
    fom = build_model(coarse_cfg)
    snap = fe_snapshots(fom, "NL10_A0.5")
    rng = np.random.default_rng(3)
    basis = np.linalg.qr(rng.standard_normal(((~fom.problem.constrained()).sum(), 6)))[0]
    red = GalerkinReductor(fom, basis)
    forces = [point_forces(fom, snap, stride=1)]
    w, info = cubature_weights(red, forces, rtol=1e-4)
    assert info["residual"] <= 1e-4 and 0 < info["points"] < 4 * fom.mesh.t.shape[1]
    phi = red.full_basis()
    from fullfe.fem.assembly import element_dofs

    dofs = element_dofs(fom.mesh)
    k = 6  # a training state
    for a in (0.0, 0.37, 1.0):  # f = rest + passive + a active
        exact, cub = 0.0, 0.0
        for (_, _, e, q), f in zip(all_points(fom), forces[0], strict=True):
            fa = f[k, 0] + f[k, 1] + a * f[k, 2]  # (P, 8)
            proj = np.einsum("pj,pjr->pr", fa, phi[dofs[e]])
            exact += proj.sum(axis=0)
            cub += (proj * (w[e, q] / red.wdet[e, q])[:, None]).sum(axis=0)
        err = np.linalg.norm(cub - exact) / np.linalg.norm(exact)
        assert err <= 1e-3, (a, err)  # the fit's tolerance is per (state, block): 1e-4
    gram, rhs, bb = fit_system(fom, phi, forces)
    assert gram.shape == (4 * fom.mesh.t.shape[1],) * 2 and bb > 0
    # the normal equations as defined, from the columns held whole (s, 3, r, points)
    C = np.concatenate([np.einsum("sbpj,pjr->sbrp", f.astype(float), phi[dofs[e]])
                        for (_, _, e, _), f in zip(all_points(fom), forces[0], strict=True)],
                       axis=-1)
    target = C.sum(axis=-1)
    norms = np.linalg.norm(target, axis=-1)
    norms = np.maximum(norms, STATE_FLOOR * norms.max(axis=0))
    used = norms > 0  # a block that is zero along the whole history has no rows
    G = (C[used] / norms[used][:, None, None]).reshape(-1, C.shape[-1])
    t = (target[used] / norms[used][:, None]).ravel()
    ref = G.T @ G
    np.testing.assert_allclose(np.triu(gram), np.triu(ref), atol=1e-6 * np.abs(ref).max())
    np.testing.assert_allclose(rhs, G.T @ t, atol=1e-6 * np.abs(G.T @ t).max())
    assert bb == pytest.approx(t @ t, rel=1e-6)
    # over some columns alone: the sub-block, against the same target (every point's sum)
    cols = np.flatnonzero(rng.random(gram.shape[0]) < 0.3)
    sub, rsub, bsub = fit_system(fom, phi, forces, cols)
    np.testing.assert_allclose(np.triu(sub), np.triu(ref[np.ix_(cols, cols)]),
                               atol=1e-6 * np.abs(ref).max())
    np.testing.assert_allclose(rsub, (G.T @ t)[cols], atol=1e-6 * np.abs(G.T @ t).max())
    assert bsub == pytest.approx(bb, rel=1e-12)
    with pytest.raises(ValueError, match="increasing"):
        fit_system(fom, phi, forces, cols[::-1])
    # a fit that starts from another's points: its picks among them, to the same tolerance
    wider = (w > 0) | (rng.random(w.shape) < 0.2)
    w2, info2 = cubature_weights(red, forces, rtol=1e-4, candidates=wider)
    assert info2["residual"] <= 1e-4 and np.all(wider[w2 > 0])
    w3, info3 = cubature_weights(red, forces, rtol=1e-4, candidates=w > 0, exclude=w > 0)
    assert info3["points"] == 0 and info3["residual"] == pytest.approx(1.0)


def test_the_gram_factor_of_a_rank_deficient_gram():
    """The NNLS's short factor M of a Gram of rank 12 (of 40 columns): MᵀM is the Gram
    (upper triangle given only), Mᵀb the right side, and the part of the target outside the
    columns' span is the unconstrained least-squares residual."""
    rng = np.random.default_rng(4)
    A = rng.standard_normal((30, 12)) @ rng.standard_normal((12, 40))
    t = rng.standard_normal(30)
    gram, c, bb = _normal(A, t)
    M, b, outside = _factor(np.triu(gram), c, bb)
    assert M.shape == (12, 40)
    np.testing.assert_allclose(M.T @ M, gram, atol=1e-10 * np.abs(gram).max())
    np.testing.assert_allclose(M.T @ b, c, atol=1e-9 * np.abs(c).max())
    x = np.linalg.lstsq(A, t, rcond=None)[0]
    assert outside == pytest.approx(float(np.sum((A @ x - t) ** 2)), rel=1e-8)
