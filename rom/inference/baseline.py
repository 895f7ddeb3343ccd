"""A data-driven baseline for force inference: ridge regression from the measured series to
the force, trained on reduced-model runs of the random family (what a user without the
physics would do with the same simulator).

Each instant is one sample: its features are the measured columns at the instant and
:data:`LAGS` earlier (the muscle's memory: its viscosity and the fibres' rate dependence),
and the squares of the current values (strain grows faster than linearly with force at low
levels), standardised; scikit-learn's ``RidgeCV`` picks the penalty by leave-one-out. It is
trained on measurements with the same noise as the data it will see (drawn once per training
history), so that the penalty fits that noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fullfe.muscle.history import History
from rom.inference.measurements import Measurements

LAGS = (0.0, 0.02, 0.05, 0.1, 0.2)
"""s: the lags of the features."""

TRAINING_SEEDS = 5000
"""The training histories are ``random:seed=5000, 5001, ...``: none is a candidate of the
greedy (1000...) or a validation history (1...)."""


def training_specs(n: int) -> list[str]:
    """The ``n`` random histories the baseline is trained on."""
    return [f"random:seed={TRAINING_SEEDS + i}" for i in range(n)]


def features(times: np.ndarray, data: Measurements) -> np.ndarray:
    """(nt, n_features) on the model's grid ``times``: each column, interpolated there, at
    every lag of :data:`LAGS` (held at its first value before the data start), and its
    square now."""
    cols = []
    for j in range(len(data.columns)):
        y = data.values[:, j]
        cols += [np.interp(np.maximum(times - lag, times[0]), data.times, y) for lag in LAGS]
        cols.append(np.interp(times, data.times, y) ** 2)
    return np.column_stack(cols)


@dataclass
class RidgeBaseline:
    """The baseline for the measured ``columns`` at the noise levels ``noise`` (None:
    noise-free training); :meth:`fit` it, then :meth:`predict`."""

    columns: tuple[str, ...]
    noise: dict[str, float] | None = None
    model: object = None

    def fit(self, histories: list[History], seed: int = 0) -> RidgeBaseline:
        """Train on ``histories`` (reduced-model runs): each one's ``columns`` on its own grid,
        with one noise draw."""
        from sklearn.linear_model import RidgeCV
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler

        rng = np.random.default_rng(seed)
        X, y = [], []
        for h in histories:
            m = Measurements.from_history(h, self.columns, noise=self.noise, rng=rng)
            X.append(features(h.times, m))
            y.append(h.force)
        self.model = make_pipeline(StandardScaler(),
                                   RidgeCV(alphas=np.logspace(-6, 3, 19))).fit(
            np.vstack(X), np.concatenate(y))
        return self

    def predict(self, times: np.ndarray, data: Measurements) -> np.ndarray:
        """The force (N) on ``times`` from ``data`` (its columns must be the trained ones)."""
        if tuple(data.columns) != tuple(self.columns):
            raise ValueError(f"the baseline was trained on {', '.join(self.columns)}, the data "
                             f"has {', '.join(data.columns)}")
        if self.model is None:
            raise ValueError("the baseline is not trained: call fit() first")
        return self.model.predict(features(times, data))


def training_histories(model, n: int, progress=None) -> list[History]:
    """The reduced model's answers to :func:`training_specs` (``n``), the converged ones."""
    out = []
    for spec in training_specs(n):
        sol = model.solve(spec)
        if sol.all_converged:
            out.append(sol.history)
        if progress is not None:
            progress.advance(spec)
    return out
