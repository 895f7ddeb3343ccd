"""The report's section on force inference (``OUT/infer_study/``, written by ``pennate study
infer``): per sensor set and noise level the force error of the physics-based estimate and
of the ridge baseline, the band's coverage, the figure, and the conclusion in numbers."""

from __future__ import annotations

import shutil
from pathlib import Path

from fullfe.base.io import read_csv

FIGURE = "infer_study.png"


def read_summary(folder: Path, name: str = "summary.csv") -> list[dict]:
    """``summary.csv`` (or ``name``) as dicts (numbers as floats, blanks as None)."""
    header, rows = read_csv(Path(folder) / name)
    out = []
    for r in rows:
        d = dict(zip(header, r, strict=True))
        for k in header[3:]:
            d[k] = float(d[k]) if d[k] != "" else None
        out.append(d)
    return out


def _cell(rows, sensors, noise, method):
    return next((r for r in rows if (r["sensors"], r["noise"], r["method"]) ==
                 (sensors, noise, method)), None)


def where_rows(roi: list[dict]) -> list[str]:
    """The table of one sensor at each RoI (the fifteen, low noise): median (p90) errors."""
    rois = sorted({r["sensors"].split(" at ")[1] for r in roi})
    md = ["Where to measure: one sensor at each RoI, the fifteen Table-4 profiles, low noise "
          "(median error, in brackets the 90th percentile):", "",
          "| sensor | " + " | ".join(f"RoI {r}" for r in rois) + " |",
          "|---|" + "---|" * len(rois)]
    for q in dict.fromkeys(r["sensors"].split(" at ")[0] for r in roi):
        for m in ("physics", "baseline"):
            cells = [_cell(roi, f"{q} at {r}", "low", m) for r in rois]
            md.append(f"| {q}, {m} | " + " | ".join(
                f"{c['median']:.1%} ({c['p90']:.1%})" if c else "—" for c in cells) + " |")
    return [*md, ""]


def best_roi(roi: list[dict], q: str) -> tuple[str, dict] | None:
    """The RoI where one sensor of quantity ``q`` estimates the force best (physics)."""
    cells = [(r["sensors"].split(" at ")[1], r) for r in roi
             if r["method"] == "physics" and r["sensors"].startswith(f"{q} at ")]
    return min(cells, key=lambda c: c[1]["median"]) if cells else None


def conclusion(rows: list[dict], roi: list[dict] | None = None) -> str:
    """One paragraph: which measurement estimates the force best, by how much, and where."""
    levels = list(dict.fromkeys(r["noise"] for r in rows))
    sets = list(dict.fromkeys(r["sensors"] for r in rows))
    low = levels[0]
    phys = {s: _cell(rows, s, low, "physics") for s in sets}
    rank = sorted(sets, key=lambda s: phys[s]["median"])
    best, worst = rank[0], rank[-1]
    base = _cell(rows, best, low, "baseline")
    strains = [s for s in sets if "p" not in s.split()]
    press = [s for s in sets if s.startswith("p")]
    bs = min(strains, key=lambda s: phys[s]["median"]) if strains else best
    bp = min(press, key=lambda s: phys[s]["median"]) if press else worst
    f = lambda r: f"{r['median']:.1%} (90 % of profiles within {r['p90']:.1%})"  # noqa: E731
    text = (f"At the {low} noise level, **{best}** estimates the force best: its median "
            f"error is {f(phys[best])} of the peak force. The ridge baseline with the same data "
            f"reaches {f(base)}. {bs} alone gives {f(phys[bs])}; pressure alone ({bp}) "
            f"gives {f(phys[bp])}; the weakest set is {worst}, at {f(phys[worst])}.")
    t4, val = phys[best]["median_table4"], phys[best]["median_validation"]
    if t4 is not None and val is not None:
        bt4, bval = base["median_table4"], base["median_validation"]
        text += (f" Where matters: with {best}, the median error is {t4:.1%} on the Table-4 "
                 f"ramps (baseline {bt4:.1%}) and {val:.1%} on the validation histories, "
                 f"where the activation also falls, pulses or steps (baseline {bval:.1%}).")
        if bval < val:
            text += (" There the baseline does better: the fitted activation has 12 B-spline "
                     "coefficients, about 0.1 s apart, and cannot follow faster changes; the "
                     "baseline maps the data instant by instant.")
    for q, what in (("e1", "an MRI strain ε1"), ("p", "a pressure catheter")):
        hit = best_roi(roi or [], q)
        if hit:
            text += (f" With one sensor, {what} does best at RoI {hit[0]} "
                     f"({hit[1]['median']:.1%} on the fifteen).")
    cover = [r["coverage"] for r in rows if r["method"] == "physics" and r["coverage"]]
    if cover:
        text += (f" The 95 % band covers the FE's force at {min(cover):.0%}–{max(cover):.0%} "
                 f"of the instants, depending on the set and the noise.")
    return text


def _pairs(rows: list[dict]):
    """(physics row, baseline row) per sensor set and noise level."""
    for r in rows:
        if r["method"] == "physics":
            yield r, _cell(rows, r["sensors"], r["noise"], "baseline")


def summary_lines(folder: Path) -> list[str]:
    """The terminal's summary: one line per sensor set and noise level."""
    out = []
    for r, b in _pairs(read_summary(folder)):
        out.append(f"  {r['sensors']:<18} {r['noise']:<5} physics median {r['median']:.2%} "
                   f"(p90 {r['p90']:.2%}), coverage {r['coverage']:.0%}; baseline median "
                   f"{b['median']:.2%} (p90 {b['p90']:.2%})")
    return out


def infer_section(folder: Path, report_dir: Path) -> list[str]:
    """The section's markdown lines (the figure copied next to the report)."""
    rows = read_summary(folder)
    n = int(rows[0]["cases"]) if rows else 0
    md = [f"Measurements were generated by the FE for {n} histories: the fifteen profiles "
          "and the validation histories. Each measured series is sampled every second step "
          "and gets one seeded Gaussian noise draw. The force is then estimated in two ways. "
          "The **physics** estimate fits the activation (12 B-spline coefficients) through the "
          "reduced model. The **baseline** is a ridge regression from the measured series to "
          "the force, trained on 200 reduced-model runs of the random family with the same "
          "noise. The errors below are the worst deviation from the FE's force over the "
          "history, relative to its peak (the medians and 90th percentiles over the histories), "
          "and the median of that deviation in N (the largest force of the fifteen is 1.01 N). "
          "The band is the physics estimate's 95 % "
          "Gauss-Newton band (`pennate study infer`; files: `infer_study/cases.csv`, "
          "`summary.csv`).", "",
          "| sensors | noise | physics: median | p90 | worst | median (N) | band coverage | "
          "baseline: median | p90 | worst | median (N) |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r, b in _pairs(rows):
        md.append(f"| {r['sensors']} | {r['noise']} | {r['median']:.1%} | {r['p90']:.1%} | "
                  f"{r['worst']:.0%} | {r['median_N']:.3f} | {r['coverage']:.0%} | "
                  f"{b['median']:.1%} | {b['p90']:.1%} | {b['worst']:.0%} | "
                  f"{b['median_N']:.3f} |")
    md += [""]
    where = Path(folder) / "summary_roi.csv"
    roi = read_summary(folder, where.name) if where.is_file() else []
    if roi:
        md += where_rows(roi)
    md += [conclusion(rows, roi), ""]
    fig = Path(folder) / FIGURE
    if fig.is_file():
        shutil.copy2(fig, Path(report_dir) / FIGURE)
        md += [f"![force error by sensor set]({FIGURE})", ""]
    return md
