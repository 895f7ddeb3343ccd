"""The step's initial guess (rom/reduced/predictor.py) and the secant update of the kept
inverse (rom/reduced/newton.py): each extrapolation is exact on what it interpolates, the
activation's fits are refused where they are singular, the adaptive choice follows the record,
and Broyden's update meets the secant equation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rom.reduced import predictor as pr
from rom.reduced.newton import UPDATES, Factors

jax.config.update("jax_enable_x64", True)
R = 3  # reduced coordinates of the test histories


def history(t, a, q, L=None):
    """The :class:`~rom.reduced.predictor.Past` of points ``(t, a, q)`` (oldest first) and
    the latest point."""
    n = len(t)
    L = np.zeros(n) if L is None else np.asarray(L)
    back = slice(n - 2, None, -1) if n > 1 else slice(0, 0)
    pad = pr.DEPTH - (n - 1)
    past = pr.Past(jnp.asarray(np.concatenate([q[back], np.zeros((pad, R))])),
                   jnp.asarray(np.concatenate([a[back], np.zeros(pad)])),
                   jnp.asarray(np.concatenate([t[back], np.zeros(pad)])),
                   jnp.asarray(np.concatenate([L[back], np.zeros(pad)])),
                   jnp.array(n), jnp.full(len(pr.CANDIDATES), jnp.inf))
    return past, (q[-1], a[-1], t[-1], L[-1])


def guesses(t, a, q, t1, a1):
    past, (q0, a0, t0, _) = history(t, a, q)
    W, valid = pr.weights(past, a0, t0, a1, t1)
    return np.asarray(pr.extrapolate(W, jnp.asarray(q0), past.q)), np.asarray(valid)


T = np.array([0.0, 0.1, 0.15, 0.27, 0.33])  # uneven steps (a cut-back among them)
C = np.random.default_rng(0).normal(size=(5, R))


@pytest.mark.parametrize("degree", [1, 2, 3, 4])
def test_the_polynomials_in_time_are_exact_on_their_degree(degree):
    q = sum(np.outer(T ** k, C[k]) for k in range(degree + 1))
    t1 = 0.41
    P, valid = guesses(T, np.zeros_like(T), q, t1, 0.0)
    i = pr.CANDIDATES.index(f"t{degree}")
    assert valid[i]
    exact = sum(t1 ** k * C[k] for k in range(degree + 1))
    np.testing.assert_allclose(P[i], exact, rtol=1e-10)
    if degree > 1:  # one degree less is not
        assert np.abs(P[pr.CANDIDATES.index(f"t{degree - 1}")] - exact).max() > 1e-4


def test_the_activation_fits_are_exact_on_their_basis():
    a = 0.5 * (1 - np.exp(-T / 0.2)) + 0.3 * T ** 2  # neither linear in t nor constant
    t1, a1 = 0.41, 0.5 * (1 - np.exp(-0.41 / 0.2)) + 0.3 * 0.41 ** 2
    f = lambda a_, t_: (np.outer(a_, C[0]) + np.outer(t_, C[1])  # noqa: E731
                        + np.outer(a_ ** 2, C[2]) + np.outer(t_ ** 2, C[3]))
    P, valid = guesses(T, a, f(a, T), t1, a1)
    i = pr.CANDIDATES.index("a4")
    assert valid[i]
    np.testing.assert_allclose(P[i], f(np.array([a1]), np.array([t1]))[0], rtol=1e-9)


@pytest.mark.parametrize("a", [0.3 * T, np.full_like(T, 0.4)], ids=["ramp", "hold"])
def test_the_activation_fits_are_refused_where_singular(a):
    _, valid = guesses(T, a, np.outer(T, C[0]), 0.41, float(a[-1] + (a[-1] - a[-2])))
    for name in ("act2", "a3", "a4"):
        assert not valid[pr.CANDIDATES.index(name)], name
    assert valid[pr.CANDIDATES.index("t4")]


def test_candidates_need_their_points():
    for n in range(1, 6):
        _, valid = guesses(T[:n], 0.2 * np.sin(7 * T[:n]), np.outer(T[:n], C[0]), 0.41, 0.1)
        np.testing.assert_array_equal(valid, np.asarray(pr.POINTS) <= n)


def test_the_choice():
    valid = jnp.array([True, True, False, True, False, False, False, True])
    none = jnp.full(len(pr.CANDIDATES), jnp.inf)
    rec = none.at[0].set(3.0).at[1].set(2.0).at[2].set(0.5).at[3].set(1.0)
    assert int(pr.choose(valid, rec, "adaptive")) == 3  # the best valid record (act2 invalid)
    assert int(pr.choose(valid, none, "adaptive")) == 1  # no record: as 'activation', t2
    assert int(pr.choose(valid, rec, "activation")) == 1
    assert int(pr.choose(valid.at[2].set(True), rec, "activation")) == 2
    assert int(pr.choose(valid.at[1].set(False), rec, "time")) == 0
    assert int(pr.choose(jnp.zeros(len(pr.CANDIDATES), bool), rec, "adaptive")) == -1
    P = jnp.arange(2.0 * len(pr.CANDIDATES)).reshape(-1, 2)
    np.testing.assert_array_equal(pr.pick(P, jnp.array(-1), jnp.array([9.0, 9.0])), [9, 9])
    err = pr.record(P, valid, P[3])
    assert float(err[3]) == 0 and not np.isfinite(float(err[2]))


def test_at_an_edge_of_the_activation_the_step_starts_from_the_time_extrapolation_of_it():
    """The end of a release: the activation falls linearly to zero, then holds there. The
    record's candidate (the linear extrapolation in time, which followed the release) would
    carry the release's motion on; the activation's own extrapolation shows the edge, and the
    step starts from the latest point, the extrapolation in time that misses it least."""
    t = np.arange(5) * 0.01
    a = np.array([0.3, 0.2, 0.1, 0.0, 0.0])  # the release ends at the latest point
    past, (q0, a0, t0, _) = history(t[:-1], a[:-1], np.outer(a[:-1], C[0]))
    W, valid = pr.weights(past, a0, t0, a[-1], t[-1])
    miss = jnp.abs(pr.extrapolate(W, a0, past.a) - a[-1])
    t1, t0_ = pr.CANDIDATES.index("t1"), pr.CANDIDATES.index("t0")
    record = jnp.full(len(pr.CANDIDATES), jnp.inf).at[t1].set(0.0).at[t0_].set(1.0)
    assert float(miss[t1]) == pytest.approx(0.1) and float(miss[t0_]) == 0.0
    assert int(pr.choose(valid, record, "adaptive")) == t1  # without the activation's misses
    assert int(pr.choose(valid, record, "adaptive", miss, a[-1] - a0)) == t0_
    # through the release itself (no edge: t1 extrapolates the activation exactly) the
    # record's choice stands
    past, (q0, a0, t0, _) = history(t[:3], a[:3], np.outer(a[:3], C[0]))
    W, valid = pr.weights(past, a0, t0, a[3], t[3])
    miss = jnp.abs(pr.extrapolate(W, a0, past.a) - a[3])
    assert int(pr.choose(valid, record, "adaptive", miss, a[3] - a0)) == t1
    # a candidate of the record that misses the activation (t0 on a ramp) gives way too, to
    # the time extrapolation that misses it least, the higher degree on a tie (t2 and t1 are
    # both exact on this linear ramp)
    record = record.at[t0_].set(-1.0)
    assert int(pr.choose(valid, record, "adaptive")) == t0_
    assert int(pr.choose(valid, record, "adaptive", miss, a[3] - a0)) == \
        pr.CANDIDATES.index("t2")


def test_the_grip_is_extrapolated_with_the_same_weights():
    q = np.outer(T, C[0]) + np.outer(T ** 2, C[1])
    L = 0.1 * T + 0.2 * T ** 2
    past, (q0, a0, t0, L0) = history(T, np.zeros_like(T), q, L)
    W, _ = pr.weights(past, a0, t0, 0.0, 0.41)
    i = pr.CANDIDATES.index("t2")
    assert float(pr.extrapolate(W, L0, past.L)[i]) == pytest.approx(0.1 * 0.41 + 0.2 * 0.41 ** 2,
                                                                      rel=1e-12)


def test_broyden_meets_the_secant_equation():
    """The kept factors' update (rom/reduced/newton.py, ``Factors.learned``): the new inverse
    maps the residual's change over the step to the step, changes nothing on the vectors
    orthogonal to it in the sense of the update, and stops at its capacity."""
    rng = np.random.default_rng(1)
    K = jnp.asarray(rng.normal(size=(6, 6)) + 6 * np.eye(6))
    f = Factors.of(K)
    np.testing.assert_allclose(f.solve(K @ jnp.ones(6)), np.ones(6), rtol=1e-12)
    R0, R1, s = (jnp.asarray(rng.normal(size=6)) for _ in range(3))
    g, v = f.learned(s, f.solve(R1), -f.solve(R0))
    assert int(g.m) == 1
    np.testing.assert_allclose(g.solve(R1 - R0), s, rtol=1e-10)  # H' y = s
    np.testing.assert_allclose(v, g.solve(R1), rtol=1e-12)  # the new correction's H'R
    z = jnp.linalg.solve(K.T, s)  # H^T s
    u = jnp.asarray(rng.normal(size=6))
    u = u - (u @ z) / (z @ z) * z  # s^T H u = 0: unchanged there (least change)
    np.testing.assert_allclose(g.solve(u), f.solve(u), rtol=1e-10, atol=1e-12)
    same, _ = f.learned(s, f.solve(R0), -f.solve(R0))  # no change of the residual: s^T H y = 0
    assert int(same.m) == 0
    for _ in range(UPDATES + 2):
        g, _ = g.learned(*(jnp.asarray(rng.normal(size=6)) for _ in range(3)))
    assert int(g.m) == UPDATES
