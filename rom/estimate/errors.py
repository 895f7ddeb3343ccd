"""How far a reduced-model history is from the full model's: the issue's error measures.

An error is the largest deviation over time divided by the largest magnitude of the full
model's history of the same output (force; a quantity at one RoI). The targets are those of
the reduced model's acceptance: force 1 % of its peak, the RoI strains 2 %, the pressure 5 %.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fullfe.muscle.history import QUANTITIES, ROI_NAMES, roi_column

TARGETS = {"force": 0.01, "p": 0.05, "e1": 0.02, "gmax": 0.02, "evol": 0.02}
"""Acceptance bound per output (a fraction of the FE's peak magnitude)."""


def relative_error(approx: np.ndarray, ref: np.ndarray) -> float:
    """``max |approx - ref| / max |ref|`` over time (``inf`` for a zero reference that the
    approximation misses, 0 when both vanish)."""
    approx, ref = np.asarray(approx, dtype=float), np.asarray(ref, dtype=float)
    if approx.shape != ref.shape:
        raise ValueError(f"histories of different lengths: {approx.shape} and {ref.shape}")
    dev, peak = float(np.max(np.abs(approx - ref))), float(np.max(np.abs(ref)))
    if peak == 0.0:
        return 0.0 if dev == 0.0 else float("inf")
    return dev / peak


def output_errors(approx: Mapping[str, np.ndarray], ref: Mapping[str, np.ndarray]
                  ) -> dict[str, float]:
    """Per output key (``force``, ``<RoI>_<q>`` for every RoI and quantity) the relative
    error of ``approx`` against ``ref`` (both mappings of key to history)."""
    keys = ["force"] + [roi_column(r, q) for r in ROI_NAMES for q in QUANTITIES]
    return {k: relative_error(approx[k], ref[k]) for k in keys}


def worst(errors: Mapping[str, float], quantity: str) -> tuple[float, str | None]:
    """The largest error of ``quantity`` over the RoIs and the RoI where it occurs
    (``(error, None)`` for the force)."""
    if quantity == "force":
        return errors["force"], None
    roi = max(ROI_NAMES, key=lambda r: errors[roi_column(r, quantity)])
    return errors[roi_column(roi, quantity)], roi


def summary(errors: Mapping[str, float]) -> dict[str, float]:
    """The worst error of the force and of each quantity (over the RoIs)."""
    return {q: worst(errors, q)[0] for q in ("force", *QUANTITIES)}


def failures(errors: Mapping[str, float], targets: Mapping[str, float] = TARGETS
             ) -> list[str]:
    """The outputs whose worst error exceeds its target, as readable strings."""
    out = []
    for q, bound in targets.items():
        e, roi = worst(errors, q)
        if not e <= bound:
            out.append(f"{q}{'' if roi is None else ' at ' + roi} {e:.2%} > {bound:.0%}")
    return out
