r"""From the indicator to error estimates and upper bounds, calibrated on histories the model
was not trained on.

For each quantity group (``force``, ``strain``, ``p``: :data:`rom.estimate.trust.GROUPS`) two linear
regressions of :math:`y = \log_{10}` (true error) are fitted (:data:`REGRESSIONS`): one on
the solve's own error indicator (its hyper-reduction and basis parts) and the activation's
largest rate, one on the history alone (its largest rate, the share of time it falls, the
step cut-backs it needed). The estimate is the first's :math:`10^{\hat y}`. Each gets a
jackknife (leave-one-out) conformal bound (Barber, Candès, Ramdas & Tibshirani 2021),
:math:`10^{\hat y + \delta}` with :math:`\delta` the :math:`\lceil(1-\alpha)(n+1)\rceil`-th
smallest of the ``n`` calibration histories' leave-one-out residuals :math:`y_i - \hat
y_{(-i)}` (the largest where that index exceeds ``n``), :math:`\alpha` = :data:`ALPHA`; the
upper bound is the larger of the two. For a history drawn like the calibration ones each
covers the true error with probability about :math:`1-\alpha`; on the calibration histories
themselves no error exceeds either.

Why two, and why not a Gaussian process: with some twenty calibration histories, a process
fits its length scales to the few points it has and its posterior variance is small exactly
where it has seen data; its bound covered 72 % of the validation histories' strain errors.
The indicator regression alone, calibrated on the greedy's and the calibration runs'
histories, covered 74–91 % of their force errors on three trained models: the indicator
ranks a model's answers well but its scale moves between histories of different kinds. The
history's own rate and shape carry what it misses (the viscous and f_V errors grow with the
rate, the falling parts are the hardest), and the larger of the two bounds covered every
validation error of those models (`rom/ROM.md`).

An answer whose indicators lie beyond what the calibration saw (:data:`RANGE`: the
indicator's size, the Newton evaluations per step, the cut-backs) is extrapolation of the
regressions: :meth:`ErrorModel.beyond` gives the reasons, and it is not trusted.

Everything the model needs is plain arrays (the calibration features and errors, the
coefficients, the quantiles), saved with the reduced model (never pickles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rom.estimate.indicator import FEATURES, ISOMETRIC_FEATURES
from rom.estimate.trust import GROUPS

REGRESSIONS = (("log_hyper", "log_basis", "log_rate"), ("log_rate", "falling", "cutbacks"))
"""The features of each regression: the indicator's (its hyper-reduction and basis parts and
the activation's largest rate), which gives the estimate, and the history's (its rate, the
share of steps it falls, the cut-backs)."""
assert len({len(fs) for fs in REGRESSIONS}) == 1  # one coefficient array holds them all
RANGE = {"log_hyper": "hyper-reduction indicator (log10)",
         "log_basis": "basis indicator (log10)",
         "max_evaluations": "Newton evaluations in a step", "cutbacks": "step cut-backs"}
"""The solve's indicators that must lie within the calibration histories' range."""
BOTH_SIDES = {"log_speed": "grip's largest speed (log10 cm/s)",
              "excursion": "grip's largest excursion (cm)"}
"""The length features that a model regressing on them must find within its calibration's
range on both sides: its history regression would extrapolate a slower or smaller motion
too (the training envelope bounds them from above only)."""
ALPHA = 0.05
"""The bound's miss rate (coverage 1 - ALPHA)."""
MIN_HISTORIES = max(len(fs) for fs in REGRESSIONS) + 3
"""The fewest calibration histories a fit accepts (parameters + 2 degrees of freedom)."""
FLOOR = 1e-8  # errors below this are round-off: the regression's floor


