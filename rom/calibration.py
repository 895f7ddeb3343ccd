r"""From the indicator to error estimates: a Gaussian-process error model (as ROMES, Drohmann
& Carlberg 2015), calibrated on histories the model was not trained on.

For each quantity group (``force``, ``strain``, ``p``: :data:`rom.trust.GROUPS`) a Gaussian
process regresses :math:`y = \log_{10}` (true error) on a few indicator features
(:data:`USED`, standardised). A query's estimate is :math:`10^{\mu}`; its upper bound
:math:`10^{\mu + z\sigma}` with :math:`z` the larger of 1.645 (a one-sided 95 % normal
quantile) and the largest leave-one-out standardised residual of the calibration data, so
that on the calibration histories themselves no error exceeds its bound.

Everything the model needs is plain arrays (features, targets, kernel hyperparameters, the
scaling, z), saved with the reduced model (never pickles) and refitted at load with the
hyperparameters fixed, which is deterministic. scikit-learn fits the hyperparameters
(training only); with them fixed, the posterior is a few lines of linear algebra
(:class:`_Posterior`, checked against scikit-learn's), so that a query does not import
scikit-learn (a second of a new process's start).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular

from .indicator import FEATURES
from .trust import GROUPS

USED = ("log_hyper", "log_basis", "log_rate", "falling", "outside", "cutbacks")
"""The features the error model regresses on (few: the calibration sets are small)."""
Z_MIN = 1.645
FLOOR = 1e-8  # errors below this are round-off: the regression's floor


def _columns(X: np.ndarray) -> np.ndarray:
    idx = [FEATURES.index(f) for f in USED]
    return np.asarray(X, dtype=float)[:, idx]


def _gp():
    """The Gaussian process whose hyperparameters the calibration fits (scikit-learn)."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    kernel = (ConstantKernel(1.0, (1e-2, 1e2)) * RBF(np.ones(len(USED)), (1e-1, 1e3))
              + WhiteKernel(1e-2, (1e-6, 1.0)))
    return GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=0,
                                    random_state=0)


class _Posterior:
    """The posterior of :func:`_gp`'s process with its hyperparameters ``theta`` fixed (log
    of: the constant, the length scales, the white noise), fitted to ``(X, y)`` with ``y``
    normalised, as :class:`sklearn.gaussian_process.GaussianProcessRegressor` with
    ``normalize_y=True`` and its default jitter ``alpha = 1e-10``."""

    def __init__(self, theta, X: np.ndarray, y: np.ndarray):
        theta = np.exp(np.asarray(theta, dtype=float))
        self.c, self.length, self.noise = theta[0], theta[1:-1], theta[-1]
        self.X = np.asarray(X, dtype=float)
        self.mean, self.std = float(np.mean(y)), float(np.std(y))
        if self.std == 0.0:
            self.std = 1.0
        K = self._k(self.X) + (self.noise + 1e-10) * np.eye(len(self.X))
        self.L = cho_factor(K, lower=True)
        self.alpha = cho_solve(self.L, (np.asarray(y, dtype=float) - self.mean) / self.std)

    def _k(self, A: np.ndarray, B: np.ndarray | None = None) -> np.ndarray:
        B = A if B is None else B
        d = (A[:, None, :] - B[None, :, :]) / self.length
        return self.c * np.exp(-0.5 * np.sum(d * d, axis=-1))

    def predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and standard deviation (white noise included) at ``X``."""
        Ks = self._k(np.asarray(X, dtype=float), self.X)
        mu = Ks @ self.alpha
        V = solve_triangular(self.L[0], Ks.T, lower=True)
        var = np.maximum(self.c + self.noise - np.sum(V * V, axis=0), 0.0)
        return self.std * mu + self.mean, self.std * np.sqrt(var)


@dataclass
class ErrorModel:
    """The calibrated error model: per group a Gaussian process and its ``z``."""

    X: np.ndarray  # (n, len(FEATURES)) calibration features
    Y: np.ndarray  # (n, len(GROUPS)) log10 true errors
    mean: np.ndarray
    scale: np.ndarray
    theta: np.ndarray  # (len(GROUPS), n_hyper) fitted kernel hyperparameters
    z: np.ndarray  # (len(GROUPS),)

    def __post_init__(self):
        Xs = (_columns(self.X) - self.mean) / self.scale
        self._gps = [_Posterior(th, Xs, self.Y[:, g]) for g, th in enumerate(self.theta)]

    @classmethod
    def fit(cls, X: np.ndarray, errors: np.ndarray) -> ErrorModel:
        """Calibrate on features ``X`` (n, len(FEATURES)) and true errors (n, len(GROUPS))."""
        X, errors = np.asarray(X, dtype=float), np.asarray(errors, dtype=float)
        if X.shape[0] < 4:
            raise ValueError(f"the error model needs at least 4 calibration histories, got "
                             f"{X.shape[0]}")
        Y = np.log10(np.maximum(errors, FLOOR))
        cols = _columns(X)
        mean, scale = cols.mean(axis=0), cols.std(axis=0)
        scale = np.where(scale > 0, scale, 1.0)
        Xs = (cols - mean) / scale
        from sklearn.exceptions import ConvergenceWarning

        theta, z = [], []
        for g in range(Y.shape[1]):
            with warnings.catch_warnings():  # hyperparameters at their bounds: expected
                warnings.simplefilter("ignore", ConvergenceWarning)
                gp = _gp().fit(Xs, Y[:, g])
            theta.append(gp.kernel_.theta)
            z.append(max(Z_MIN, _loo_z(Xs, Y[:, g], gp.kernel_.theta)))
        return cls(X, Y, mean, scale, np.array(theta), np.array(z))

    def predict(self, x: np.ndarray) -> tuple[dict[str, float], dict[str, float]]:
        """``(estimated, upper)`` errors per group of one solve's features ``x``."""
        xs = (_columns(np.asarray(x, dtype=float)[None]) - self.mean) / self.scale
        est, up = {}, {}
        for g, name in enumerate(GROUPS):
            mu, sd = self._gps[g].predict(xs)
            est[name] = float(10.0 ** mu[0])
            up[name] = float(10.0 ** (mu[0] + self.z[g] * sd[0]))
        return est, up

    def arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays to save (:meth:`from_arrays` reads them back)."""
        return {"cal_X": self.X, "cal_Y": self.Y, "cal_mean": self.mean,
                "cal_scale": self.scale, "cal_theta": self.theta, "cal_z": self.z}

    @classmethod
    def from_arrays(cls, a) -> ErrorModel | None:
        if "cal_X" not in a:
            return None
        return cls(*(np.asarray(a[k]) for k in ("cal_X", "cal_Y", "cal_mean", "cal_scale",
                                                 "cal_theta", "cal_z")))


def _loo_z(Xs: np.ndarray, y: np.ndarray, theta: np.ndarray) -> float:
    """The largest leave-one-out standardised residual (y - mu) / sigma (hyperparameters
    fixed): how many sigmas the bound needs so that no calibration point is missed."""
    worst = -np.inf
    for i in range(y.size):
        keep = np.arange(y.size) != i
        mu, sd = _Posterior(theta, Xs[keep], y[keep]).predict(Xs[i:i + 1])
        worst = max(worst, float((y[i] - mu[0]) / max(sd[0], 1e-12)))
    return worst
