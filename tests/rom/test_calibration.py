"""The error model: its leave-one-out residuals, its conformal bounds on data drawn like the
calibration's, its calibrated range; and the training envelope's measures."""

import numpy as np
import pytest

from fullfe.muscle.profiles import get_profile
from rom.estimate.calibration import (
    ALPHA,
    FILL,
    MIN_HISTORIES,
    REGRESSIONS,
    ErrorModel,
    conformal_quantile,
    loo_residuals,
    space_filling,
)
from rom.estimate.envelope import beyond, envelope, turns
from rom.estimate.indicator import FEATURES, ISOMETRIC_FEATURES, SPEED_FLOOR, length_features
from rom.estimate.trust import GROUPS


def _draw(n: int, rng, noise: float = 0.3):
    """Features and errors of ``n`` histories: log10 error linear in the used features plus
    heavy-tailed (Student t, 3 dof) noise, so the bound cannot lean on normality."""
    X = rng.normal(size=(n, len(FEATURES)))
    cols = X[:, [FEATURES.index(f) for f in REGRESSIONS[0]]]
    truth = np.array([[0.5, -0.2, 0.1], [0.3, 0.4, 0.0], [-0.1, 0.2, 0.6]])
    logs = -3.0 + cols @ truth.T + noise * rng.standard_t(3, size=(n, len(GROUPS)))
    return X, 10.0 ** logs


def test_loo_residuals_are_those_of_refitting_without_each_point():
    rng = np.random.default_rng(0)
    A = np.column_stack([np.ones(12), rng.normal(size=(12, 3))])
    y = rng.normal(size=12)
    brute = []
    for i in range(12):
        keep = np.arange(12) != i
        c = np.linalg.lstsq(A[keep], y[keep], rcond=None)[0]
        brute.append(y[i] - A[i] @ c)
    np.testing.assert_allclose(loo_residuals(A, y), brute, rtol=1e-10, atol=1e-12)


def test_conformal_quantile_is_the_rank_and_never_negative():
    r = np.arange(1.0, 40.0)  # 39 residuals: rank ceil(0.95 * 40) = 38
    assert conformal_quantile(r) == 38.0
    assert conformal_quantile(np.arange(1.0, 11.0)) == 10.0  # rank 11 > n: the largest
    assert conformal_quantile(-np.ones(30)) == 0.0


def test_bounds_cover_new_draws_at_the_promised_rate():
    """Calibrated on 21 histories, the bounds cover 2,000 new histories drawn alike at about
    the promised 95 % in every group (the jackknife's guarantee is 1 - 2 alpha at worst), and
    every calibration history's own error."""
    rng = np.random.default_rng(7)
    covered = []
    for _ in range(20):  # 20 calibrations: the coverage's spread between them is wide
        X, E = _draw(21, rng)
        model = ErrorModel.fit(X, E)
        Xn, En = _draw(100, rng)
        up = np.array([[model.predict(x)[1][g] for g in GROUPS] for x in Xn])
        covered.append(np.mean(up >= En, axis=0))
        for x, e in zip(X, E, strict=True):
            est, upper = model.predict(x)
            assert all(est[g] <= upper[g] for g in GROUPS)
            assert all(e[i] <= upper[g] * (1 + 1e-9) for i, g in enumerate(GROUPS))
    coverage = np.mean(covered, axis=0)
    assert np.all(coverage >= 1 - 2 * ALPHA), coverage
    assert np.all(coverage >= 0.93), coverage


def test_a_normal_quantile_of_the_residual_spread_was_overconfident_on_the_same_draws():
    """The control: the indicator regression's bound from its residual spread times a normal
    quantile (what a Gaussian posterior with a small variance gives) covers the heavy-tailed
    draws less than the conformal one."""
    rng = np.random.default_rng(7)
    X, E = _draw(21, rng)
    model = ErrorModel.fit(X, E)
    Xn, En = _draw(2000, rng)
    cols = [FEATURES.index(f) for f in REGRESSIONS[0]]
    A = np.column_stack([np.ones(len(X)), X[:, cols]])
    sd = np.std(np.log10(E) - A @ model.coef[0].T, axis=0, ddof=A.shape[1])
    mu = np.column_stack([np.ones(len(Xn)), Xn[:, cols]]) @ model.coef[0].T
    naive = np.mean(10 ** (mu + 1.645 * sd) >= En, axis=0)
    conformal = np.mean(10 ** (mu + model.delta[0]) >= En, axis=0)
    assert np.all(conformal > naive)


