"""The report's section on the robustness study (``OUT/study/claims.csv``, written by
``pennate study choices``): per claim, in how many variants it holds and which [choice]
changes its verdict or the checks it passes; per variant, every verdict; the study's figure.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from analysis.figures.study import VERDICTS, changes, verdict_table
from fullfe.base.io import read_csv, read_json

REFERENCE = "default"


def robustness(table: dict) -> list[dict]:
    """Per claim: the reference verdict, the count of each verdict, and the variants in
    which the verdict (``verdict``) or only the passing checks (``checks``) differ."""
    flips = changes(table, REFERENCE)
    out = []
    for n in table["claims"]:
        verdicts = [table["cell"].get((lab, n), ("not scored",))[0] for lab in table["labels"]]
        out.append({"claim": n,
                    "reference": table["cell"].get((REFERENCE, n), ("—",))[0],
                    "counts": {v: verdicts.count(v) for v in VERDICTS if v in verdicts},
                    "verdict": [lab for lab in table["labels"] if flips.get((lab, n)) ==
                                "verdict"],
                    "checks": [lab for lab in table["labels"] if flips.get((lab, n)) ==
                               "checks"]})
    return out


def summary_lines(table: dict) -> list[str]:
    """One line per claim, for the terminal."""
    lines = []
    for r in robustness(table):
        counts = ", ".join(f"{v} in {k}" for v, k in r["counts"].items())
        moved = "; ".join(f"{lab} -> {table['cell'][(lab, r['claim'])][0]}"
                          for lab in r["verdict"]) or "none"
        lines.append(f"  claim {r['claim']}: default {r['reference']}; {counts} of "
                     f"{len(table['labels'])} variants; verdict changed by: {moved}")
    return lines


def _claim_rows(table: dict) -> list[str]:
    md = ["| claim | default | variants: verdicts | verdict changed by | same verdict, other "
          "checks pass with |", "|---|---|---|---|---|"]
    for r in robustness(table):
        counts = ", ".join(f"{v} {k}" for v, k in r["counts"].items())
        moved = "; ".join(f"{lab} (**{table['cell'][(lab, r['claim'])][0]}**)"
                          for lab in r["verdict"]) or "— (robust)"
        md.append(f"| {r['claim']} | {r['reference']} | {counts} | {moved} | "
                  f"{'; '.join(r['checks']) or '—'} |")
    return [*md, ""]


def _variant_rows(table: dict) -> list[str]:
    claims = table["claims"]
    md = ["| variant | " + " | ".join(f"claim {n}" for n in claims) + " |",
          "|---|" + "---|" * len(claims)]
    for lab in table["labels"]:
        cells = [table["cell"].get((lab, n), ("not scored", "", "")) for n in claims]
        md.append(f"| {lab} | " + " | ".join(f"{v} ({p})" if p else v for v, p, _ in cells)
                  + " |")
    return [*md, ""]


def study_section(out: Path, dest: Path) -> list[str] | None:
    """The section's Markdown lines (after its heading), or None without a study; copies the
    study's figure into ``dest`` (the report's folder, where the HTML finds its images)."""
    root = Path(out) / "study"
    if not (root / "claims.csv").is_file():
        return None
    header, rows = read_csv(root / "claims.csv")
    table = verdict_table(header, rows)
    meta = read_json(root / "study.json") or {}
    md = [f"{len(table['labels'])} variants of the [choice]s the paper does not report "
          f"(design `{meta.get('design', '?')}`: {', '.join(meta.get('vary', [])) or '?'}), "
          f"each run over {len(meta.get('profiles', [])) or 'the'} profiles and scored with "
          "the five claims as in section 2 (`pennate study choices`; every row: "
          "`study/claims.csv`). A claim whose verdict is the same in every variant is robust "
          "to these choices; the checks passed are in brackets.", "", *_claim_rows(table),
          *_variant_rows(table)]
    fig = root / "fig_study.png"
    if fig.is_file():
        Path(dest).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(fig, Path(dest) / fig.name)
        md += [f"![{fig.stem}]({fig.name})", ""]
    return md
