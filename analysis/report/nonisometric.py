"""The report's section on contractions beyond isometric (``OUT/nonisometric/``, written by
``pennate study nonisometric``): the verdicts of claims 3-5 under each contraction beside the
isometric ones, the numbers that decide them, and the figure."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from fullfe.base.io import read_csv, read_json

FIGURE = "fig_nonisometric.png"
KEYS = {"3": ("median_abs_dp", "median size of Δp from t = 0.5 to 1"),
        "4": ("min_rs", "smallest r_s(force, strain)"),
        "5": ("nl10_a0_1_mean", "mean r_s(force, p), NL10_A1.0")}


def read_claims(folder: Path) -> list[dict]:
    header, rows = read_csv(Path(folder) / "claims.csv")
    out = [dict(zip(header, r, strict=True)) for r in rows]
    for r in out:
        r["values"] = json.loads(r["values"])
    return out


def medians(folder: Path) -> dict[str, tuple[float, float, float]]:
    """Per contraction, over every profile and RoI: the median r_s(force, p), the median
    r_s(force, strain) (e1, gmax, evol) and the share of those >= 0.95 (``correlations.csv``;
    an undefined r_s counts as -1)."""
    header, rows = read_csv(Path(folder) / "correlations.csv")
    col = {c: i for i, c in enumerate(header)}
    out = {}
    for c in dict.fromkeys(r[col["contraction"]] for r in rows):
        mine = [r for r in rows if r[col["contraction"]] == c]
        value = lambda r: float(r[col["r_s"]]) if r[col["r_s"]] != "" else -1.0  # noqa: E731
        p = [value(r) for r in mine if r[col["pair"]] == "force~p"]
        s = [value(r) for r in mine if r[col["pair"]] != "force~p"]
        out[c] = (float(np.median(p)), float(np.median(s)),
                  float(np.mean(np.array(s) >= 0.95)))
    return out


def summary_lines(folder: Path) -> list[str]:
    """One line per contraction, for the terminal."""
    rows = read_claims(folder)
    lines = []
    for c in dict.fromkeys(r["contraction"] for r in rows):
        v = {r["claim"]: r for r in rows if r["contraction"] == c}
        lines.append(f"{c:12s} " + "; ".join(
            f"claim {n}: {v[n]['verdict']}" + (
                f" ({KEYS[n][1]} {v[n]['values'][KEYS[n][0]]:.2f})"
                if v[n]["values"].get(KEYS[n][0]) is not None else "")
            for n in sorted(v)))
    return lines


def nonisometric_section(out: Path, dest: Path) -> list[str] | None:
    """The section's Markdown lines (after its heading), or None without the study; copies
    the figure into ``dest``."""
    root = Path(out) / "nonisometric"
    if not (root / "claims.csv").is_file():
        return None
    rows = read_claims(root)
    meta = read_json(root / "study.json") or {}
    contractions = list(dict.fromkeys(r["contraction"] for r in rows))
    specs = meta.get("contractions", {})
    md = ["The paper studies isometric contractions only. Here the top tendon end also moves "
          "(`fullfe/MODEL.md` §5.1): "
          + "; ".join(f"*{c}* `{specs.get(c, '?')}`" for c in contractions)
          + f", each with the profiles {', '.join(meta.get('profiles', []))}, scored with "
          "claims 3–5 as in section 2 (`pennate study nonisometric`; every r_s: "
          "`nonisometric/correlations.csv`).", "",
          "| contraction | " + " | ".join(f"claim {n}" for n in KEYS) + " |",
          "|---|" + "---|" * len(KEYS)]
    for c in contractions:
        cells = []
        for n, (key, label) in KEYS.items():
            r = next((r for r in rows if r["contraction"] == c and r["claim"] == n), None)
            if r is None:
                cells.append("—")
                continue
            v = r["values"].get(key)
            cells.append(f"{r['verdict']}" + (f" ({label} {v:.2f})" if v is not None else ""))
        md.append(f"| {c} | " + " | ".join(cells) + " |")
    md.append("")
    med = medians(root)
    md += ["Over every profile and RoI (median r_s; in brackets the share of r_s(force, strain) "
           "at least 0.95): " + "; ".join(
               f"{c}: force–p {m[0]:.2f}, force–strain {m[1]:.2f} ({m[2]:.0%})"
               for c, m in med.items()) + ".", ""]
    fig = root / FIGURE
    if fig.is_file():
        Path(dest).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(fig, Path(dest) / fig.name)
        md += [f"![{fig.stem}]({fig.name})", ""]
    return md
