"""The readable report: ``OUT/report/report.md`` and a self-contained ``OUT/report/index.html``
(figures embedded), built from the FE results, their correlations, the claims and the figures.

It opens with a one-screen summary (the findings and their verdicts, the headline figure, the
reduced model's accuracy and speed); then 1. the runs; 2. the paper's findings tested; 3.
correlations and figures; 4. the reduced model against the FE (when a ROM exists); 5. the
robustness study of the [choice]s (when ``pennate study choices`` wrote ``OUT/study/``); 6.
force inference from measurements (when ``pennate study infer`` wrote ``OUT/infer_study/``);
and an
appendix with every parameter ([choice]s flagged, read from the shipped TOML's comments, so
the report cannot drift from the configuration). The HTML is rendered by markdown-it-py.
"""

from __future__ import annotations

import base64
import re
from importlib import resources
from pathlib import Path

from analysis.findings.accuracy import (
    SETS,
    SPEARMAN_TOL,
    ErrorRow,
    RomReport,
    agreement,
    quantity_summary,
)
from analysis.findings.correlations import CorrelationRow
from fullfe import __version__
from fullfe.base.config import config_hash
from fullfe.base.io import atomic_path
from rom.estimate.errors import TARGETS


def parameter_rows(cfg: dict) -> list[tuple[str, str, bool, str]]:
    """(name, value, is a [choice], comment) for every constant, from the shipped TOML."""
    text = resources.files("fullfe.data").joinpath("default.toml").read_text()
    comments, sections, section = {}, {}, ""
    for line in text.splitlines():
        if m := re.match(r"\[(\w+)\]\s*(?:#\s*(.*))?$", line.strip()):
            section = m.group(1)
            sections[section] = m.group(2) or ""
        elif m := re.match(r"(\w+)\s*=\s*[^#]*#\s*(.*)$", line.strip()):
            comments[f"{section}.{m.group(1)}"] = m.group(2)
    rows = []
    for sec, table in cfg.items():
        for key, value in table.items():
            note = comments.get(f"{sec}.{key}", sections.get(sec, ""))
            own = comments.get(f"{sec}.{key}", "")  # a key's own "paper" overrides its table's
            choice = "[choice]" in note or ("[choice]" in sections.get(sec, "")
                                            and "paper" not in own)
            note = re.sub(r"\s*\[choice\]", "", note).strip()
            rows.append((f"{sec}.{key}", str(value), choice, note))
    return rows


def _correlation_summary(rows: list[CorrelationRow]) -> list[str]:
    """Mean r_s per pair and RoI over the profiles (flagged rows counted apart)."""
    table: dict[tuple[str, str], list[float]] = {}
    flagged = 0
    for r in rows:
        if r.r_s is None:
            flagged += 1
            continue
        table.setdefault((r.pair, r.roi), []).append(r.r_s)
    pairs = sorted({p for p, _ in table})
    rois = sorted({roi for _, roi in table})
    out = ["| pair | " + " | ".join(rois) + " |", "|---|" + "---|" * len(rois)]
    for p in pairs:
        vals = [table.get((p, roi), []) for roi in rois]
        out.append(f"| {p} | " + " | ".join(
            f"{sum(v) / len(v):+.2f} (min {min(v):+.2f})" if v else "—" for v in vals) + " |")
    out.append("")
    out.append(f"Mean (and smallest) Spearman r_s over the profiles, samples t > 0; "
               f"{flagged} undefined (constant series) not counted.")
    return out


SINGULAR_AT = (1, 5, 10, 20, 30, 40, 60)
MAX_LISTED = 30  # Spearman disagreements listed in the report (all are in rom_spearman.csv)


def _cell(text: str) -> str:
    """A table cell: a literal '|' escaped (``to_html`` and GFM both read ``\\|``)."""
    return str(text).replace("|", "\\|")


