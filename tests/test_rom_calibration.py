"""The error model: its posterior against scikit-learn's, and its bounds on its own data."""

import numpy as np
import pytest

from rom.calibration import USED, ErrorModel, _gp, _Posterior
from rom.indicator import FEATURES
from rom.trust import GROUPS

pytestmark = pytest.mark.filterwarnings("ignore:The optimal value found")  # bounds: expected


def _data(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, len(USED)))
    y = np.sin(X[:, 0]) + 0.5 * X[:, 1] ** 2 - X[:, 2] + 0.1 * rng.normal(size=n)
    return X, y


@pytest.mark.parametrize("seed", [0, 1])
def test_posterior_is_scikit_learns_with_the_hyperparameters_fixed(seed):
    """The numpy posterior (what a query evaluates, without importing scikit-learn) against
    scikit-learn's GaussianProcessRegressor fitted with the same hyperparameters fixed."""
    X, y = _data(21, seed)
    fitted = _gp().fit(X, y)  # hyperparameters optimised by scikit-learn
    theta = fitted.kernel_.theta
    reference = _gp()
    reference.kernel, reference.optimizer = fitted.kernel_, None
    reference.fit(X, y)
    Xq = np.random.default_rng(seed + 10).normal(size=(7, len(USED))) * 2.0
    mu_ref, sd_ref = reference.predict(Xq, return_std=True)
    mu, sd = _Posterior(theta, X, y).predict(Xq)
    np.testing.assert_allclose(mu, mu_ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sd, sd_ref, rtol=1e-9, atol=1e-12)
    assert np.all(sd > 0)


def test_no_calibration_error_exceeds_its_bound():
    """``z`` is the largest leave-one-out standardised residual: on the calibration histories
    themselves every true error is under its upper bound, and the estimate under the bound."""
    rng = np.random.default_rng(3)
    n = 18
    X = rng.normal(size=(n, len(FEATURES)))
    errors = 10.0 ** (-3 + 0.5 * X[:, :len(GROUPS)] + 0.2 * rng.normal(size=(n, len(GROUPS))))
    model = ErrorModel.fit(X, errors)
    assert np.all(model.z >= 1.645)
    for x, e in zip(X, errors, strict=True):
        est, up = model.predict(x)
        for g, name in enumerate(GROUPS):
            assert est[name] <= up[name]
            assert e[g] <= up[name] * (1 + 1e-9)
    # and it reads back from its arrays to the same predictions
    again = ErrorModel.from_arrays(model.arrays())
    assert again.predict(X[0]) == model.predict(X[0])
