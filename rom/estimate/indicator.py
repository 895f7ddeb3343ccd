r"""The reduced model's online error indicator: what a solve tells about its own error.

Each solve also integrates the reduced residual with a second, independent empirical cubature
(points disjoint from Newton's) on an enriched basis :math:`[\Phi, \Phi_x]`: the first ``r``
POD modes plus the next ``m``. At the reduced solution :math:`q_k` of every step:

- :math:`R_\Phi` (the first ``r`` components) is zero under Newton's cubature; under the
  independent one its size measures the *hyper-reduction* error (two rules that integrate
  the same force should agree);
- :math:`R_x` (the extra modes) is what the solution would still want to move along the
  next POD modes: its size measures the *basis* error (a two-level estimate, the coarse space
  against a finer one).

Both are divided by the largest force of the solve (N / N), so that they are dimensionless;
their largest value over time is a feature. With the Newton statistics (evaluations per step,
cut-backs), the activation's own features (largest level and rate, the share of time it
falls, how far it lies outside the training histories' levels and rates) and the length
history's (the grip's largest speed, excursion and reversals), they form the
input of the calibrated error model (:mod:`rom.estimate.calibration`). The cost is one residual pass
per step over the indicator points (no tangent, no Newton): measured in ``pennate bench rom``.
"""

from __future__ import annotations

import numpy as np

from rom.estimate.envelope import length_measure

FEATURES = ("log_hyper", "log_basis", "log_hyper_mean", "log_basis_mean", "max_evaluations",
            "cutbacks", "peak", "log_rate", "falling", "outside", "log_speed", "excursion",
            "dL_turns")
"""The features of one solve, in the order the calibration uses them."""
ISOMETRIC_FEATURES = FEATURES[:10]
"""The features of the error models saved before the length history's (an isometric answer's
length features are :func:`length_features` of none)."""

FLOOR = 1e-12  # below round-off: the logarithms' floor
SPEED_FLOOR = 1e-3
"""cm/s: the grip speed below which a history counts as isometric (the floor of
``log_speed``)."""


def _log(x: float) -> float:
    return float(np.log10(max(float(x), FLOOR)))


def activation_features(activation: np.ndarray, times: np.ndarray, envelope: dict) -> dict:
    """The history's own features: its largest level, its largest rate (per unit t/T), the
    share of steps where it falls, and how far it lies outside the training envelope
    (relative excess of level or rate, 0 inside)."""
    a = np.asarray(activation, dtype=float)
    s = (times - times[0]) / (times[-1] - times[0])
    rate = np.abs(np.diff(a) / np.diff(s))
    peak, top = float(a.max()), float(rate.max()) if rate.size else 0.0
    outside = max(0.0, peak / max(envelope.get("A0", 1.0), 1e-12) - 1.0,
                  top / max(envelope.get("rate", np.inf), 1e-12) - 1.0)
    return {"peak": peak, "log_rate": _log(top), "falling": float(np.mean(np.diff(a) < -1e-9)),
            "outside": outside}


def length_features(dL, times: np.ndarray) -> dict:
    """The length history's own features (``dL``: ΔL in cm on the grid, None: isometric):
    the log10 of the grip's largest speed (cm/s, at least :data:`SPEED_FLOOR`), its largest
    excursion from the reference length (cm) and its reversals
    (:func:`rom.estimate.envelope.length_measure`)."""
    m = length_measure(np.zeros(len(times)) if dL is None else dL, times)
    return {"log_speed": float(np.log10(max(m["dL_rate"], SPEED_FLOOR))),
            "excursion": max(m["dL_max"], -m["dL_min"]), "dL_turns": m["dL_turns"]}


def solve_features(residual: np.ndarray, force: np.ndarray, r: int, iterations: np.ndarray,
                   cutbacks: np.ndarray) -> dict:
    """The indicator's features of one solve from the second cubature's residuals
    ``residual`` (nt, r + m), the force (nt,) and the Newton statistics."""
    scale = max(float(np.max(np.abs(force))), 1e-9)
    hyper = np.linalg.norm(residual[:, :r], axis=1) / scale
    basis = np.linalg.norm(residual[:, r:], axis=1) / scale
    return {"log_hyper": _log(np.max(hyper)), "log_basis": _log(np.max(basis)),
            "log_hyper_mean": _log(np.mean(hyper)), "log_basis_mean": _log(np.mean(basis)),
            "max_evaluations": float(np.max(iterations[1:], initial=0.0)),
            "cutbacks": float(np.sum(cutbacks))}


def features(raw: dict, r: int, activation: np.ndarray, times: np.ndarray,
             envelope: dict, dL=None) -> dict:
    """Every feature of :data:`FEATURES` of one solve (``raw``: the solve's saved arrays;
    ``dL``: its length history, None: isometric)."""
    if not np.all(np.isfinite(raw["indicator"])):
        raise ValueError("indicator features need a converged solve")
    out = solve_features(raw["indicator"], raw["force"], r, raw["iterations"],
                         raw["cutbacks"])
    out.update(activation_features(activation, times, envelope))
    out.update(length_features(dL, times))
    return out


def vector(f: dict) -> np.ndarray:
    """The features in :data:`FEATURES` order."""
    return np.array([f[k] for k in FEATURES], dtype=float)