def _rom_model_rows(rep: RomReport) -> list[str]:
    """Training set, held-out profiles, modes, cubature points, residual, singular values."""
    m = rep.meta
    train = list(m.get("training_profiles", []))
    held = [r.profile for r in rep.errors
            if r.set == "rom" and r.quantity == "force" and r.held_out]
    modes = m.get("n_modes", m.get("modes", "—"))
    sampled = m.get("n_points", "—")
    if isinstance(sampled, int) and rep.n_elements:
        sampled = (f"{sampled} of {4 * rep.n_elements} ({sampled / (4 * rep.n_elements):.0%}), "
                   f"in {m.get('cubature_elements', '—')} elements")
    residual = m.get("cubature_residual")
    sv = [float(v) for v in m.get("singular_values", [])]
    decay = "—" if not sv or sv[0] <= 0 else f"σ_1 = {sv[0]:.3g}; σ_k/σ_1 for k = " + ", ".join(
        f"{k}: {sv[k - 1] / sv[0]:.1e}" for k in SINGULAR_AT[1:] if k <= len(sv))
    hash_ = m.get("config_hash", "—")
    same = "same as the FE results'" if hash_ == rep.fe_hash else \
        f"**differs from the FE results' ({rep.fe_hash})**"
    env = m.get("envelope") or {}
    rows = [("training profiles", f"{', '.join(train) or '—'} ({len(train)})"),
            ("held-out profiles", ", ".join(held) or "none"),
            ("POD modes", modes), ("Gauss points of the empirical cubature", sampled),
            ("cubature training residual", "—" if residual is None else
             f"{residual:.2e} (tolerance "
             f"{_number((m.get('settings') or {}).get('cubature_rtol'), '.0e')})"),
            ("singular-value decay", decay),
            ("configuration", f"{hash_} ({same})" if hash_ != "—" else "—"),
            ("training envelope", ", ".join(f"{k} ≤ {v:.3g}" for k, v in env.items()) or "—")]
    return ["| reduced model | value |", "|---|---|",
            *(f"| {k} | {_cell(v)} |" for k, v in rows), ""]


def _error_cell(r: ErrorRow) -> str:
    text = f"{r.error:.2%}" + (f"\u00a0({r.worst_roi})" if r.worst_roi else "")  # no wrap
    return text if r.ok else f"**{text}**"


def _profile_error_rows(rows: list[ErrorRow], set_name: str, training: bool) -> list[str]:
    """One row per profile: the worst error of each quantity (RoI), within the targets?"""
    mine = [r for r in rows if r.set == set_name]
    qs = list(dict.fromkeys(r.quantity for r in mine))
    head = "| profile | " + ("in training | " if training else "") + " | ".join(
        qs) + " | within targets |"
    out = [head, "|---|" + ("---|" if training else "") + "---|" * len(qs) + "---|"]
    for name in dict.fromkeys(r.profile for r in mine):
        prof = {r.quantity: r for r in mine if r.profile == name}
        held = prof[qs[0]].held_out
        role = "—" if held is None else ("**held out**" if held else "yes")
        bad = [f"{q}{' at ' + r.worst_roi if r.worst_roi else ''} {r.error:.2%} > "
               f"{r.target:.0%}" for q, r in prof.items() if not r.ok]
        out.append(f"| {name} | " + (f"{role} | " if training else "")
                   + " | ".join(_error_cell(prof[q]) for q in qs)
                   + f" | {'yes' if not bad else 'no: ' + ', '.join(bad)} |")
    return [*out, ""]


def _quantity_rows(rows: list[ErrorRow], set_name: str) -> list[str]:
    """Per quantity: target, the largest error over the profiles (where), how many within."""
    out = ["| quantity | target | largest error (profile, RoI) | profiles within target |",
           "|---|---|---|---|"]
    for q, s in quantity_summary(rows, set_name).items():
        where = s["profile"] + (f", {s['roi']}" if s["roi"] else "")
        out.append(f"| {q} | {s['target']:.0%} | {s['max']:.2%} ({where}) | "
                   f"{s['within']} of {s['n']} |")
    return [*out, ""]