def test_the_bound_is_the_larger_of_the_two_regressions():
    """An error that grows with the history's rate, not with the indicator: the history
    regression's bound covers it where the indicator's alone does not."""
    rng = np.random.default_rng(11)
    X = rng.normal(size=(40, len(FEATURES)))
    rate = X[:, FEATURES.index("log_rate")]
    logs = -3.0 + 0.8 * np.where(rate > 0, rate, 0.0)[:, None] + 0.05 * rng.normal(size=(40, 3))
    model = ErrorModel.fit(X[:25], 10.0 ** logs[:25])
    for x in X[25:]:
        mu = np.array([c @ np.r_[1.0, x[[FEATURES.index(f) for f in fs]]]
                       for c, fs in zip(model.coef, REGRESSIONS, strict=True)])
        up = model.predict(x)[1]
        assert all(np.log10(up[g]) == pytest.approx(np.max(mu[:, i] + model.delta[:, i]))
                   for i, g in enumerate(GROUPS))


def test_calibrated_range_and_arrays():
    rng = np.random.default_rng(1)
    X, E = _draw(MIN_HISTORIES, rng)
    model = ErrorModel.fit(X, E)
    inside = X.max(axis=0) - 0.1
    assert model.beyond(np.minimum(inside, X[0])) == []
    x = X[0].copy()
    x[FEATURES.index("cutbacks")] = X[:, FEATURES.index("cutbacks")].max() + 1
    x[FEATURES.index("max_evaluations")] = X[:, FEATURES.index("max_evaluations")].max() + 5
    why = model.beyond(x)
    assert len(why) == 2 and any("cut-backs" in w for w in why)
    again = ErrorModel.from_arrays(model.arrays(), model.names())
    assert again.predict(X[0]) == model.predict(X[0])
    assert ErrorModel.from_arrays({"cal_X": X, "cal_theta": np.ones((3, 3))}) is None
    bad = dict(model.arrays(), cal_delta=np.ones((2, 2)))
    with pytest.raises(ValueError, match="inconsistent shapes"):
        ErrorModel.from_arrays(bad)
    with pytest.raises(ValueError, match=f"at least {MIN_HISTORIES}"):
        ErrorModel.fit(X[:-1], E[:-1])


def test_a_model_with_its_own_regressions_keeps_them_and_an_older_file_still_loads():
    """The model of length histories regresses on the grip's features: its regressions are
    saved with it and used again on load; an error model saved before the length features
    (ten columns, no regressions recorded) loads as the isometric one it is, and bounds a
    solve of today's features exactly as it did."""
    rng = np.random.default_rng(3)
    X, E = _draw(12, rng)
    regs = (REGRESSIONS[0], ("log_rate", "log_speed", "excursion"))
    model = ErrorModel.fit(X, E, regs)
    A = np.column_stack([np.ones(12), X[:, [FEATURES.index(f) for f in regs[1]]]])
    np.testing.assert_allclose(model.coef[1], np.linalg.lstsq(A, np.log10(E), rcond=None)[0].T)
    again = ErrorModel.from_arrays(model.arrays(), model.names())
    assert again.regressions == regs and again.predict(X[0]) == model.predict(X[0])
    assert all(np.issubdtype(a.dtype, np.number) for a in model.arrays().values())
    iso = ErrorModel.fit(X, E)
    iso_free = iso.beyond  # the isometric regressions use no length feature: no such check
    old = dict(iso.arrays(), cal_X=X[:, :len(ISOMETRIC_FEATURES)])
    loaded = ErrorModel.from_arrays(old)
    assert loaded.features == ISOMETRIC_FEATURES and loaded.regressions == REGRESSIONS
    assert loaded.predict(X[1]) == iso.predict(X[1]) and loaded.beyond(X[1]) == iso.beyond(X[1])
    # the length features it regresses on must lie in the calibrated range, both sides
    x = X[0].copy()
    x[FEATURES.index("log_speed")] = X[:, FEATURES.index("log_speed")].min() - 0.5
    assert any("grip's largest speed" in w for w in model.beyond(x))
    assert not any("grip" in w for w in iso_free(x))
    with pytest.raises(ValueError, match="in FEATURES order"):
        ErrorModel.fit(X[:, :10], E)
    with pytest.raises(ValueError, match="tuples of as many features"):
        ErrorModel.fit(X, E, (REGRESSIONS[0], ("log_rate", "nonsense", "falling")))
    with pytest.raises(ValueError, match="does not record"):
        ErrorModel.from_arrays(old, {"regressions": regs})


def test_length_features_of_the_grip():
    t = np.linspace(0.0, 1.0, 101)
    from fullfe.muscle.lengths import get_length

    iso = length_features(None, t)
    assert iso == {"log_speed": np.log10(SPEED_FLOOR), "excursion": 0.0, "dL_turns": 0.0}
    ramp = length_features(get_length("ramp:v=-0.5,onset=0.5")(t), t)
    assert ramp["log_speed"] == pytest.approx(np.log10(0.5))
    assert ramp["excursion"] == pytest.approx(0.25) and ramp["dL_turns"] == 0
    assert length_features(get_length("sine:amp=0.05,f=2")(t), t)["dL_turns"] == 4


