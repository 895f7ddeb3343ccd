"""``pennate study choices``: how robust the paper's five findings are to the [choice]s.

The paper does not report its geometry and several constants; the model fixes them as
[choice]s (``fullfe/MODEL.md``). The study runs the fifteen profiles for each variant of a
design over some of them (:mod:`analysis.studies.design`), scores each variant with the five
claims (:func:`analysis.findings.claims.all_claims`) and says which claim holds in how many variants
and which choice changes it.

Layout under ``DIR/study/``: ``<hash>/`` per variant (``<hash>`` its configuration hash, so
that variants never share results and a rerun resumes where it stopped): ``variant.json``,
``fe/<profile>/`` (the sweep's files; the time series and lines only, unless ``outputs`` asks
for more), ``score.json`` (its claims); and for the study ``claims.csv`` (one row per variant
and claim), ``study.json`` (design, variants, wall time) and ``fig_study.png``/``.pdf``.
All the variants' profiles go to one pool of workers (local processes or a Dask cluster), so
that workers start and load the compiled kernels once, not once per variant.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from analysis.studies.design import DEFAULT_VARY, Variant, check_variants, design, parse_vary
from fullfe.base.io import atomic_path, read_json, write_csv, write_json
from fullfe.base.layout import fe_folder, profile_folder
from fullfe.base.progress import Progress
from fullfe.base.staging import remove_stale_staging
from fullfe.muscle.profiles import Profile, parse_profiles
from fullfe.runs.sweep import pending, result_line, run_tasks, write_summary
from fullfe.runs.task import Task

log = logging.getLogger(__name__)

STUDY_OUTPUTS = ("lines",)
"""What scoring needs besides the time series: the lines (claim 2). No snapshots, no VTU."""
NOT_SCORED = "not scored"


@dataclass(frozen=True)
class Study:
    """A finished (or partly finished) study: its variants, each one's claims (None when a
    profile failed), the failures, the files written and the wall time."""

    variants: list[Variant]
    scores: dict[str, list[dict] | None]
    failures: list[dict]
    files: list[Path]
    wall_s: float


def variant_folder(root: Path, v: Variant) -> Path:
    return Path(root) / v.hash


def variant_tasks(variants: list[Variant], profiles: list[Profile], root: Path,
                  outputs) -> tuple[list[Task], dict[str, str]]:
    """The profiles still to run of every variant (in variant order) and, per task's
    output folder, the variant's label."""
    tasks, labels = [], {}
    for v in variants:
        folder = variant_folder(root, v)
        write_json(folder / "variant.json", {"hash": v.hash, "label": v.label,
                                             "settings": v.settings})
        remove_stale_staging(fe_folder(folder))
        todo, _ = pending(profiles, v.cfg, folder, outputs)
        tasks += [Task(v.cfg, p, str(folder), outputs) for p in todo]
        labels[str(folder)] = v.label
    return tasks, labels


def run_variants(variants: list[Variant], profiles: list[Profile], root: Path,
                 jobs: int | None, scheduler: str | None, outputs) -> tuple[list[dict], list[Task]]:
    """Run every variant's missing profiles on one pool; returns the failures (each tagged
    with its variant) and the tasks that ran."""
    tasks, labels = variant_tasks(variants, profiles, root, outputs)
    log.info(f"study: {len(variants)} variant(s) x {len(profiles)} profile(s): "
             f"{len(variants) * len(profiles) - len(tasks)} complete, {len(tasks)} to run")
    failures = []
    with Progress(len(tasks), "study", unit="profile") as bar:
        for task, res in run_tasks(tasks, jobs, scheduler, f"-> {Path(root)}"):
            if "failed" in res:
                failures.append({**res, "variant": labels[task.out]})
            bar.advance(f"[{labels[task.out]}] {result_line(res)}")
    for folder in {t.out for t in tasks}:
        write_summary(Path(folder))
    return failures, tasks


def score_variant(folder: Path, v: Variant, profiles: list[Profile], rescore: bool
                  ) -> list[dict] | None:
    """The five claims on the variant's results (cached in ``score.json``), or None while a
    profile is missing (failed)."""
    from analysis.findings.claims import all_claims
    from analysis.findings.results import load_result

    names = [p.name for p in profiles]
    key = {"hash": v.hash, "profiles": names, "scoring": scoring_version()}
    cached = read_json(folder / "score.json")
    if not rescore and cached and all(cached.get(k) == x for k, x in key.items()):
        return cached["claims"]
    todo, _ = pending(profiles, v.cfg, folder)
    if todo:
        return None
    results = {n: load_result(profile_folder(folder, n), "fe") for n in names}
    claims = [json.loads(json.dumps(asdict(c), default=_plain)) for c in all_claims(results)]
    with atomic_path(folder / "score.json") as tmp:  # not write_json: keep the checks' order
        tmp.write_text(json.dumps({**key, "claims": claims}))
    return claims


