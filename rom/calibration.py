r"""From the indicator to error estimates and upper bounds, calibrated on histories the model
was not trained on.

For each quantity group (``force``, ``strain``, ``p``: :data:`rom.trust.GROUPS`) a linear
regression of :math:`y = \log_{10}` (true error) on a few indicator features (:data:`USED`)
gives the estimate :math:`10^{\hat y}`. The upper bound is a jackknife (leave-one-out)
conformal bound (Barber, Candès, Ramdas & Tibshirani 2021): :math:`10^{\hat y + \delta}` with
:math:`\delta` the :math:`\lceil(1-\alpha)(n+1)\rceil`-th smallest of the ``n`` calibration
histories' leave-one-out residuals :math:`y_i - \hat y_{(-i)}` (the largest where that index
exceeds ``n``), :math:`\alpha` = :data:`ALPHA`. For a history drawn like the calibration ones
it covers the true error with probability about :math:`1-\alpha`; and on the calibration
histories themselves no error exceeds it.

Why this and not a Gaussian process: with some twenty calibration histories and several
features, a process fits its length scales to the few points it has, and its posterior
variance is small exactly where it has seen data, so its bound was overconfident on new
histories (measured on the validation set: the strain bound covered 72 % of them). Three
features and an intercept are what twenty points can determine, and the residual quantile
makes no assumption on their distribution.

An answer whose indicators lie beyond what the calibration saw (:data:`RANGE`: the
indicator's size, the Newton evaluations per step, the cut-backs) is extrapolation of the
regression: :meth:`ErrorModel.beyond` gives the reasons, and it is not trusted.

Everything the model needs is plain arrays (the calibration features and errors, the
coefficients, the quantiles), saved with the reduced model (never pickles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .indicator import FEATURES
from .trust import GROUPS

USED = ("log_hyper", "log_basis", "log_rate")
"""The features the regression uses: the indicator's hyper-reduction and basis parts and the
activation's largest rate (viscosity and f_V: the faster, the larger the error)."""
RANGE = {"log_hyper": "hyper-reduction indicator (log10)",
         "log_basis": "basis indicator (log10)",
         "max_evaluations": "Newton evaluations in a step", "cutbacks": "step cut-backs"}
"""The solve's indicators that must lie within the calibration histories' range."""
ALPHA = 0.05
"""The bound's miss rate (coverage 1 - ALPHA)."""
MIN_HISTORIES = len(USED) + 3
"""The fewest calibration histories a fit accepts (parameters + 2 degrees of freedom)."""
FLOOR = 1e-8  # errors below this are round-off: the regression's floor


def _design(X: np.ndarray) -> np.ndarray:
    X = np.atleast_2d(np.asarray(X, dtype=float))
    return np.column_stack([np.ones(len(X)), X[:, [FEATURES.index(f) for f in USED]]])


FILL = ("log_hyper", "log_basis", "log_rate", "max_evaluations")
"""The features whose space the calibration histories are picked to fill."""


def space_filling(existing: np.ndarray, pool: np.ndarray, k: int) -> list[int]:
    """Indices of ``k`` rows of ``pool`` (features, (n, len(FEATURES))) picked one by one as
    the farthest (Euclidean, in :data:`FILL`, each standardised by the spread of both sets)
    from ``existing`` and the picks so far: a maximin design over what the candidates
    offer. Deterministic; a tie (equal distances) goes to the first."""
    cols = [FEATURES.index(f) for f in FILL]
    pool = np.asarray(pool, dtype=float)[:, cols]
    existing = np.asarray(existing, dtype=float).reshape(-1, len(FEATURES))[:, cols]
    both = np.vstack([existing, pool])
    scale = np.where(both.std(axis=0) > 0, both.std(axis=0), 1.0)
    P, E = pool / scale, existing / scale
    near = (np.min(np.linalg.norm(P[:, None] - E[None], axis=-1), axis=1) if len(E)
            else np.full(len(P), np.inf))
    picks: list[int] = []
    for _ in range(min(k, len(P))):
        i = int(np.argmax(np.where(np.isin(np.arange(len(P)), picks), -np.inf, near)))
        picks.append(i)
        near = np.minimum(near, np.linalg.norm(P - P[i], axis=1))
    return picks