def _spearman_rows(rep: RomReport) -> list[str]:
    sets = [s for s in SETS if any(r.set == s for r in rep.spearman)]
    out = [f"| set | (profile, RoI, pair) compared | within Δr_s ≤ {SPEARMAN_TOL} |",
           "|---|---|---|"]
    for s in sets:
        good, n = agreement(rep.spearman, s)
        out.append(f"| {SETS[s]} | {n} | {good} ({good / n:.1%}) |")
    out += ["", "Two undefined r_s (a constant series in both) with the same flag count as "
            "agreeing. Where they differ (all rows: `rom_spearman.csv`):", ""]
    others = [r for r in rep.spearman if not r.ok]
    if not others:
        return [*out, "none.", ""]
    out += ["| set | profile | RoI | pair | r_s FE | r_s ROM | Δr_s | why |",
            "|---|---|---|---|---|---|---|---|"]
    for r in others[:MAX_LISTED]:
        fe, rom = ("—" if v is None else f"{v:+.3f}" for v in (r.r_s_fe, r.r_s_rom))
        out.append(f"| {r.set} | {r.profile} | {r.roi} | {r.pair} | {fe} | {rom} | "
                   f"{_number(r.delta, '.3f')} | {_cell(r.why)} |")
    if len(others) > MAX_LISTED:
        out += ["", f"... and {len(others) - MAX_LISTED} more in `rom_spearman.csv`."]
    return [*out, "", "A Spearman r_s compares ranks: where a series is nearly flat, or the "
            "reduced model's deviation is a fair part of the series' range, a deviation well "
            "within the error targets can still reorder the ranks.", ""]


def _number(v, fmt: str) -> str:
    return format(v, fmt) if isinstance(v, int | float) else "—"


def _speed_rows(speed: dict | None) -> list[str]:
    if not speed:
        return ["No speed measurement in this run (`rom/speed.json` absent).", ""]
    s = speed
    return ["| profile timed | FE (s, serial) | reduced model online (s, best of several) | "
            "speed-up | first call incl. compilation (s) | batch of profiles | "
            "batch (s/profile) |", "|---|---|---|---|---|---|---|",
            f"| {s.get('profile', '—')} | {_number(s.get('fe_s'), '.3g')} | "
            f"{_number(s.get('rom_s'), '.3g')} | {_number(s.get('speedup'), ',.0f')}× | "
            f"{_number(s.get('compile_s'), '.3g')} | {s.get('batch_profiles', '—')} | "
            f"{_number(s.get('batch_s_per_profile'), '.3g')} |", "",
            "Both measured in this run on this machine: the FE's wall time of the profile run "
            "serially, the reduced model's online time after compilation.", ""]


def _of_target(ratio: float) -> str:
    return f"{ratio:.1f} times the target" if ratio >= 1 else f"{ratio:.0%} of the target"


def _worst_paragraphs(rep: RomReport) -> list[str]:
    out = []
    for w in rep.worst:
        where = f" at RoI {w.roi}" if w.roi else ""
        role = {True: "a held-out profile", False: "a training profile"}.get(w.held_out, "")
        out += [f"**{SETS[w.set].capitalize()}:** the largest error relative to its target is "
                f"{w.quantity}{where} of {w.profile}{f' ({role})' if role else ''}: "
                f"{w.error:.2%} against {w.target:.0%} ({_of_target(w.error / w.target)})."
                " Why: " + "; ".join(w.reasons) + ".", ""]
    return out or ["No profile compared.", ""]


