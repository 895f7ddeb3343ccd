"""``pennate reproduce`` and ``pennate report``: the main job, end to end.

The FE sweep of the profiles (resumable), the reduced model trained, cross-validated and timed
against it (``rom.training.pipeline.rom_stage``, resumable), the correlations, the claims, the
figures and the report, all under one output folder.
"""

from __future__ import annotations

import contextlib
import json
import logging
import time
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np

from analysis.figures.background import BackgroundFigures
from analysis.findings.accuracy import RomReport, compare, write_error_table, write_spearman_table
from analysis.findings.claims import all_claims, write_claims
from analysis.findings.correlations import correlation_table, write_correlations
from analysis.findings.results import Result, load_all, load_folder
from analysis.report.document import build_markdown, write_report
from fullfe.base import clock
from fullfe.base.clock import phase
from fullfe.base.config import config_hash
from fullfe.base.io import read_json, write_csv
from fullfe.base.layout import profile_folder, report_folder, rom_file, rom_folder
from fullfe.muscle.model import build_model
from fullfe.muscle.profiles import parse_profiles
from fullfe.runs.sweep import default_jobs, run_sweep, shutdown_pool
from rom.reduction.io import read_meta

log = logging.getLogger(__name__)

FIGURE_JOBS = 4
"""The most processes the paper's figures are drawn in (each loads the results itself)."""


def _rom_meta(path: Path) -> tuple[dict, int | None]:
    """The ROM file's metadata and its number of elements (the length of its weights)."""
    if not path.is_file():
        return {}, None
    try:
        meta = read_meta(path)
        with np.load(path) as f:
            n = int(f["weights"].shape[0]) if "weights" in f else meta.get("n_elements")
    except (OSError, ValueError, KeyError) as err:
        log.warning(f"  warning: cannot read the reduced model '{path}': {err}")
        return {}, None
    return meta, n


def rom_report(out: Path, fe: Mapping[str, Result], fe_hash: str, dest: Path,
               figures: bool = True) -> RomReport | None:
    """Compare ``out/rom`` (and ``out/rom/cv``) with the FE results; write
    ``dest/rom_errors.csv``, ``dest/rom_spearman.csv`` and Figs. 17-18. None without
    ``out/rom``."""
    base = rom_folder(out)
    if not base.is_dir():
        return None
    meta, n_elements = _rom_meta(rom_file(out))
    rom = load_folder(base, "rom")
    cv = load_folder(base / "cv", "rom")
    rep = compare(fe, rom, cv or None, meta, n_elements, read_json(base / "speed.json"), fe_hash)
    write_error_table(rep.errors, dest / "rom_errors.csv")
    write_spearman_table(rep.spearman, dest / "rom_spearman.csv")
    log.info(f"  reduced model: {len(rom)} profile(s), cross-validation: "
             f"{len(cv) if cv else 'not run'}")
    if figures and rom:
        from analysis.figures.reduced import rom_figures

        paths = rom_figures(fe, rom, cv or None, rep.errors, dest)
        rep = replace(rep, figures=[p for p in paths if p.suffix == ".png"])
    from analysis.report.trust import trust_section

    return replace(rep, trust=trust_section(out, dest, figures))


def _fe_metas(out: Path, names) -> list[dict]:
    return [m for m in (read_json(profile_folder(out, n) / "meta.json") for n in names) if m]


def _fe_config(metas: list[dict], cfg: dict) -> dict:
    """The configuration the FE results (their ``metas``) were computed with, not today's
    default ``cfg`` (that where they record none)."""
    recorded = [m["config"] for m in metas if "config" in m]
    return recorded[0] if recorded else cfg


