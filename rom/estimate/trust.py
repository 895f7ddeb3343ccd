"""How far a reduced answer can be trusted: the error estimate every reduced solve carries.

An :class:`ErrorEstimate` holds the raw indicators of one solve, the estimated error per
quantity group (``force``, ``strain``: the worst of ε1, γmax, εvol over the RoIs, ``p``: the
RoI pressure; each a fraction of the FE's peak, as :mod:`rom.estimate.errors`), an upper bound per
group (the calibrated model's 95 % conformal bound, :mod:`rom.estimate.calibration`) and the
verdict: trusted when the solve converged, its history lies inside the training envelope
(:mod:`rom.estimate.envelope`), its indicators inside the calibrated range, and every upper bound is
within its target. Outside the envelope or that range the upper bounds are infinite (no
calibration covers such an answer).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rom.estimate.errors import TARGETS

GROUPS = {"force": ("force",), "strain": ("e1", "gmax", "evol"), "p": ("p",)}
"""The quantity groups of an estimate and the error measures each covers."""
GROUP_TARGETS = {g: min(TARGETS[q] for q in qs) for g, qs in GROUPS.items()}
"""The acceptance bound of each group: force 1 %, strains 2 %, pressure 5 %."""


@dataclass(frozen=True)
class ErrorEstimate:
    """The indicators, estimated errors and upper bounds of one reduced solve."""

    indicators: dict[str, float]
    estimated: dict[str, float]
    upper: dict[str, float]
    converged: bool
    reasons: tuple[str, ...] = field(default=())

    @property
    def trusted(self) -> bool:
        """Converged, and every upper bound within its target."""
        return self.converged and not self.reasons

    @classmethod
    def judge(cls, indicators: dict[str, float], estimated: dict[str, float],
              upper: dict[str, float], converged: bool, beyond=()) -> ErrorEstimate:
        """The estimate with its reasons not to trust it (none: trusted); ``beyond``: why the
        answer lies outside what the model was trained and calibrated on."""
        reasons = [] if converged else ["the reduced model did not converge"]
        reasons += [f"outside the training: {w}" for w in beyond]
        reasons += [f"{g} error up to {upper[g]:.2%} > target {GROUP_TARGETS[g]:.0%}"
                    for g in GROUPS if g in upper and np.isfinite(upper[g])
                    and not upper[g] <= GROUP_TARGETS[g]]
        if not beyond and any(not np.isfinite(upper[g]) for g in upper):
            reasons.append("no finite error bound")
        return cls(dict(indicators), dict(estimated), dict(upper), bool(converged),
                   tuple(reasons))

    def as_dict(self) -> dict:
        """Plain data (what a query's ``meta.json`` records)."""
        return {"indicators": self.indicators, "estimated": self.estimated,
                "upper": {g: (u if np.isfinite(u) else None) for g, u in self.upper.items()},
                "converged": self.converged, "trusted": self.trusted,
                "reasons": list(self.reasons), "targets": GROUP_TARGETS}