def test_turns_count_reversals_of_the_named_families():
    t = np.linspace(0.0, 1.0, 101)
    assert turns(get_profile("L_A1.0")(t)) == 0
    assert turns(get_profile("risefall:A0=0.6,peak=0.5")(t)) == 1
    assert turns(get_profile("pulses:A0=0.5,n=3")(t)) == 5
    assert turns(get_profile("sine:A0=0.5,f=5")(t)) == 9
    # wiggles under the hysteresis do not count: a ramp with round-off-sized noise
    wiggly = np.linspace(0, 1, 101) + 1e-4 * np.random.default_rng(0).normal(size=101)
    assert turns(wiggly) == 0


def test_the_envelope_names_what_a_history_exceeds():
    t = np.linspace(0.0, 1.0, 101)
    env = envelope([(get_profile(s)(t), t) for s in ("L_A0.5", "pulses:A0=0.6,n=2")])
    assert env["turns"] == 3 and env["A0"] == pytest.approx(0.6)
    assert beyond(get_profile("pulses:A0=0.6,n=2")(t), t, env) == []
    why = beyond(get_profile("sine:A0=0.3,f=4")(t), t, env)
    assert len(why) == 1 and "reversals" in why[0]
    assert any("peak" in w for w in beyond(get_profile("L_A1.0")(t), t, env))
    # an envelope without the frequency measure (an older model) bounds nothing there
    old = {"A0": 1.0, "rate": 100.0}
    assert any("retrain" in w for w in beyond(get_profile("L_A0.5")(t), t, old))


def test_space_filling_picks_spread_the_calibration_and_are_stable():
    """The maximin picks: from a cluster and three outliers the outliers come first, a pick
    is never repeated, and a round-off change of the features does not change the picks
    (which ranking near-tied scores did)."""
    rng = np.random.default_rng(4)
    existing = rng.normal(0.0, 0.1, size=(5, len(FEATURES)))
    pool = rng.normal(0.0, 0.1, size=(20, len(FEATURES)))
    cols = [FEATURES.index(f) for f in FILL]
    for i, shift in ((3, 5.0), (11, -5.0), (17, 8.0)):
        pool[i, cols[i % len(cols)]] += shift
    picks = space_filling(existing, pool, 6)
    assert set(picks[:3]) == {3, 11, 17} and len(set(picks)) == 6
    assert space_filling(existing, pool * (1 + 1e-12), 6) == picks
    assert space_filling(np.empty((0, len(FEATURES))), pool, 30) == \
        space_filling(np.empty((0, len(FEATURES))), pool, 30)[:20]


def test_validation_coverage_counts_no_bound_as_covering():
    """Outside the envelope an answer has no bound (infinite): it covers any error, and the
    summary says how many there were; a history without an error (no activation) is left
    out."""
    from rom.training.validate import COLUMNS, bounds

    def row(true, upper):
        r = [0.0] * len(COLUMNS)
        for g in GROUPS:
            r[COLUMNS.index(f"true_{g}")], r[COLUMNS.index(f"upper_{g}")] = true, upper
        return r

    b = bounds([row(1e-3, 2e-3), row(1e-3, 5e-4), row(1e-3, np.inf), row(0.0, 1e-3)])
    assert b["force"] == {"histories": 3, "outside": 1, "coverage": pytest.approx(2 / 3),
                          "median_effectivity": 2.0, "max_finite_effectivity": 2.0}


def test_the_greedy_stops_only_where_its_error_model_is_not_extrapolating():
    """A screened answer whose indicators lie below every calibration pair's is scored by
    extrapolation: the greedy does not stop on it (the model of length histories' first
    pairs were 20-130 % off, its third model's candidates all far below them). And an error
    model of some pairs alone is that of those pairs."""
    from types import SimpleNamespace

    from rom.training.greedy import GreedyState, below_calibration, error_model

    rng = np.random.default_rng(5)
    X, E = _draw(14, rng)
    model = ErrorModel.fit(X, E)
    ih, ib = FEATURES.index("log_hyper"), FEATURES.index("log_basis")

    def screened(hyper, basis):
        x = X[0].copy()
        x[ih], x[ib] = hyper, basis
        found = dict(zip(FEATURES, x, strict=True))
        return SimpleNamespace(estimate=SimpleNamespace(indicators=found))

    assert below_calibration(screened(X[:, ih].min(), X[:, ib].min()), model) == []
    why = below_calibration(screened(X[:, ih].min() - 1.0, X[:, ib].max()), model)
    assert len(why) == 1 and why[0].startswith("log_hyper")
    assert len(below_calibration(screened(-20.0, -20.0), model)) == 2
    state = GreedyState([], X=list(X), E=list(E), names=[f"h{i}" for i in range(14)])
    some = {f"h{i}" for i in range(3, 14)}
    alone = error_model(state, only=some)
    np.testing.assert_array_equal(alone.X, X[3:])
    assert alone.predict(X[0]) == ErrorModel.fit(X[3:], E[3:]).predict(X[0])
    assert error_model(state, only={"h1", "h2"}) is None  # too few pairs