def rom_section(rep: RomReport) -> list[str]:
    """Section 4's Markdown lines (after its heading)."""
    md = ["### 4.1 The reduced model", "", *_rom_model_rows(rep)]
    if not rep.errors:
        return [*md, "No reduced-model predictions of the profiles in this folder "
                "(`rom/<profile>/timeseries.csv`): nothing to compare.", ""]
    if rep.unpaired:
        md += [f"Not compared (no FE result): {', '.join(rep.unpaired)}.", ""]
    md += ["### 4.2 Errors of the reduced model", "",
           "Error: max over time of |ROM − FE| divided by max |FE| of the same output, for a "
           "quantity the worst of the RoIs A-E (in brackets). Targets: force 1 %, p 5 %, e1, "
           "gmax, evol 2 %; **bold** is over its target. All rows: `rom_errors.csv`.", "",
           *_quantity_rows(rep.errors, "rom"), "Per profile:", "",
           *_profile_error_rows(rep.errors, "rom", True),
           "### 4.3 Cross-validation (leave one out)", ""]
    if rep.cv_run:
        md += ["Each profile predicted by a reduced model not trained on it: fitted on all "
               "the other profiles and the greedy's what-if histories, with the default "
               "settings (the error model is not refitted).", "",
               *_quantity_rows(rep.errors, "cv"),
               "Per profile:", "", *_profile_error_rows(rep.errors, "cv", False)]
    else:
        md += ["Cross-validation was not run in this output folder (no `rom/cv/`).", ""]
    md += ["### 4.4 Spearman correlations, reduced model against FE", "",
           *_spearman_rows(rep), "### 4.5 Online speed", "", *_speed_rows(rep.speed),
           "### 4.6 Where the reduced model is worst, and why", "", *_worst_paragraphs(rep)]
    for f in rep.figures:
        md += [f"![{f.stem}]({f.name})", ""]
    return [*md, *rep.trust]


def _summary_rows(claims: list[dict], rom: RomReport | None, figures: list[Path]) -> list[str]:
    """The one-screen summary: the findings and their verdicts, the headline figure, the
    reduced model's accuracy and speed."""
    md = ["## Summary", "", "| # | the paper's finding | verdict on these results |",
          "|---|---|---|"]
    for c in claims:
        md.append(f"| {c['number']} | {_cell(c['claim'])} | **{c['verdict']}** |")
    md += ["", "Each verdict's numbers: section 2.", ""]
    head = [f for f in figures if f.stem == "fig00"]
    if head:
        md += [f"![{head[0].stem}]({head[0].name})", ""]
    if rom is not None and rom.errors:
        md += _rom_headline(rom)
    return md


def _rom_headline(rom: RomReport) -> list[str]:
    out = ["| reduced model | " + " | ".join(TARGETS) + " | within targets |",
           "|---|" + "---|" * (len(TARGETS) + 1)]
    for set_name in SETS:
        summ = quantity_summary(rom.errors, set_name)
        if not summ:
            continue
        within = min(v["within"] for v in summ.values())
        n = max(v["n"] for v in summ.values())
        out.append(f"| {SETS[set_name]}, worst | "
                   + " | ".join(f"{summ[q]['max']:.2%}" for q in TARGETS if q in summ)
                   + f" | {within} of {n} profiles |")
    out.append("| target | " + " | ".join(f"{t:.0%}" for t in TARGETS.values()) + " | |")
    speed = (rom.speed or {}).get("speedup")
    line = "" if not isinstance(speed, int | float) else (
        f"Online it answers one profile {speed:,.0f}× faster than the FE (section 4.5). ")
    return [*out, "", line + "Details: section 4.", ""]


def _runs_rows(summary: list[dict]) -> list[str]:
    md = ["| profile | force at t = 1 (N) | t95 (s) | Newton iterations | sub-steps |",
          "|---|---|---|---|---|"]
    for s in summary:
        md.append(f"| {s['profile']['name']} | {s['force_t1']:.4f} | {s['t95']:.2f} | "
                  f"{s['newton_iterations']} | {s['substeps']} |")
    return [*md, ""]


