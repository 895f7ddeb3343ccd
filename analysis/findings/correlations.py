r"""Spearman's rank correlations between force, pressure and strains (Section 2.1.3, Eq. 17).

.. math:: r_s(X, Y) = \frac{\mathrm{cov}(R(X), R(Y))}{\sqrt{\mathrm{var}\,R(X)\,
          \mathrm{var}\,R(Y)}}

computed with :func:`scipy.stats.spearmanr` over the time series of one profile, for each of the
ten pairs among {force, p, e1, gmax, evol}, at each RoI A-E.

**The sample at t = 0 is excluded.** The initial state is identically zero for every series (no
activation, no deformation), so it would add the same tied lowest rank to every series and push
every r_s towards +1; the table says so in its ``samples`` column (``t>0``).

A series that is constant over the samples has no ranks to correlate: its r_s is undefined and
is left empty (None) with the flag ``constant``, never reported as 0 or NaN without a flag.
Other flags: ``too_few`` (fewer than 3 samples), ``nonfinite`` (a NaN or inf in a series).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass, fields
from itertools import combinations
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from analysis.findings.results import Result
from fullfe.base.io import atomic_path
from fullfe.muscle.history import ROI_NAMES

VARIABLES = ("force", "p", "e1", "gmax", "evol")
PAIRS: tuple[tuple[str, str], ...] = tuple(combinations(VARIABLES, 2))
SAMPLES = "t>0"
# A series whose range is below this fraction of its magnitude is round-off around a constant.
CONSTANT_RTOL = 1e-10


@dataclass(frozen=True)
class CorrelationRow:
    """One r_s: profile, source, RoI, pair (``'force~p'``), r_s (None when undefined), its
    two-sided p-value, the number of samples n, and a flag (``''`` when r_s is defined)."""

    profile: str
    source: str
    roi: str
    pair: str
    r_s: float | None
    p_value: float | None
    n: int
    flag: str = ""
    samples: str = SAMPLES


def pair_name(x: str, y: str) -> str:
    return f"{x}~{y}"


def is_constant(x: np.ndarray) -> bool:
    """Whether ``x`` is constant up to round-off (range <= CONSTANT_RTOL * max |x|)."""
    span = float(np.ptp(x)) if x.size else 0.0
    return span == 0.0 or span <= CONSTANT_RTOL * float(np.max(np.abs(x)))


def spearman(x: np.ndarray, y: np.ndarray) -> tuple[float | None, float | None, int, str]:
    """(r_s, p_value, n, flag) of two equally long samples (no time filtering here)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"spearman needs two 1-D series of equal length, got {x.shape}, {y.shape}")
    n = int(x.size)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        return None, None, n, "nonfinite"
    if n < 3:
        return None, None, n, "too_few"
    if is_constant(x) or is_constant(y):
        return None, None, n, "constant"
    res = spearmanr(x, y)
    return float(res.statistic), float(res.pvalue), n, ""


def after_start(t: np.ndarray) -> np.ndarray:
    """Mask of the samples used: t > 0 (the initial, all-zero state excluded)."""
    return np.asarray(t) > 0.0


def result_rows(result: Result, rois: Iterable[str] = ROI_NAMES) -> list[CorrelationRow]:
    """The ten pairs' r_s at each RoI of one profile, over its samples with t > 0."""
    keep = after_start(result.t)
    rows = []
    for roi in rois:
        for x, y in PAIRS:
            r, pv, n, flag = spearman(result.series(x, roi)[keep], result.series(y, roi)[keep])
            rows.append(
                CorrelationRow(result.name, result.source, roi, pair_name(x, y), r, pv, n, flag)
            )
    return rows


def correlation_table(results: Iterable[Result]) -> list[CorrelationRow]:
    """Tidy rows for every result (profile x RoI x pair)."""
    return [row for res in results for row in result_rows(res)]


def lookup(rows: Iterable[CorrelationRow]) -> dict[tuple[str, str, str], CorrelationRow]:
    """Rows keyed by (profile, roi, pair)."""
    return {(r.profile, r.roi, r.pair): r for r in rows}


COLUMNS = tuple(f.name for f in fields(CorrelationRow))


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.10g}"
    return str(v)


def write_correlations(rows: Iterable[CorrelationRow], path: Path) -> Path:
    """Write the rows as CSV, atomically (a temporary file in the same folder, then renamed)."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([_cell(getattr(r, c)) for c in COLUMNS])
    return path


def read_correlations(path: Path) -> list[CorrelationRow]:
    """Rows written by :func:`write_correlations`."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"missing correlation table '{path}'")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None or set(COLUMNS) - set(reader.fieldnames):
            raise ValueError(f"'{path}' is not a correlation table (columns {COLUMNS})")
        try:
            return [
                CorrelationRow(
                    d["profile"],
                    d["source"],
                    d["roi"],
                    d["pair"],
                    float(d["r_s"]) if d["r_s"] else None,
                    float(d["p_value"]) if d["p_value"] else None,
                    int(d["n"]),
                    d["flag"],
                    d["samples"],
                )
                for d in reader
            ]
        except ValueError as err:
            raise ValueError(f"'{path}' has a malformed row: {err}") from err


@dataclass(frozen=True)
class Comparison:
    """Agreement of two sources' r_s, row by row (rows keyed by profile, RoI, pair).

    ``deltas``: (key, |Δr_s|) for rows where both are defined; ``fraction_within``: the share
    of all compared rows with |Δr_s| <= ``tol`` (two undefined r_s with the same flag agree);
    ``others``: (key, r_a, r_b, why) of every row that does not agree.
    """

    tol: float
    n_rows: int
    fraction_within: float
    deltas: list[tuple[tuple[str, str, str], float]]
    others: list[tuple[tuple[str, str, str], float | None, float | None, str]]


def compare_sources(
    rows_a: Iterable[CorrelationRow], rows_b: Iterable[CorrelationRow], tol: float = 0.05
) -> Comparison:
    """Compare two tables (e.g. FE and ROM): |Δr_s| per row and the fraction within ``tol``.

    A row present in only one table counts as not agreeing (``why='missing in a'/'b'``).
    """
    a, b = lookup(rows_a), lookup(rows_b)
    keys = sorted(set(a) | set(b))
    deltas, others, good = [], [], 0
    for key in keys:
        ra, rb = a.get(key), b.get(key)
        if ra is None or rb is None:
            others.append(
                (
                    key,
                    ra and ra.r_s,
                    rb and rb.r_s,
                    "missing in a" if ra is None else "missing in b",
                )
            )
            continue
        if ra.r_s is None or rb.r_s is None:
            if ra.r_s is None and rb.r_s is None and ra.flag == rb.flag:
                good += 1
            else:
                others.append((key, ra.r_s, rb.r_s, f"undefined: flags {ra.flag!r}/{rb.flag!r}"))
            continue
        d = abs(ra.r_s - rb.r_s)
        deltas.append((key, d))
        if d <= tol:
            good += 1
        else:
            others.append((key, ra.r_s, rb.r_s, f"|delta r_s| = {d:.3f} > {tol}"))
    frac = good / len(keys) if keys else math.nan
    return Comparison(tol, len(keys), frac, deltas, others)
