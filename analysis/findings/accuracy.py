r"""The reduced model against the FE, profile by profile: output errors against the targets,
Spearman r_s differences, and where the reduced model is worst (with the numbers that say why).

An error is that of :mod:`rom.estimate.errors`,

.. math:: e_k = \frac{\max_t |y^{ROM}_k(t) - y^{FE}_k(t)|}{\max_t |y^{FE}_k(t)|},

per output k (the force; a quantity at one RoI), reported per quantity at its worst RoI and
compared with :data:`rom.estimate.errors.TARGETS`. Two sets are compared with the FE: ``rom``, the
default reduced model (trained on some profiles, the others held out), and ``cv``, the
leave-one-out cross-validation (each profile predicted by a model trained on the others).

Pure functions of loaded :class:`~analysis.findings.results.Result` s; the caller reads the files
and writes the tables (:func:`write_error_table`, :func:`write_spearman_table`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import astuple, dataclass, field, fields
from pathlib import Path

import numpy as np

from analysis.findings.correlations import after_start, compare_sources, correlation_table, lookup
from analysis.findings.results import Result
from fullfe.base.io import write_csv
from rom.estimate.errors import TARGETS, output_errors, worst

SETS = {"rom": "default reduced model", "cv": "leave-one-out cross-validation"}
SPEARMAN_TOL = 0.05
FLAT_RTOL = 0.1
"""A series whose range (t > 0) is below this fraction of its mean magnitude is nearly flat:
its ranks are set by small variations that a reduced model's error can reorder."""
SMALL_PEAK = 0.25
"""An FE peak below this fraction of the largest over the profiles is a small reference."""
UNITS = {"force": "N", "p": "N/cm²"}


@dataclass(frozen=True)
class ErrorRow:
    """The worst error of one quantity (over the RoIs) of one profile in one set."""

    set: str
    profile: str
    held_out: bool | None  # not in the training set (None: not recorded)
    quantity: str
    worst_roi: str  # '' for the force
    error: float
    target: float
    ok: bool


@dataclass(frozen=True)
class SpearmanRow:
    """One (profile, RoI, pair) r_s of the FE and of a reduced model, and whether they agree."""

    set: str
    profile: str
    roi: str
    pair: str
    r_s_fe: float | None
    r_s_rom: float | None
    delta: float | None  # |r_s_rom - r_s_fe| (None when either is undefined)
    ok: bool
    why: str


@dataclass(frozen=True)
class WorstCase:
    """Where a set is furthest from its targets (largest error / target) and the data why."""

    set: str
    profile: str
    held_out: bool | None
    quantity: str
    roi: str
    error: float
    target: float
    reasons: tuple[str, ...]


@dataclass(frozen=True)
class RomReport:
    """Everything section 4 of the report shows (``cv`` rows absent when CV was not run)."""

    meta: dict  # the ROM file's metadata ({} when there is none)
    n_elements: int | None
    fe_hash: str
    errors: list[ErrorRow]
    spearman: list[SpearmanRow]
    worst: list[WorstCase]
    speed: dict | None
    cv_run: bool
    unpaired: list[str]  # reduced-model profiles without an FE result
    figures: list[Path] = field(default_factory=list)
    trust: list[str] = field(default_factory=list)  # section 4.7's Markdown lines


def check_grid(approx: Result, ref: Result) -> None:
    """Raise a ValueError naming the profile unless both results share the time grid."""
    if approx.t.shape == ref.t.shape and np.allclose(approx.t, ref.t, rtol=1e-9, atol=1e-12):
        return
    raise ValueError(
        f"profile {ref.name!r}: the {approx.source} history has {approx.t.size} samples on "
        f"t = {approx.t[0]:g}..{approx.t[-1]:g} s, the FE's {ref.t.size} on "
        f"t = {ref.t[0]:g}..{ref.t[-1]:g} s: they must be on the same time grid (recompute "
        f"the reduced model with the FE's configuration)")


def paired(approx: Mapping[str, Result], ref: Mapping[str, Result]
           ) -> list[tuple[Result, Result]]:
    """(approx, ref) for every profile in both, in ``ref``'s order, time grids checked."""
    pairs = [(approx[n], ref[n]) for n in ref if n in approx]
    for a, r in pairs:
        check_grid(a, r)
    return pairs


def _held_out(res: Result) -> bool | None:
    flag = res.meta.get("held_out")
    return flag if isinstance(flag, bool) else None