def _design(X: np.ndarray, features, names=FEATURES) -> np.ndarray:
    """The regression's design matrix (a column of ones, then ``features``) of the rows of
    ``X``, whose columns are the features ``names``."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    return np.column_stack([np.ones(len(X)), X[:, [names.index(f) for f in features]]])


FILL = ("log_hyper", "log_basis", "log_rate", "max_evaluations")
"""The features whose space the calibration histories are picked to fill."""


def space_filling(existing: np.ndarray, pool: np.ndarray, k: int, fill=FILL) -> list[int]:
    """Indices of ``k`` rows of ``pool`` (features, (n, len(FEATURES))) picked one by one as
    the farthest (Euclidean, in ``fill``, each standardised by the spread of both sets)
    from ``existing`` and the picks so far: a maximin design over what the candidates
    offer. Deterministic; a tie (equal distances) goes to the first."""
    cols = [FEATURES.index(f) for f in fill]
    pool = np.asarray(pool, dtype=float)[:, cols]
    existing = np.asarray(existing, dtype=float).reshape(-1, len(FEATURES))[:, cols]
    both = np.vstack([existing, pool])
    scale = np.where(both.std(axis=0) > 0, both.std(axis=0), 1.0)
    P, E = pool / scale, existing / scale
    near = (np.min(np.linalg.norm(P[:, None] - E[None], axis=-1), axis=1) if len(E)
            else np.full(len(P), np.inf))
    picks: list[int] = []
    for _ in range(min(k, len(P))):
        i = int(np.argmax(near))
        picks.append(i)
        near = np.minimum(near, np.linalg.norm(P - P[i], axis=1))
        near[picks] = -np.inf  # a pick is never picked again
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
    """The calibrated error model: per regression and group the coefficients and ``delta``;
    ``regressions``: the features of each (:data:`REGRESSIONS` by default), ``features``: the
    columns of ``X`` (:data:`~rom.estimate.indicator.FEATURES`)."""

    X: np.ndarray  # (n, len(features)) calibration features
    Y: np.ndarray  # (n, len(GROUPS)) log10 true errors
    coef: np.ndarray  # (len(regressions), len(GROUPS), 1 + features of a regression)
    delta: np.ndarray  # (len(regressions), len(GROUPS)) conformal LOO quantiles (log10)
    regressions: tuple = REGRESSIONS
    features: tuple = FEATURES

    @classmethod
    def fit(cls, X: np.ndarray, errors: np.ndarray, regressions=REGRESSIONS) -> ErrorModel:
        """Calibrate on features ``X`` (n, len(FEATURES)) and true errors (n, len(GROUPS)),
        with the regressions ``regressions`` (each a tuple of feature names, all as long)."""
        X, errors = np.asarray(X, dtype=float), np.asarray(errors, dtype=float)
        if X.ndim != 2 or X.shape[1] != len(FEATURES):
            raise ValueError(f"calibration features must be (n, {len(FEATURES)}) in FEATURES "
                             f"order, got shape {X.shape}")
        regressions = tuple(tuple(fs) for fs in regressions)
        if len({len(fs) for fs in regressions}) != 1 or not all(
                f in FEATURES for fs in regressions for f in fs):
            raise ValueError(f"regressions must be tuples of as many features of {FEATURES}, "
                             f"got {regressions}")
        least = max(len(fs) for fs in regressions) + 3
        if X.shape[0] < least:
            raise ValueError(f"the error model needs at least {least} calibration "
                             f"histories, got {X.shape[0]}")
        Y = np.log10(np.maximum(errors, FLOOR))
        coef, delta = [], []
        for features in regressions:
            A = _design(X, features)
            coef.append(np.linalg.lstsq(A, Y, rcond=None)[0].T)
            delta.append([conformal_quantile(loo_residuals(A, Y[:, g]))
                          for g in range(Y.shape[1])])
        return cls(X, Y, np.array(coef), np.array(delta), regressions)

    def bounds(self, x: np.ndarray) -> np.ndarray:
        """(len(regressions), len(GROUPS)): each regression's log10 estimate and log10 upper
        bound, stacked ``(estimates, uppers)``, of one solve's features ``x`` (in
        :data:`~rom.estimate.indicator.FEATURES` order)."""
        mu = np.array([c @ _design(x, fs)[0] for c, fs in zip(self.coef, self.regressions,
                                                               strict=True)])
        return np.stack([mu, mu + self.delta])

    def predict(self, x: np.ndarray) -> tuple[dict[str, float], dict[str, float]]:
        """``(estimated, upper)`` errors per group of one solve's features ``x``: the
        indicator regression's estimate, the larger of the regressions' bounds."""
        mu, up = self.bounds(x)
        top = np.max(up, axis=0)
        return ({g: float(10.0 ** mu[0, i]) for i, g in enumerate(GROUPS)},
                {g: float(10.0 ** top[i]) for i, g in enumerate(GROUPS)})

    def indicator_upper(self, x: np.ndarray) -> dict[str, float]:
        """The indicator regression's upper bound alone: what training can lower (the
        history regression's bound depends on the history only), which the greedy ranks
        candidates by."""
        up = self.bounds(x)[1][0]
        return {g: float(10.0 ** up[i]) for i, g in enumerate(GROUPS)}

    def beyond(self, x: np.ndarray) -> list[str]:
        """Why the solve's features ``x`` lie outside the calibrated range (none: inside)."""
        x = np.asarray(x, dtype=float)
        out = []
        for f, what in RANGE.items():
            top = float(np.max(self.X[:, self.features.index(f)]))
            if x[FEATURES.index(f)] > top:
                out.append(f"{what} {x[FEATURES.index(f)]:.3g} beyond the calibrated range "
                           f"(at most {top:.3g})")
        used = {f for fs in self.regressions for f in fs}
        for f, what in BOTH_SIDES.items():
            if f in used:
                col = self.X[:, self.features.index(f)]
                v, low, top = x[FEATURES.index(f)], float(np.min(col)), float(np.max(col))
                if not low <= v <= top:
                    out.append(f"{what} {v:.3g} outside the calibrated range "
                               f"[{low:.3g}, {top:.3g}]")
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays to save (:meth:`from_arrays` reads them back, with :meth:`names`)."""
        return {"cal_X": self.X, "cal_Y": self.Y, "cal_coef": self.coef,
                "cal_delta": self.delta}

    def names(self) -> dict[str, list]:
        """The feature names of ``X``'s columns and of each regression (plain JSON, saved
        with the arrays)."""
        return {"features": list(self.features),
                "regressions": [list(fs) for fs in self.regressions]}

    @classmethod
    def from_arrays(cls, a, names: dict | None = None) -> ErrorModel | None:
        """The error model saved in ``a`` with its :meth:`names`, or None where there is
        none of this kind (a file without one, or with an older kind of error model: its
        answers are not trusted). A file saved before the names were recorded holds
        :data:`REGRESSIONS` over :data:`~rom.estimate.indicator.ISOMETRIC_FEATURES`."""
        if "cal_coef" not in a or np.asarray(a["cal_coef"]).ndim != 3:
            return None
        names = names or {}
        regs = tuple(tuple(str(f) for f in fs) for fs in names.get("regressions", REGRESSIONS))
        names = tuple(str(f) for f in names.get("features", ISOMETRIC_FEATURES))
        unknown = sorted({f for fs in regs for f in fs} - set(names)) + sorted(
            set(RANGE) - set(names))
        if unknown:
            raise ValueError(f"the error model uses features it does not record: {unknown}")
        model = cls(*(np.asarray(a[k], dtype=float)
                      for k in ("cal_X", "cal_Y", "cal_coef", "cal_delta")), regs, names)
        want = (len(regs), model.Y.shape[1])
        if (model.coef.shape[:2] != want or model.delta.shape != want
                or model.coef.shape[2] != 1 + max(len(f) for f in regs)
                or model.X.shape != (model.Y.shape[0], len(names))):
            raise ValueError(f"the error model's arrays have inconsistent shapes: coef "
                             f"{model.coef.shape}, delta {model.delta.shape}, X {model.X.shape}")
        return model
