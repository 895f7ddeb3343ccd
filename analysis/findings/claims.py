"""The paper's five findings (``fullfe/MODEL.md``, "The paper's findings"), each measured on
a set of results.

Each ``claim_N(results)`` returns a :class:`ClaimResult`: the claim, how it was measured, the
numbers, the sub-checks, a verdict (``'holds'``, ``'partly'``, ``'does not hold'``) and why.
The verdict rule is the same for every claim: all sub-checks pass -> holds, some -> partly,
none -> does not hold. Times are the output times nearest the ones named (0.5 s, 1 s); r_s
are those of :mod:`analysis.findings.correlations` (samples t > 0); an undefined r_s (a constant
series) counts as failing any check on it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from analysis.findings.correlations import after_start, result_rows, spearman
from analysis.findings.results import Result
from fullfe.base.io import atomic_path
from fullfe.muscle.history import LINE_NAMES, ROI_NAMES
from fullfe.muscle.profiles import TABLE4_A0, table4_name

STRAINS = ("e1", "gmax", "evol")
CLAIMS = {
    1: "The force follows its activation profile; for the same A0, linear and non-linear "
    "profiles reach about the same force at t = 1.",
    2: "Pressure peaks near the middle of the belly along L_long, is lowest (tensile) near the "
    "aponeurosis interface; it varies by more than 100% across the belly, strains by less "
    "than 20%.",
    3: "Under non-linear activation the pressure stabilises after t = 0.5 and relaxes; strains "
    "do not.",
    4: "r_s(force, strain) = +1 at every RoI for every profile (e1, gmax, evol).",
    5: "r_s(force, p): at low A0 strong for the linear and k = 5 profiles; for k = 10 weak, "
    "zero or negative at A, B, C and strong at D, E; for the non-linear profiles weaker "
    "everywhere as A0 -> 1; close to +1 for the linear profiles.",
}


BORDER = 0.01
"""A check whose score lies within this fraction of its threshold is *borderline*: neither
passed nor failed, since round-off or a [choice] within its uncertainty can flip it."""


@dataclass(frozen=True)
class ClaimResult:
    number: int
    claim: str
    measured: str
    values: dict[str, float]
    checks: dict[str, bool]
    verdict: str
    why: str
    details: dict = field(default_factory=dict)
    borderline: dict[str, float] = field(default_factory=dict)  # check -> relative margin


def margin(value: float, threshold: float, at_least: bool) -> float:
    """The signed relative margin of ``value`` over ``threshold`` (positive: passes), for a
    check ``value >= threshold`` (``at_least``) or ``value <= threshold``; NaN for a zero
    threshold or a value that is not finite."""
    if threshold == 0 or not math.isfinite(value):
        return math.nan
    return (value - threshold) / abs(threshold) * (1.0 if at_least else -1.0)


def verdict(checks: Mapping[str, bool], borderline: Mapping[str, float] = ()) -> str:
    """``holds``, ``partly`` or ``does not hold`` over the checks that are not borderline;
    ``borderline`` when those all pass (or there are none) and some check is borderline."""
    decided = [bool(v) for k, v in checks.items() if k not in borderline]
    n = sum(decided)
    if borderline and n == len(decided):
        return "borderline"
    return "holds" if n == len(decided) else ("partly" if n else "does not hold")


def _why(checks: Mapping[str, bool], borderline: Mapping[str, float] = ()) -> str:
    ok = [k for k, v in checks.items() if v and k not in borderline]
    bad = [k for k, v in checks.items() if not v and k not in borderline]
    parts = []
    if ok:
        parts.append("passes: " + "; ".join(ok))
    if bad:
        parts.append("fails: " + "; ".join(bad))
    if borderline:
        parts.append("borderline: " + "; ".join(f"{k} (margin {m:+.3%})"
                                                for k, m in borderline.items()))
    return ". ".join(parts)


def _make(number, measured, values, checks, details=None, margins=None) -> ClaimResult:
    """The claim's result; ``margins``: check -> :func:`margin` of the checks that compare a
    score with a threshold (those within :data:`BORDER` are borderline)."""
    values = {k: float(v) for k, v in values.items()}
    border = {k: float(m) for k, m in (margins or {}).items() if abs(m) <= BORDER}
    return ClaimResult(
        number,
        CLAIMS[number],
        measured,
        values,
        dict(checks),
        verdict(checks, border),
        _why(checks, border),
        details or {},
        border,
    )


def _get(results: Mapping[str, Result], fam: str, A0: float) -> Result | None:
    return results.get(table4_name(fam, A0))


def _at(res: Result, series: np.ndarray, time: float) -> float:
    return float(series[int(np.argmin(np.abs(res.t - time)))])


def claim_1(results: Mapping[str, Result], tol: float = 0.05) -> ClaimResult:
    """Force at t = 1: :math:`\\max_{A_0, NL} |F_L(1) - F_{NL}(1)| / F_L(1)` over the A0 where
    the linear and a non-linear profile are both present; "follows its activation": the
    smallest r_s(force, activation) (t > 0) over all profiles. Checks: the relative difference
    <= ``tol``; every r_s(force, activation) >= 0.99."""
    rel = {}
    for A0 in TABLE4_A0:
        lin = _get(results, "linear", A0)
        for fam in ("NL5", "NL10"):
            nl = _get(results, fam, A0)
            if lin is not None and nl is not None:
                f_l, f_nl = _at(lin, lin.force, 1.0), _at(nl, nl.force, 1.0)
                rel[f"{fam}_A{A0:g}"] = abs(f_l - f_nl) / abs(f_l)
    rs = {}
    for res in results.values():
        keep = after_start(res.t)
        r = spearman(res.force[keep], res.activation[keep])[0]
        rs[res.name] = -math.inf if r is None else r
    worst = max(rel, key=rel.get) if rel else ""
    max_rel = rel.get(worst, math.nan)
    min_rs = min(rs.values()) if rs else math.nan
    c1 = f"max |F_L(1) - F_NL(1)|/F_L(1) = {max_rel:.3f} ({worst}) <= {tol}"
    c2 = f"min r_s(force, activation) = {min_rs:.3f} >= 0.99"
    checks = {c1: bool(max_rel <= tol), c2: bool(min_rs >= 0.99)}
    return _make(
        1,
        "relative force difference at t = 1 between linear and NL profiles of the "
        "same A0; r_s(force, activation) over t > 0",
        {"max_rel_force_diff_t1": max_rel, "min_rs_force_activation": min_rs},
        checks,
        {"rel_force_diff_t1": rel, "rs_force_activation": rs},
        {c1: margin(max_rel, tol, False), c2: margin(min_rs, 0.99, True)},
    )


def _spread(x: np.ndarray) -> float:
    """(max - min) / |mean|."""
    x = np.asarray(x, dtype=float).ravel()
    return float(np.ptp(x) / abs(np.mean(x)))


def _line_stats(res: Result) -> dict[str, float]:
    lines = res.lines
    dist, p, _ = lines.at("L_long", "p", 1.0)
    frac = dist / dist[-1]
    out = {
        "peak_frac": float(frac[np.argmax(p)]),
        "min_frac": float(frac[np.argmin(p)]),
        "min_p": float(p.min()),
    }
    for q in ("p", *STRAINS):
        pooled = np.concatenate([lines.at(ln, q, 1.0)[1] for ln in LINE_NAMES])
        out[f"spread_lines_{q}"] = _spread(pooled)
        out[f"spread_rois_{q}"] = _spread([_at(res, res.series(q, r), 1.0) for r in ROI_NAMES])
    return out


def claim_2(results: Mapping[str, Result]) -> ClaimResult:
    """At t = 1, per profile: the position of the largest and smallest p along L_long, as a
    fraction of its length (0 and 1 are its ends at the deep and superficial aponeurosis), the
    smallest p, and the spread (max - min)/|mean| of p, e1, gmax, evol over the 4 x 51 samples
    of the four lines ("across the belly"; the spread over RoIs A-E is reported too). Checks
    (every profile): the peak within the middle third; the minimum within 10% of an end; the
    minimum tensile (p < 0); the median spread of p > 1 (100%); the median spread of every
    strain < 0.2."""
    stats = {n: _line_stats(r) for n, r in results.items()}
    col = {k: np.array([s[k] for s in stats.values()]) for k in next(iter(stats.values()))}
    med = {k: float(np.median(v)) for k, v in col.items()}
    end = np.minimum(col["min_frac"], 1.0 - col["min_frac"])
    strain_spread = max(med[f"spread_lines_{q}"] for q in STRAINS)
    checks = {
        f"p peak within the middle third of L_long (fractions {col['peak_frac'].min():.2f}-"
        f"{col['peak_frac'].max():.2f})": bool(np.all(np.abs(col["peak_frac"] - 0.5) <= 1 / 6)),
        f"p lowest within 10% of an aponeurosis end (max distance {end.max():.2f})": bool(
            np.all(end <= 0.1)
        ),
        f"lowest p tensile (largest of the minima {col['min_p'].max():.3g} N/cm² < 0)": bool(
            np.all(col["min_p"] < 0)
        ),
        (c4 := f"median spread of p along the lines {med['spread_lines_p']:.2f} > 1"): bool(
            med["spread_lines_p"] > 1.0
        ),
        (c5 := f"median spread of the strains along the lines (largest {strain_spread:.2f}) "
               f"< 0.2"): bool(strain_spread < 0.2),
    }
    values = {f"median_{k}": v for k, v in med.items()}
    return _make(
        2,
        "L_long peak/minimum position and spreads (max-min)/|mean| at t = 1",
        values,
        checks,
        {"per_profile": stats},
        {c4: margin(med["spread_lines_p"], 1.0, True), c5: margin(strain_spread, 0.2, False)},
    )


def _rel_change(res: Result, x: np.ndarray) -> float:
    a, b = _at(res, x, 0.5), _at(res, x, 1.0)
    return (b - a) / abs(a)


def claim_3(results: Mapping[str, Result], stable: float = 0.05) -> ClaimResult:
    """Non-linear profiles, every RoI: relative change from t = 0.5 to 1,
    :math:`\\Delta_q = (q(1) - q(0.5)) / |q(0.5)|`, for p and the strains. Checks: p stabilises
    (|Δp| <= ``stable`` for at least 90% of profile x RoI); p relaxes (Δp < 0 somewhere); the
    strains do not stabilise (median Δ of every strain >= ``stable`` and > 2 median |Δp|)."""
    dp, ds = [], {q: [] for q in STRAINS}
    per = {}
    for res in results.values():
        if res.family not in ("NL5", "NL10"):
            continue
        for roi in ROI_NAMES:
            dp.append(_rel_change(res, res.series("p", roi)))
            for q in STRAINS:
                ds[q].append(_rel_change(res, res.series(q, roi)))
            per[f"{res.name}_{roi}"] = dp[-1]
    if not dp:
        raise ValueError("claim 3 needs at least one non-linear profile (NL5_*, NL10_*)")
    dp = np.array(dp)
    med_p = float(np.median(np.abs(dp)))
    med_s = {q: float(np.median(v)) for q, v in ds.items()}
    frac_stable = float(np.mean(np.abs(dp) <= stable))
    frac_relax = float(np.mean(dp < 0))
    low = min(med_s.values())
    c1 = f"|Δp| <= {stable} for {frac_stable:.0%} of NL profile x RoI (>= 90%)"
    checks = {
        c1: bool(frac_stable >= 0.9),
        f"p decreases (relaxes) for {frac_relax:.0%} of NL profile x RoI (> 0%)": bool(
            frac_relax > 0
        ),
        f"strains keep changing: smallest median Δ {low:.3f} >= {stable} and > 2 x median "
        f"|Δp| = {2 * med_p:.3f}": bool(low >= stable and low > 2 * med_p),
    }
    values = {
        "median_abs_dp": med_p,
        "max_dp": float(dp.max()),
        "min_dp": float(dp.min()),
        "frac_stable": frac_stable,
        "frac_relax": frac_relax,
    }
    values.update({f"median_d{q}": v for q, v in med_s.items()})
    return _make(
        3,
        "relative change t = 0.5 -> 1 of RoI p and strains, NL profiles",
        values,
        checks,
        {"dp": per, "frac_stable_by_family": _by_family(per, stable)},
        {c1: margin(frac_stable, 0.9, True)},
    )


def _by_family(dp: dict[str, float], stable: float) -> dict[str, float]:
    """Share of profile x RoI with |Δp| <= stable, per family (keys ``<profile>_<roi>``)."""
    out = {}
    for fam in ("NL5", "NL10"):
        v = [abs(d) <= stable for k, d in dp.items() if k.startswith(f"{fam}_")]
        if v:
            out[fam] = float(np.mean(v))
    return out


def _rs_table(results: Mapping[str, Result]) -> dict[tuple[str, str, str], float]:
    """r_s by (profile, roi, pair); NaN where undefined."""
    out = {}
    for res in results.values():
        for row in result_rows(res):
            out[(res.name, row.roi, row.pair)] = math.nan if row.r_s is None else row.r_s
    return out


def claim_4(results: Mapping[str, Result], close: float = 0.95) -> ClaimResult:
    """The smallest r_s(force, q), q in {e1, gmax, evol}, over every RoI and profile (an
    undefined r_s counts as the smallest), and the fraction >= ``close``. Checks: all >= close
    (the paper's +1 within the ranks' resolution)."""
    rs = _rs_table(results)
    vals = {k: v for k, v in rs.items() if k[2] in {f"force~{q}" for q in STRAINS}}
    arr = np.array(list(vals.values()))
    arr_f = np.where(np.isnan(arr), -np.inf, arr)
    worst = min(vals, key=lambda k: arr_f[list(vals).index(k)])
    frac = float(np.mean(arr_f >= close))
    c1 = f"min r_s(force, strain) = {arr_f.min():.3f} ({'/'.join(worst)}) >= {close}"
    checks = {c1: bool(arr_f.min() >= close)}
    return _make(
        4,
        "r_s(force, e1 | gmax | evol) at RoIs A-E, all profiles",
        {"min_rs": float(arr_f.min()), "frac_at_least_close": frac},
        checks,
        {"n_rows": len(vals), "undefined": int(np.isnan(arr).sum())},
        {c1: margin(float(arr_f.min()), close, True)},
    )


def _mean_rs(rs, names, rois) -> float:
    v = [rs.get((n, r, "force~p"), math.nan) for n in names for r in rois]
    v = np.array(v, dtype=float)
    return -math.inf if v.size == 0 or np.isnan(v).any() else float(v.mean())


LOW_A0 = (0.1, 0.3)


def _present(results, family: str, levels) -> list[str]:
    return [n for a in levels if (n := table4_name(family, a)) in results]


def _weakens(rs, results, family: str, strong: float) -> tuple[float, float]:
    """(Spearman of (A0, the family's mean r_s at D, E), the family's mean r_s over all
    RoIs at A0 = 1): how r_s(force, p) changes as A0 -> 1."""
    levels = [a for a in TABLE4_A0 if table4_name(family, a) in results]
    de = [_mean_rs(rs, [table4_name(family, a)], "DE") for a in levels]
    trend = spearman(np.array(levels), np.nan_to_num(de, neginf=-2.0))[0]
    at_max = _mean_rs(rs, _present(results, family, (1.0,)), ROI_NAMES)
    return (math.nan if trend is None else trend), at_max


def claim_5(
    results: Mapping[str, Result], weak: float = 0.3, strong: float = 0.8, linear_close: float = 0.9
) -> ClaimResult:
    """r_s(force, p) over t > 0, the k = 5 and k = 10 families scored apart (the paper's
    conclusions: pressure correlates well at low A0 for the linear and k = 5 profiles, weakly
    for k = 10, whose initial activation rate is higher). Low A0 = {0.1, 0.3}. Checks: (a)
    NL10, low A0: mean r_s over A, B, C <= ``weak`` for each profile; (b) NL10, low A0: mean
    over D, E >= ``strong``; (c) NL5, low A0: mean over all RoIs >= ``strong``; (d) NL5 and
    (e) NL10 weaker as A0 -> 1: Spearman of (A0, the family's mean r_s at D, E) <= -0.5 and,
    at A0 = 1, its mean over all RoIs < ``strong``; (f) linear: every r_s >=
    ``linear_close``."""
    rs = _rs_table(results)
    nl10, nl5 = _present(results, "NL10", LOW_A0), _present(results, "NL5", LOW_A0)
    abc = {n: _mean_rs(rs, [n], "ABC") for n in nl10}
    de = {n: _mean_rs(rs, [n], "DE") for n in nl10}
    nl5_all = {n: _mean_rs(rs, [n], ROI_NAMES) for n in nl5}
    trends = {fam: _weakens(rs, results, fam, strong) for fam in ("NL5", "NL10")}
    lin = [n for n in results if results[n].family == "linear"]
    lin_min = min((_mean_rs(rs, [n], r) for n in lin for r in ROI_NAMES), default=math.nan)
    max_abc, min_de = max(abc.values(), default=math.nan), min(de.values(), default=math.nan)
    min_nl5 = min(nl5_all.values(), default=math.nan)
    ca = f"(a) NL10 low A0: largest mean r_s at A,B,C = {max_abc:.2f} <= {weak}"
    cb = f"(b) NL10 low A0: smallest mean r_s at D,E = {min_de:.5f} >= {strong}"
    cc = f"(c) NL5 low A0: smallest mean r_s over A-E = {min_nl5:.2f} >= {strong}"
    checks = {ca: bool(max_abc <= weak), cb: bool(min_de >= strong),
              cc: bool(min_nl5 >= strong)}
    margins = {ca: margin(max_abc, weak, False), cb: margin(min_de, strong, True),
               cc: margin(min_nl5, strong, True)}
    for key, fam in (("d", "NL5"), ("e", "NL10")):
        trend, at_max = trends[fam]
        checks[f"({key}) {fam} weaker as A0 -> 1: trend of D,E r_s with A0 = {trend:.2f} <= "
               f"-0.5 and mean at A0 = 1 = {at_max:.2f} < {strong}"] = bool(
            trend <= -0.5 and at_max < strong)
    cf = f"(f) linear: smallest r_s = {lin_min:.2f} >= {linear_close}"
    checks[cf] = bool(lin_min >= linear_close)
    margins[cf] = margin(lin_min, linear_close, True)
    values = {"nl10_low_max_mean_abc": max_abc, "nl10_low_min_mean_de": min_de,
              "nl5_low_min_mean": min_nl5, "trend_de_a0_nl5": trends["NL5"][0],
              "trend_de_a0_nl10": trends["NL10"][0], "nl5_a0_1_mean": trends["NL5"][1],
              "nl10_a0_1_mean": trends["NL10"][1], "linear_min": lin_min}
    details = {"nl10_abc": abc, "nl10_de": de, "nl5_all": nl5_all}
    return _make(5, "r_s(force, p) by RoI group, family (k = 5 and k = 10 apart) and A0",
                 values, checks, details, margins)


def all_claims(results: Mapping[str, Result]) -> list[ClaimResult]:
    """Claims 1-5 in order."""
    return [
        claim_1(results),
        claim_2(results),
        claim_3(results),
        claim_4(results),
        claim_5(results),
    ]


def write_claims(claims: list[ClaimResult], path: Path) -> Path:
    """The claims as JSON, written atomically."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        json.dump([asdict(c) for c in claims], f, indent=2, default=_finite)
    return path


def _finite(o):
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


__all__ = [
    "CLAIMS",
    "ClaimResult",
    "all_claims",
    "claim_1",
    "claim_2",
    "claim_3",
    "claim_4",
    "claim_5",
    "write_claims",
]
