"""The reduced model's trust, measured on histories it was not trained on.

The validation set (:func:`rom.training.greedy.validation_specs`: the named families' own histories,
random ones and oscillating ones of a family outside the candidates, none a training
candidate) is run through the FE (resumable, under
``OUT/rom/validation/fe``) and through the reduced model. For each history: its true worst
error per group against the FE, the model's estimate and upper bound, whether the answer was
within the targets, and whether the model flagged it (not trusted). A *miss* is an answer
outside the targets that was trusted; a *false alarm* one within them that was flagged.
Per group, the *coverage* is the share of histories whose upper bound is at least the true
error, and the *effectivity* of a history its bound over its true error (over the histories
with an error to measure: a history that never activates has none).

Writes ``OUT/rom/validation/validation.csv`` (one row per history) and ``summary.json``.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from fullfe.base.io import write_csv, write_json
from fullfe.base.layout import rom_folder
from fullfe.base.progress import Progress
from rom.estimate.trust import GROUP_TARGETS, GROUPS
from rom.training.greedy import fe_runs, group_errors, validation_specs

log = logging.getLogger(__name__)

COLUMNS = ("history", "converged", "trusted", "within", "miss", "false_alarm", "wall_s",
           *(f"{k}_{g}" for g in GROUPS for k in ("true", "estimated", "upper")))


def validate(model, fom, out: Path, n: int = 40, jobs: int | None = None,
             beyond: bool = True, specs: list[str] | None = None,
             where: str = "validation") -> dict:
    """Run the validation (``beyond``: with the oscillating histories; ``specs``: these
    histories instead, profiles or contraction specs ``'<activation>+<length>'``, their FE
    runs and results under ``OUT/rom/<where>``); returns the summary (also written)."""
    base = rom_folder(out, where)
    specs = validation_specs(n, beyond) if specs is None else specs
    runs = fe_runs(fom, base, specs, jobs, "validation")
    rows = []
    with Progress(len(runs), "validation") as bar:
        for spec, name, snap in runs:
            rows.append(validation_row(model, spec, snap, name))
            bar.advance(f"{name}: {'within' if rows[-1][3] else 'OUTSIDE'} targets, "
                        f"{'trusted' if rows[-1][2] else 'flagged'}")
    write_csv(base / "validation.csv", COLUMNS, rows)
    summary = validation_summary(rows)
    write_json(base / "summary.json", summary)
    return summary


def validation_row(model, spec: str, snap, name: str | None = None) -> list:
    """One history's row of :data:`COLUMNS` (``name``: its name there, default ``spec``):
    ``spec`` a profile or a contraction spec ``'<activation>+<length>'``, solved by ``model``
    against the FE's ``snap``."""
    sol = model.solve(*model.contraction(spec))
    est = sol.estimate
    true = group_errors(sol.history, snap.history) if sol.all_converged else np.full(3, np.inf)
    within = bool(np.all(true <= np.array([GROUP_TARGETS[g] for g in GROUPS])))
    trusted = bool(sol.all_converged and est is not None and est.trusted)
    cells = []
    for i, g in enumerate(GROUPS):
        cells += [float(true[i]), (est.estimated.get(g, np.nan) if est else np.nan),
                  (est.upper.get(g, np.nan) if est else np.nan)]
    return [name or spec, sol.all_converged, trusted, within, (not within) and trusted,
            within and not trusted, sol.wall_s, *cells]


def bounds(rows: list) -> dict:
    """Per group: ``coverage`` (share of histories whose upper bound covers the true error),
    the ``median_effectivity`` and ``max_finite_effectivity`` (bound / true error), over the
    histories with a finite, nonzero true error and a bound (an infinite one, outside the
    training envelope or the calibrated range, covers it); ``outside``: how many of them had
    an infinite bound."""
    out = {}
    for g in GROUPS:
        it, iu = COLUMNS.index(f"true_{g}"), COLUMNS.index(f"upper_{g}")
        true = np.array([r[it] for r in rows], dtype=float)
        upper = np.array([r[iu] for r in rows], dtype=float)
        ok = np.isfinite(true) & (true > 0) & ~np.isnan(upper)
        eff = upper[ok] / true[ok]
        finite = eff[np.isfinite(eff)]
        out[g] = {"histories": int(ok.sum()), "outside": int(np.sum(np.isinf(upper[ok]))),
                  "coverage": float(np.mean(eff >= 1.0)) if ok.any() else float("nan"),
                  "median_effectivity": float(np.median(eff)) if ok.any() else float("nan"),
                  "max_finite_effectivity": float(np.max(finite)) if finite.size
                  else float("nan")}
    return out


def validation_summary(rows: list) -> dict:
    """The validation's summary of its rows (what ``summary.json`` holds)."""
    n = len(rows)
    within = sum(r[3] for r in rows)
    flagged_within = sum(r[5] for r in rows)
    return {"histories": n, "converged": sum(r[1] for r in rows), "within": within,
            "within_share": within / n if n else float("nan"),
            "misses": sum(r[4] for r in rows), "flagged": sum(not r[2] for r in rows),
            "false_alarms": flagged_within,
            "false_alarm_share": flagged_within / within if within else float("nan"),
            "slowest_s": max((r[6] for r in rows), default=float("nan")),
            "slowest": max(rows, key=lambda r: r[6])[0] if rows else None,
            "bounds": bounds(rows)}