def error_rows(approx: Mapping[str, Result], ref: Mapping[str, Result], set_name: str
               ) -> list[ErrorRow]:
    """Per profile and quantity the worst error over the RoIs against its target."""
    rows = []
    for a, r in paired(approx, ref):
        errs = output_errors(a.history, r.history)
        for q, bound in TARGETS.items():
            e, roi = worst(errs, q)
            rows.append(ErrorRow(set_name, r.name, _held_out(a), q, roi or "", e, bound,
                                 bool(e <= bound)))
    return rows


def quantity_summary(rows: Sequence[ErrorRow], set_name: str) -> dict[str, dict]:
    """Per quantity over the profiles of a set: the largest error, where, and how many of
    the profiles are within the target."""
    out = {}
    for q, bound in TARGETS.items():
        mine = [r for r in rows if r.set == set_name and r.quantity == q]
        if mine:
            w = max(mine, key=lambda r: r.error)
            out[q] = {"max": w.error, "profile": w.profile, "roi": w.worst_roi, "target": bound,
                      "within": sum(r.ok for r in mine), "n": len(mine)}
    return out


def swappable(x: np.ndarray, dev: float) -> int:
    """How many samples of ``x`` have another sample closer in value than ``dev``: the ranks
    a perturbation of size ``dev`` can swap (many where the series has a plateau)."""
    if x.size < 2:
        return 0
    gaps = np.diff(np.sort(x))
    near = np.zeros(x.size, dtype=bool)
    near[:-1] |= gaps < dev
    near[1:] |= gaps < dev
    return int(near.sum())


def _fragility(approx: Result, ref: Result, roi: str, pair: str) -> str:
    """How flat each series of a pair is (FE, t > 0) and how large the ROM's deviation is
    against its range: Spearman ranks are fragile where the deviation is a fair part of it."""
    keep = after_start(ref.t)
    notes = []
    for q in pair.split("~"):
        fe, rom = ref.series(q, roi)[keep], approx.series(q, roi)[keep]
        span, mag = float(np.ptp(fe)), float(np.mean(np.abs(fe)))
        if span == 0.0:
            notes.append(f"{q}: FE series constant")
            continue
        flat = span / mag if mag > 0 else 0.0
        dev_abs = float(np.max(np.abs(rom - fe)))
        close = swappable(fe, dev_abs)
        notes.append(f"{q}: FE range {_pct(flat)} of its mean magnitude"
                     f"{' (nearly flat)' if flat < FLAT_RTOL else ''}, ROM deviation "
                     f"{_pct(dev_abs / span)} of the range; {close} of {fe.size} FE samples "
                     f"lie within that deviation of another"
                     + (" (a plateau: ranks the ROM can reorder)"
                        if close > 0.2 * fe.size else ""))
    return "; ".join(notes)


def spearman_rows(approx: Mapping[str, Result], ref: Mapping[str, Result], set_name: str,
                  tol: float = SPEARMAN_TOL) -> list[SpearmanRow]:
    """The r_s of every (profile, RoI, pair) of the FE and of ``approx``, compared with
    :func:`~analysis.findings.correlations.compare_sources`; a row that disagrees says why, with how
    flat its series are (:func:`_fragility`)."""
    pairs = paired(approx, ref)
    by_name = {r.name: (a, r) for a, r in pairs}
    rows_fe = correlation_table(r for _, r in pairs)
    rows_rom = correlation_table(a for a, _ in pairs)
    cmp = compare_sources(rows_fe, rows_rom, tol)
    deltas = dict(cmp.deltas)
    bad = {key: (f"Δr_s {deltas[key]:.3f} > {tol}" if key in deltas else why)
           for key, _, _, why in cmp.others}
    fe, rom = lookup(rows_fe), lookup(rows_rom)
    rank = {n: i for i, n in enumerate(by_name)}
    out = []
    for key in sorted(set(fe) | set(rom), key=lambda k: (rank.get(k[0], math.inf), *k)):
        why = bad.get(key, "")
        if why and key[0] in by_name:
            why = f"{why}; {_fragility(*by_name[key[0]], key[1], key[2])}"
        out.append(SpearmanRow(set_name, *key, fe[key].r_s if key in fe else None,
                               rom[key].r_s if key in rom else None, deltas.get(key),
                               key not in bad, why))
    return out


def agreement(rows: Sequence[SpearmanRow], set_name: str) -> tuple[int, int]:
    """(rows that agree within the tolerance, rows compared) of a set."""
    mine = [r for r in rows if r.set == set_name]
    return sum(r.ok for r in mine), len(mine)


def _pct(x: float) -> str:
    if not math.isfinite(x):
        return "inf"
    return f"{100 * x:.0f} %" if abs(x) >= 0.1 else f"{100 * x:.2g} %"