def loo_residuals(A: np.ndarray, y: np.ndarray) -> np.ndarray:
    r"""The leave-one-out residuals :math:`y_i - \hat y_{(-i)}` of the least-squares fit of
    ``y`` on the columns of ``A``, in closed form: :math:`r_i / (1 - h_{ii})`, ``h`` the hat
    matrix's diagonal."""
    Q, _ = np.linalg.qr(A)
    h = np.sum(Q * Q, axis=1)
    r = y - Q @ (Q.T @ y)
    return r / np.maximum(1.0 - h, 1e-12)


def conformal_quantile(residuals: np.ndarray, alpha: float = ALPHA) -> float:
    """The ⌈(1 - alpha)(n + 1)⌉-th smallest of ``residuals`` (the largest where that index
    exceeds n), and at least 0: the bound is never below the estimate."""
    r = np.sort(np.asarray(residuals, dtype=float))
    k = min(math.ceil((1.0 - alpha) * (r.size + 1)), r.size)
    return max(float(r[k - 1]), 0.0)


@dataclass
class ErrorModel:
    """The calibrated error model: per group the regression's coefficients and ``delta``."""

    X: np.ndarray  # (n, len(FEATURES)) calibration features
    Y: np.ndarray  # (n, len(GROUPS)) log10 true errors
    coef: np.ndarray  # (len(GROUPS), 1 + len(USED))
    delta: np.ndarray  # (len(GROUPS),) the conformal quantile of the LOO residuals (log10)

    @classmethod
    def fit(cls, X: np.ndarray, errors: np.ndarray) -> ErrorModel:
        """Calibrate on features ``X`` (n, len(FEATURES)) and true errors (n, len(GROUPS))."""
        X, errors = np.asarray(X, dtype=float), np.asarray(errors, dtype=float)
        if X.shape[0] < MIN_HISTORIES:
            raise ValueError(f"the error model needs at least {MIN_HISTORIES} calibration "
                             f"histories, got {X.shape[0]}")
        Y = np.log10(np.maximum(errors, FLOOR))
        A = _design(X)
        coef = np.linalg.lstsq(A, Y, rcond=None)[0].T
        delta = np.array([conformal_quantile(loo_residuals(A, Y[:, g]))
                          for g in range(Y.shape[1])])
        return cls(X, Y, coef, delta)

    def predict(self, x: np.ndarray) -> tuple[dict[str, float], dict[str, float]]:
        """``(estimated, upper)`` errors per group of one solve's features ``x``."""
        mu = self.coef @ _design(x)[0]
        return ({g: float(10.0 ** mu[i]) for i, g in enumerate(GROUPS)},
                {g: float(10.0 ** (mu[i] + self.delta[i])) for i, g in enumerate(GROUPS)})

    def beyond(self, x: np.ndarray) -> list[str]:
        """Why the solve's features ``x`` lie outside the calibrated range (none: inside)."""
        x = np.asarray(x, dtype=float)
        out = []
        for f, what in RANGE.items():
            j = FEATURES.index(f)
            top = float(np.max(self.X[:, j]))
            if x[j] > top:
                out.append(f"{what} {x[j]:.3g} beyond the calibrated range (at most {top:.3g})")
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays to save (:meth:`from_arrays` reads them back)."""
        return {"cal_X": self.X, "cal_Y": self.Y, "cal_coef": self.coef,
                "cal_delta": self.delta}

    @classmethod
    def from_arrays(cls, a) -> ErrorModel | None:
        """The error model saved in ``a``, or None where there is none of this kind (a file
        without one, or with an older kind of error model: its answers are not trusted)."""
        if "cal_coef" not in a:
            return None
        return cls(*(np.asarray(a[k], dtype=float)
                     for k in ("cal_X", "cal_Y", "cal_coef", "cal_delta")))