def _parameter_appendix(cfg: dict) -> list[str]:
    md = ["## Appendix A. The model and its parameters", "",
          "Every constant of this run; **[choice]** marks what the paper leaves out (reasons "
          "and sources: `fullfe/MODEL.md`). Mesh and time-step convergence: `fullfe/ENGINE.md`'s "
          "*Verification* (`python -m fullfe.verification.convergence`).", "",
          "| parameter | value | note |", "|---|---|---|"]
    for name, value, choice, note in parameter_rows(cfg):
        md.append(f"| {name} | {_cell(value)} | {'**[choice]** ' if choice else ''}"
                  f"{_cell(note)} |")
    return [*md, ""]


def build_markdown(cfg: dict, summary: list[dict], claims: list[dict],
                   corr: list[CorrelationRow], figures: list[Path],
                   rom: RomReport | None = None, study: list[str] | None = None,
                   infer: list[str] | None = None,
                   nonisometric: list[str] | None = None) -> str:
    """The report's Markdown: a one-screen summary, then the runs, the findings, the
    correlations, the reduced model (``rom``: None when none was trained), the robustness
    study (``study``: its lines, :func:`analysis.report.study.study_section`; None when there
    is none), the force-inference study (``infer``: :func:`analysis.report.infer.infer_section`;
    None when there is none), the contractions beyond isometric (``nonisometric``:
    :func:`analysis.report.nonisometric.nonisometric_section`; None without that study) and,
    in an appendix, every parameter."""
    md = [f"# pennate report (version {__version__}, configuration {config_hash(cfg)})", "",
          *_summary_rows(claims, rom, figures), "## 1. The runs", "", *_runs_rows(summary),
          "## 2. The paper's findings, tested on these results", ""]
    for c in claims:
        md += [f"**Claim {c['number']} — {c['verdict']}.** {c['claim']}", "",
               f"*Measured:* {c['measured']}", "", f"*Why:* {c['why']}", ""]
    md += ["## 3. Correlations", "", *_correlation_summary(corr), "",
           "The full table is `correlations.csv` (profile, source, RoI, pair, r_s, p-value, n, "
           "flag).", ""]
    for f in figures:
        if f.stem != "fig00":
            md += [f"![{f.stem}]({f.name})", ""]
    md += ["## 4. The reduced model against the FE", ""]
    if rom is not None:
        md += rom_section(rom)
    else:
        md += ["No reduced model in this output folder (no `rom/`): run `pennate reproduce` "
               "(or `pennate rom train`) to add the comparison.", ""]
    if study is not None:
        md += ["## 5. Robustness of the findings to the [choice]s", "", *study]
    if infer is not None:
        md += ["## 6. Force from what can be measured", "", *infer]
    if nonisometric is not None:
        md += ["## 7. Beyond isometric: shortening, lengthening, work loops", "", *nonisometric]
    return "\n".join([*md, *_parameter_appendix(cfg)])


def _markdown_it():
    from markdown_it import MarkdownIt

    return MarkdownIt("commonmark", {"html": False}).enable("table")


def to_html(md: str, folder: Path) -> str:
    """Self-contained HTML of the report's Markdown (markdown-it-py, CommonMark with tables);
    every image is embedded as a data URI, read from ``folder``."""
    parser = _markdown_it()
    tokens = parser.parse(md)
    for tok in tokens:
        for child in tok.children or []:
            if child.type == "image":
                src = folder / child.attrGet("src")
                data = base64.b64encode(src.read_bytes()).decode()
                child.attrSet("src", f"data:image/png;base64,{data}")
    body = parser.renderer.render(tokens, parser.options, {})
    style = ("body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}"
             "table{border-collapse:collapse;font-size:90%}td,th{border:1px solid #bbb;"
             "padding:2px 6px}img{max-width:100%}")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>pennate report</title>"
            f"<style>{style}</style></head><body>{body}</body></html>\n")


def write_report(folder: Path, md: str) -> tuple[Path, Path]:
    folder = Path(folder)
    with atomic_path(folder / "report.md") as tmp:
        tmp.write_text(md)
    with atomic_path(folder / "index.html") as tmp:
        tmp.write_text(to_html(md, folder))
    return folder / "report.md", folder / "index.html"