def report(out: Path, cfg: dict, figures: bool = True, jobs: int | None = None,
           paper: BackgroundFigures | None = None) -> Path:
    """Analyse ``out/fe`` (and ``out/rom`` when there is one: :func:`rom_report`) and write
    ``out/report/``; returns the HTML path. ``jobs``: processes for the paper's figures (None:
    the usable CPUs, at most :data:`FIGURE_JOBS`); ``paper``: those figures already being
    drawn (in the background), collected here instead."""
    out = Path(out)
    dest = report_folder(out)
    results = load_all(out, "fe")
    metas = _fe_metas(out, results)
    cfg = _fe_config(metas, cfg)
    log.info(f"analysing {len(results)} profile(s) -> {dest}")
    with phase("report: correlations and claims"):
        corr = correlation_table(results.values())
        write_correlations(corr, dest / "correlations.csv")
        claims = all_claims(results)
        write_claims(claims, dest / "claims.json")
    paths = []
    if figures:
        from analysis.figures.paper import all_figures

        with phase("report: the paper's figures"):
            drawn = paper.result() if paper is not None else all_figures(
                results, build_model(cfg), dest, source=out,
                jobs=min(FIGURE_JOBS, jobs or default_jobs()))
            paths = [p for p in drawn if p.suffix == ".png"]
    fe_hash = next((m["config_hash"] for m in metas if "config_hash" in m), config_hash(cfg))
    with phase("report: the reduced model's tables, figures and trust"):
        rom = rom_report(out, results, fe_hash, dest, figures=figures)
    from analysis.report.infer import infer_section  # OUT/infer_study/, when that study ran here
    from analysis.report.nonisometric import nonisometric_section  # OUT/nonisometric/, likewise
    from analysis.report.study import study_section  # OUT/study/claims.csv, when a study ran here

    inferred = out / "infer_study"
    infer = infer_section(inferred, dest) if (inferred / "summary.csv").is_file() else None
    md = build_markdown(cfg, metas, json.loads((dest / "claims.json").read_text()), corr,
                        paths, rom, study_section(out, dest), infer,
                        nonisometric_section(out, dest))
    return write_report(dest, md)[1]


def _pcts(errors) -> str:
    if not isinstance(errors, Mapping) or not errors:
        return "—"
    return ", ".join(f"{q} {e:.2%}" if isinstance(e, int | float) else f"{q} —"
                     for q, e in errors.items())


def rom_headline(summary: Mapping | None) -> list[str]:
    """The reduced model's headline numbers from ``rom_stage``'s summary (any key missing)."""
    if not isinstance(summary, Mapping):
        return []
    out = [f"  reduced model, held-out worst errors: {_pcts(summary.get('held_out_worst'))}"]
    cv = summary.get("cv_worst")
    out.append(f"  cross-validation worst errors: {_pcts(cv) if cv else 'not run'}")
    speed = summary.get("speedup")
    if isinstance(speed, int | float):
        out.append(f"  online speed-up over the FE: {speed:,.0f}x")
    return out


def reproduce(out: Path, cfg: dict, profiles: str = "all", jobs: int | None = None,
              figures: bool = True, rom: bool = True, cv: bool = True) -> int:
    """The whole pipeline; returns the exit status (1 if a profile failed). ``rom=False``
    skips the reduced model; ``cv=False`` its leave-one-out cross-validation. Progress goes
    to the log (stderr); the verdicts and headline numbers to stdout."""
    t0 = time.perf_counter()
    out = Path(out)
    clock.reset()
    with phase("FE sweep"):
        failures = run_sweep(parse_profiles(profiles, float(cfg["time"]["duration"])), cfg,
                             out, jobs=jobs)
    summary, paper = None, None
    if rom and failures:
        log.warning(f"skipping the reduced model: {len(failures)} FE profile(s) failed")
    elif rom:
        from rom.training.pipeline import (
            rom_stage,  # imported only when the reduced model is wanted
        )

        if figures:  # drawn from the FE results while the reduced model trains
            paper = BackgroundFigures(out, _fe_config(_fe_metas(out, load_all(out, "fe")), cfg),
                                      report_folder(out))
    try:
        if rom and not failures:
            summary = rom_stage(out, cfg, cv=cv, jobs=jobs,
                                quiet=paper.paused if paper else contextlib.nullcontext)
        shutdown_pool()  # the FE runs are done: the warm workers' models go
        html = report(out, cfg, figures=figures, jobs=jobs, paper=paper)
    finally:
        if paper is not None:
            paper.close()
    claims = json.loads((report_folder(out) / "claims.json").read_text())
    total = time.perf_counter() - t0
    phases = clock.table(total)
    write_csv(report_folder(out) / "timings.csv", ["phase", "seconds", "share"],
              [(n, f"{s:.1f}", f"{share:.3f}") for n, s, share in phases])
    print(f"done in {total:.0f} s. Report: {html}")
    print("where the time went (report/timings.csv):")
    for name, s, share in phases:
        print(f"  {name:<56} {s:>7.0f} s {share:>5.0%}")
    for c in claims:
        print(f"  claim {c['number']}: {c['verdict']}")
    for line in rom_headline(summary):
        print(line)
    return 1 if failures else 0