def scoring_version() -> str:
    """A hash of the scoring code (claims, correlations, results loader): a cached score of
    older code is not reused."""
    import hashlib

    from analysis.findings import claims, correlations, results

    blob = b"".join(Path(m.__file__).read_bytes() for m in (claims, correlations, results))
    return hashlib.sha256(blob).hexdigest()[:16]


def _plain(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


CSV_COLUMNS = ("variant", "label", "claim", "verdict", "passed", "checks", "measured", "why")


def claim_rows(variants: list[Variant], scores: dict[str, list[dict] | None]
               ) -> tuple[list[str], list[list]]:
    """``claims.csv``: one row per variant and claim with the variant's value of every
    varied key, the verdict, the checks passed (``P``/``F`` per check, in the claim's order)
    and the measured numbers (JSON)."""
    keys = list(dict.fromkeys(k for v in variants for k in v.settings))
    header = [*CSV_COLUMNS[:2], *keys, *CSV_COLUMNS[2:]]
    rows = []
    for v in variants:
        settings = [v.settings.get(k, _base(v.cfg, k)) for k in keys]
        claims = scores.get(v.hash)
        if claims is None:
            rows += [[v.hash, v.label, *settings, n, NOT_SCORED, "", "", "", "a profile failed"]
                     for n in range(1, 6)]
            continue
        for c in claims:
            checks = list(c["checks"].values())
            rows.append([v.hash, v.label, *settings, c["number"], c["verdict"],
                         f"{sum(checks)}/{len(checks)}", "".join("P" if x else "F" for x in checks),
                         json.dumps(c["values"], sort_keys=True), c["why"]])
    return header, rows


def _base(cfg: dict, key: str):
    table, _, name = key.partition(".")
    return cfg[table][name]


def run_study(out: Path, base: dict, vary: list[str] | None = None, design_spec: str = "oat",
              jobs: int | None = None, scheduler: str | None = None, profiles: str = "all",
              outputs=STUDY_OUTPUTS, seed: int = 0, figure: bool = True) -> Study:
    """Check every variant, run what is missing, score, write ``claims.csv`` and the figure.

    ``vary``: ``KEY=V1,V2,...`` strings (default :data:`~analysis.studies.design.DEFAULT_VARY`);
    ``design_spec``: ``'oat'`` or ``'lhs:N'``. A bad key or value raises ``ValueError``
    before anything runs."""
    from fullfe.runs.run import OPTIONAL_OUTPUTS, check_outputs

    t0 = time.perf_counter()
    outputs = check_outputs(("lines", *(OPTIONAL_OUTPUTS if outputs is None else outputs)))
    variants = design(base, parse_vary(vary or DEFAULT_VARY), design_spec, seed)
    check_variants(variants)
    profs = parse_profiles(profiles, float(base["time"]["duration"]))
    root = Path(out) / "study"
    failures, ran = run_variants(variants, profs, root, jobs, scheduler, outputs)
    fe_wall = time.perf_counter() - t0
    rerun = {t.out for t in ran}
    scores = {v.hash: score_variant(variant_folder(root, v), v, profs,
                                    str(variant_folder(root, v)) in rerun) for v in variants}
    header, rows = claim_rows(variants, scores)
    write_csv(root / "claims.csv", header, rows)
    files = [root / "claims.csv"]
    if figure:
        from analysis.figures.study import study_figure

        files += study_figure(header, rows, root / "fig_study")
    wall = time.perf_counter() - t0
    write_json(root / "study.json", {
        "design": design_spec, "vary": list(vary or DEFAULT_VARY), "seed": seed,
        "profiles": [p.name for p in profs], "outputs": list(outputs), "jobs": jobs,
        "scheduler": scheduler, "variants": [{"hash": v.hash, "label": v.label}
                                             for v in variants],
        "profiles_run": len(ran), "fe_wall_s": fe_wall, "wall_s": wall})
    return Study(variants, scores, failures, files, wall)