def _deviation_time(approx: Result, ref: Result, q: str, roi: str | None) -> str:
    dev = np.abs(approx.series(q, roi) - ref.series(q, roi))
    k = int(np.argmax(dev))
    rate = np.abs(np.gradient(ref.activation, ref.t))
    share = rate[k] / rate.max() if rate.max() > 0 else 0.0
    unit = UNITS.get(q, "")
    return (f"the largest deviation, {dev[k]:.3g}{' ' + unit if unit else ''}, is at "
            f"t = {ref.t[k]:.3g} s (activation {ref.activation[k]:.2f}, its rate "
            f"{_pct(share)} of the profile's largest)")


def _reference_size(ref: Mapping[str, Result], name: str, q: str, roi: str | None) -> list[str]:
    peaks = {n: float(np.max(np.abs(r.series(q, roi)))) for n, r in ref.items()}
    share = peaks[name] / max(peaks.values()) if max(peaks.values()) > 0 else 0.0
    where = "" if roi is None else f" at {roi}"
    notes = [f"the FE peak of {q}{where} is {_pct(share)} of its largest over the profiles"
             + (" (a small reference: a small deviation is a large relative error)"
                if share < SMALL_PEAK else "")]
    x = ref[name].series(q, roi)
    lo, hi, peak = float(x.min()), float(x.max()), peaks[name]
    if lo < -0.02 * peak and hi > 0.02 * peak:
        notes.append(f"the FE {q} changes sign over the run ({lo:.3g} to {hi:.3g})")
    keep = after_start(ref[name].t)
    mag = float(np.mean(np.abs(x[keep])))
    if mag > 0 and np.ptp(x[keep]) < FLAT_RTOL * mag:
        notes.append(f"it is nearly flat after t = 0 (range {_pct(np.ptp(x[keep]) / mag)} of "
                     f"its mean magnitude)")
    return notes


def worst_case(rows: Sequence[ErrorRow], approx: Mapping[str, Result],
               ref: Mapping[str, Result], set_name: str) -> WorstCase | None:
    """The (profile, quantity, RoI) of a set with the largest error relative to its target,
    with the facts that explain it: when the deviation peaks, how large the FE reference is
    there, and how the other profiles do on the same quantity."""
    mine = [r for r in rows if r.set == set_name]
    if not mine:
        return None
    w = max(mine, key=lambda r: r.error / r.target)
    roi = w.worst_roi or None
    same = sorted(r.error for r in mine if r.quantity == w.quantity)
    reasons = [_deviation_time(approx[w.profile], ref[w.profile], w.quantity, roi),
               *_reference_size(ref, w.profile, w.quantity, roi),
               f"over the {len(same)} profiles of this set the median worst {w.quantity} error "
               f"is {_pct(float(np.median(same)))}"]
    return WorstCase(set_name, w.profile, w.held_out, w.quantity, w.worst_roi, w.error,
                     w.target, tuple(reasons))


def compare(fe: Mapping[str, Result], rom: Mapping[str, Result],
            cv: Mapping[str, Result] | None, meta: dict, n_elements: int | None,
            speed: dict | None, fe_hash: str) -> RomReport:
    """The whole comparison: errors, Spearman rows and worst cases of the default model and
    (when ``cv`` is given) of the cross-validation."""
    sets = {"rom": rom} if cv is None else {"rom": rom, "cv": cv}
    errors, spear, worst_cases = [], [], []
    for name, approx in sets.items():
        rows = error_rows(approx, fe, name)
        errors += rows
        spear += spearman_rows(approx, fe, name)
        w = worst_case(rows, approx, fe, name)
        if w is not None:
            worst_cases.append(w)
    unpaired = sorted({n for approx in sets.values() for n in approx if n not in fe})
    return RomReport(meta, n_elements, fe_hash, errors, spear, worst_cases, speed,
                     cv is not None, unpaired)


ERROR_COLUMNS = tuple(f.name for f in fields(ErrorRow))
SPEARMAN_COLUMNS = tuple(f.name for f in fields(SpearmanRow))


def write_error_table(rows: Sequence[ErrorRow], path: Path) -> Path:
    """Tidy CSV of the error rows (atomic)."""
    write_csv(Path(path), ERROR_COLUMNS, [astuple(r) for r in rows])
    return Path(path)


def write_spearman_table(rows: Sequence[SpearmanRow], path: Path) -> Path:
    """Tidy CSV of the Spearman rows (atomic)."""
    write_csv(Path(path), SPEARMAN_COLUMNS, [astuple(r) for r in rows])
    return Path(path)
