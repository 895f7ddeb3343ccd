"""Beyond isometric (``pennate study nonisometric``): the paper's claims 3-5 tested on
contractions that shorten, lengthen and cycle.

The nine Table-4 profiles of three families (linear, k = 5, k = 10) at three activation levels
run on the FE four times each: isometric (the paper's case), a shortening and a lengthening
ramp at constant velocity over the second half of the contraction, and a work loop (a
sinusoidal length change), all on the same model. Each contraction's results are scored with
claims 3, 4 and 5 exactly as the main job scores the isometric ones (``analysis.findings.claims``).

Under ``OUT/nonisometric/``: ``fe/<profile>+<length>/`` (the runs; resumable), ``claims.csv``
(contraction, claim, verdict, the claim's numbers), ``correlations.csv`` (contraction, profile,
RoI, pair, r_s) and ``fig_nonisometric.png``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from analysis.findings.claims import claim_3, claim_4, claim_5
from analysis.findings.correlations import result_rows
from analysis.findings.results import load_result
from fullfe.base.io import write_csv, write_json
from fullfe.base.layout import profile_folder
from fullfe.muscle.geometry import geometry_from_config
from fullfe.muscle.lengths import get_length, reference_length
from fullfe.muscle.profiles import TABLE4_FAMILIES, get_profile, table4_name
from fullfe.runs.run import run_name
from fullfe.runs.sweep import run_sweep

FOLDER = "nonisometric"
CONTRACTIONS = {
    "isometric": "isometric",
    "shortening": "ramp:v=-0.1,onset=0.5",
    "lengthening": "ramp:v=0.5,onset=0.5",
    "work loop": "sine:amp=0.05,f=2",
}
"""The contractions [choice]: the shortening ramp (-0.05 cm over the second half) is the
fastest that keeps the complex in tension at A0 = 0.3 on the default model; the lengthening
one moves it +0.25 cm; the work loop cycles twice by ±0.05 cm."""
LEVELS = (0.3, 0.5, 1.0)
"""The activation levels A0 (Table 4's; 0.3 is the claims' low level)."""
PAIRS = ("force~p", "force~e1", "force~gmax", "force~evol")


@dataclass
class NonisometricStudy:
    folder: Path
    claims: list[dict]  # contraction, claim, verdict, values
    failures: list[dict]
    wall_s: float


def _score(results: dict, contraction: str) -> list[dict]:
    rows = []
    for claim in (claim_3, claim_4, claim_5):
        if not results:
            rows.append({"contraction": contraction, "claim": claim.__name__[-1],
                         "verdict": "not scored", "measured": "no run completed",
                         "values": {}})
            continue
        try:
            c = claim(results)
        except ValueError as err:  # the profiles it needs are not in this study
            rows.append({"contraction": contraction, "claim": claim.__name__[-1],
                         "verdict": "not scored", "measured": str(err), "values": {}})
            continue
        rows.append({"contraction": contraction, "claim": str(c.number), "verdict": c.verdict,
                     "measured": c.measured, "values": c.values,
                     "checks": {k: bool(v) for k, v in c.checks.items()}})
    return rows


def _drawn(drawn: tuple, contraction: str, res, rows, mtc_length) -> None:
    """What the figure needs of one result: its history, the complex's length
    ``mtc_length`` (cm) at its times, and its mean
    r_s(force, p) and smallest r_s(force, strain) over the RoIs (an undefined r_s: NaN, and
    the smallest: -1)."""
    histories, lengths, rs = drawn
    key = (contraction, res.name)
    histories[key] = res.history
    lengths[key] = mtc_length
    p = [r.r_s for r in rows if r.pair == "force~p" and r.r_s is not None]
    s = [-1.0 if r.r_s is None else r.r_s for r in rows if r.pair != "force~p"]
    rs[key] = (float(np.mean(p)) if p else math.nan, min(s, default=math.nan))


def run_nonisometric(out: Path, cfg: dict, jobs: int | None = None,
                     scheduler: str | None = None, levels=LEVELS, figure: bool = True,
                     outputs=()) -> NonisometricStudy:
    """Run (what is not complete yet) and score the study under ``OUT/nonisometric/``
    (``outputs``: the runs' optional files, none by default: the claims need the time
    series only)."""
    t0 = time.perf_counter()
    folder = Path(out) / FOLDER
    T = float(cfg["time"]["duration"])
    L0 = reference_length(geometry_from_config(cfg))
    profiles = [get_profile(table4_name(f, a), duration=T) for f in TABLE4_FAMILIES
                for a in levels]
    claims, corr, failures, drawn = [], [], [], ({}, {}, {})
    for contraction, spec in CONTRACTIONS.items():
        length = get_length(spec, duration=T)
        these = run_sweep(profiles, cfg, folder, jobs, scheduler, outputs=outputs,
                          length=length)
        failures += [{**f, "contraction": contraction} for f in these]
        failed = {f["profile"]["name"] for f in these}
        results = {p.name: load_result(profile_folder(folder, run_name(p, length)))
                   for p in profiles if p.name not in failed}
        claims += _score(results, contraction)
        for res in results.values():
            rows = [r for r in result_rows(res) if r.pair in PAIRS]
            corr += [[contraction, res.name, r.roi, r.pair, "" if r.r_s is None else r.r_s]
                     for r in rows]
            _drawn(drawn, contraction, res, rows, L0 + length(res.history.times))
    write_csv(folder / "claims.csv", ["contraction", "claim", "verdict", "measured", "values"],
              [[c["contraction"], c["claim"], c["verdict"], c["measured"],
                json.dumps({k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                            for k, v in c["values"].items()})] for c in claims])
    write_csv(folder / "correlations.csv", ["contraction", "profile", "roi", "pair", "r_s"], corr)
    if figure and drawn[0]:
        from analysis.figures.nonisometric import nonisometric_figure

        nonisometric_figure(*drawn, folder / "fig_nonisometric")
    write_json(folder / "study.json", {"contractions": CONTRACTIONS, "levels": list(levels),
                                       "profiles": [p.name for p in profiles]})
    return NonisometricStudy(folder, claims, failures, time.perf_counter() - t0)
