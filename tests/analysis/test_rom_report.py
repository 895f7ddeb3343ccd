"""Section 4 of the report, the reduced model against the FE, on a fake output folder: FE-like
histories of the fifteen profiles and reduced-model copies with known perturbations (no FE or
ROM run)."""

from __future__ import annotations

import csv
import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from analysis.figures.reduced import fig17_rom_force, fig18_rom_errors, rom_figures
from analysis.findings.accuracy import (
    ERROR_COLUMNS,
    SPEARMAN_COLUMNS,
    agreement,
    check_grid,
    error_rows,
    quantity_summary,
    spearman_rows,
    worst_case,
)
from analysis.findings.results import load_all
from analysis.report.document import build_markdown, to_html
from analysis.reproduce import report, rom_headline, rom_report
from fullfe.base.config import config_hash, load_config
from fullfe.base.io import write_csv, write_json
from fullfe.muscle.history import LINE_NAMES, QUANTITIES, ROI_NAMES, History, roi_column
from fullfe.muscle.profiles import PROFILE_NAMES, get_profile
from fullfe.runs.run import LINE_COLUMNS
from rom.estimate.errors import TARGETS

T = np.linspace(0.0, 1.0, 21)
SCALE = {"p": 0.8, "p_hyd": 0.7, "e1": 0.05, "e3": -0.04, "gmax": 0.045, "evol": -0.002,
         "stretch": 0.1}
TRAINING = [n for n in PROFILE_NAMES if n != "NL10_A0.3"]


def fe_columns(name: str, t=T) -> dict[str, np.ndarray]:
    """Smooth, increasing, distinct histories of every output of one profile."""
    a = get_profile(name)(t)
    cols = {"t": t, "activation": a, "force": 12.0 * a * (1 + 0.1 * t)}
    for i, r in enumerate(ROI_NAMES):
        for q in QUANTITIES:
            base = 1.0 if q == "stretch" else 0.0
            cols[roi_column(r, q)] = base + SCALE[q] * a ** (1 + 0.1 * i) * (1 + 0.2 * t)
    return cols


def write_timeseries(folder, cols) -> None:
    History.from_columns(cols).to_csv(folder / "timeseries.csv")


def write_fe(out, name: str, cfg) -> None:
    folder = out / "fe" / name
    cols = fe_columns(name)
    write_timeseries(folder, cols)
    dist = np.linspace(0.0, 3.0, 11)
    shape = -0.5 + 3.0 * np.sin(np.pi * dist / 3.0)
    rows = [[t, ln, d] + [a * (s if q == "p" else 1 + 0.05 * s) for q in QUANTITIES]
            for t, a in zip(T, cols["activation"], strict=True)
            for ln in LINE_NAMES for d, s in zip(dist, shape, strict=True)]
    write_csv(folder / "lines.csv", LINE_COLUMNS, rows)
    prof = get_profile(name)
    write_json(folder / "meta.json", {
        "profile": {"name": name, "A0": prof.A0}, "config_hash": config_hash(cfg),
        "force_t1": float(cols["force"][-1]), "t95": 0.9, "newton_iterations": 40,
        "substeps": 0, "complete": True})


def write_rom(folder, name: str, cols, held_out: bool, cv: bool = False) -> None:
    write_timeseries(folder, cols)
    meta = {"profile": {"name": name}, "held_out": held_out, "modes": 12, "sampled": 40}
    if cv:
        meta["training"] = [n for n in PROFILE_NAMES if n != name]
    else:
        meta["wall_s"] = 0.01
    write_json(folder / "meta.json", meta)


def write_rom_file(path) -> None:
    meta = {"format": "pennate-rom/2", "training_profiles": TRAINING, "n_modes": 12,
            "n_points": 40, "cubature_elements": 25, "cubature_residual": 8.5e-5,
            "settings": {"cubature_rtol": 1e-4},
            "singular_values": list(np.logspace(2, -6, 40)),
            "config_hash": "0123456789abcdef", "envelope": {"A0": 1.0, "rate": 3.0}}
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, basis=np.zeros((4, 2)), weights=np.r_[np.ones(40), np.zeros(160)],
             meta=json.dumps(meta))


@pytest.fixture(scope="module")
def cfg():
    return load_config()


@pytest.fixture(scope="module")
def fe_out(tmp_path_factory, cfg):
    """An output folder with the fifteen FE-like profiles (no ROM)."""
    out = tmp_path_factory.mktemp("out")
    for name in PROFILE_NAMES:
        write_fe(out, name, cfg)
    return out


@pytest.fixture(scope="module")
def fe(fe_out):
    return load_all(fe_out, "fe")


def rom_copy(fe, changes=None, source="rom", held=("NL10_A0.3",)):
    """Reduced-model results equal to the FE's but for ``changes[name](cols) -> cols``."""
    out = {}
    for name, res in fe.items():
        cols = dict(res.history)
        if changes and name in changes:
            cols = changes[name](cols)
        out[name] = replace(res, source=source, history=History.from_columns(cols),
                            meta={"held_out": name in held}, lines_loader=None)
    return out


def scaled(key: str, factor: float):
    return lambda cols: {**cols, key: cols[key] * factor}


# --- errors --------------------------------------------------------------------------------


def test_error_table_finds_exactly_the_injected_error(fe):
    rom = rom_copy(fe, {"NL5_A0.5": scaled("force", 1.02), "L_A0.3": scaled("C_p", 1.03)})
    rows = error_rows(rom, fe, "rom")
    assert len(rows) == 15 * len(TARGETS)
    bad = [(r.profile, r.quantity, r.worst_roi) for r in rows if not r.ok]
    assert bad == [("NL5_A0.5", "force", "")]  # 3 % of p is within its 5 % target
    row = next(r for r in rows if r.profile == "NL5_A0.5" and r.quantity == "force")
    assert row.error == pytest.approx(0.02) and row.target == 0.01 and row.held_out is False
    p = next(r for r in rows if r.profile == "L_A0.3" and r.quantity == "p")
    assert p.ok and p.worst_roi == "C" and p.error == pytest.approx(0.03)
    assert all(r.error == 0.0 for r in rows if r.profile not in ("NL5_A0.5", "L_A0.3"))
    assert next(r for r in rows if r.profile == "NL10_A0.3").held_out is True
    summ = quantity_summary(rows, "rom")
    assert summ["force"]["within"] == 14 and summ["force"]["n"] == 15
    assert summ["force"]["profile"] == "NL5_A0.5" and summ["p"]["roi"] == "C"


def test_worst_case_names_the_profile_and_why(fe):
    rom = rom_copy(fe, {"NL5_A0.5": scaled("force", 1.02)})
    w = worst_case(error_rows(rom, fe, "rom"), rom, fe, "rom")
    assert (w.profile, w.quantity, w.roi) == ("NL5_A0.5", "force", "")
    assert w.error == pytest.approx(0.02)
    assert any("largest deviation" in r and "t = 1 s" in r for r in w.reasons)
    assert any("FE peak of force" in r for r in w.reasons)
    small = rom_copy(fe, {"L_A0.1": scaled("E_e1", 1.015)})
    w = worst_case(error_rows(small, fe, "rom"), small, fe, "rom")
    assert (w.profile, w.quantity, w.roi) == ("L_A0.1", "e1", "E")
    assert any("a small reference" in r for r in w.reasons)  # A0 = 0.1: a tenth of the peak


def test_mismatched_time_grid_raises_naming_the_profile(fe):
    rom = rom_copy(fe)
    res = fe["NL5_A0.7"]
    rom["NL5_A0.7"] = replace(rom["NL5_A0.7"], history=History.from_columns(
        {**res.history, "t": res.t * 1.01}))
    with pytest.raises(ValueError, match="NL5_A0.7.*same time grid"):
        error_rows(rom, fe, "rom")
    cut = {c: v[:-1] for c, v in res.history.items()}
    short = replace(res, history=History.from_columns(cut), source="rom")
    with pytest.raises(ValueError, match="'NL5_A0.7'.*20 samples"):
        check_grid(short, res)


# --- Spearman -------------------------------------------------------------------------------


def test_spearman_flags_a_reordered_series(fe):
    def swap(cols):  # exchange two samples of e1 at RoI C: its ranks change, nothing else
        x = cols["C_e1"].copy()
        x[[5, 15]] = x[[15, 5]]
        return {**cols, "C_e1": x}

    rows = spearman_rows(rom_copy(fe, {"L_A0.7": swap}), fe, "rom")
    assert len(rows) == 10 * 5 * 15
    bad = {(r.profile, r.roi, r.pair) for r in rows if not r.ok}
    assert bad == {("L_A0.7", "C", p) for p in ("force~e1", "p~e1", "e1~gmax", "e1~evol")}
    assert agreement(rows, "rom") == (750 - 4, 750)
    r = next(r for r in rows if not r.ok)
    assert r.delta > 0.05 and abs(r.r_s_fe) == pytest.approx(1.0) and "e1: FE range" in r.why


def test_spearman_why_says_nearly_flat(fe):
    flat = fe_columns("NL10_A1.0")
    level = 0.5 + 0.01 * flat["activation"]  # p at RoI B: 0.5 plus a 2 % rise

    def nearly_flat_fe(res):
        return replace(res, history=History.from_columns({**res.history, "B_p": level}))

    fe2 = {**fe, "NL10_A1.0": nearly_flat_fe(fe["NL10_A1.0"])}
    noisy = level + 0.004 * np.sin(30 * T)  # a small deviation: reorders the ranks
    rom = rom_copy(fe2, {"NL10_A1.0": lambda c: {**c, "B_p": noisy}})
    rows = [r for r in spearman_rows(rom, fe2, "rom") if not r.ok]
    assert rows and all((r.profile, r.roi) == ("NL10_A1.0", "B") for r in rows)
    assert all("p: FE range" in r.why and "(nearly flat)" in r.why for r in rows)
    assert all(r.ok for r in error_rows(rom, fe2, "rom"))  # within every error target


# --- the report -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rom_out(tmp_path_factory, fe_out, fe):
    """The FE folder plus a trained ROM: its file, the fifteen predictions (NL5_A0.5's force
    2 % high), a leave-one-out CV (1.5 % high) and a speed measurement."""
    out = tmp_path_factory.mktemp("rom_out")
    shutil.copytree(fe_out / "fe", out / "fe")
    write_rom_file(out / "rom" / "rom.npz")
    for name in PROFILE_NAMES:
        cols = fe_columns(name)
        write_rom(out / "rom" / name, name,
                  {**cols, "force": cols["force"] * (1.02 if name == "NL5_A0.5" else 1.0)},
                  held_out=name not in TRAINING)
        write_rom(out / "rom" / "cv" / name, name,
                  {**cols, "force": cols["force"] * (1.015 if name == "L_A1.0" else 1.0)},
                  held_out=True, cv=True)
    write_json(out / "rom" / "speed.json", {
        "profile": "NL10_A0.3", "fe_s": 41.0, "rom_s": 0.02, "speedup": 2050.0,
        "compile_s": 6.5, "batch_profiles": 15, "batch_s_per_profile": 0.004})
    return out


def test_report_section_4_tables(rom_out, cfg):
    page = report(rom_out, cfg, figures=False)
    md = (rom_out / "report" / "report.md").read_text()
    sec = md.split("## 4. The reduced model against the FE")[1]
    assert "```" not in sec and "{" not in sec  # tables, no JSON dump
    for head in ("### 4.1", "### 4.2", "### 4.3", "### 4.4", "### 4.5", "### 4.6"):
        assert head in sec
    assert "| POD modes | 12 |" in sec
    assert "| Gauss points of the empirical cubature | 40 of 800 (5%), in 25 elements |" in sec
    assert "| held-out profiles | NL10_A0.3 |" in sec and "8.50e-05" in sec
    assert "differs from the FE results'" in sec  # the fake ROM's hash is not the FE's
    assert "| NL5_A0.5 | yes | **2.00%** | 0.00%\u00a0(A) |" in sec
    assert "no: force 2.00% > 1%" in sec
    assert "| NL10_A0.3 | **held out** |" in sec
    assert "| force | 1% | 2.00% (NL5_A0.5) | 14 of 15 |" in sec  # the default ROM
    assert "| force | 1% | 1.50% (L_A1.0) | 14 of 15 |" in sec  # the cross-validation
    assert "| default reduced model | 750 | 750 (100.0%) |" in sec
    assert "| 2,050× |" in sec and "| 15 |" in sec
    assert "force of NL5_A0.5 (a training profile): 2.00% against 1%" in sec
    html = page.read_text()
    assert html.count("<table>") >= 9 and "<strong>2.00%</strong>" in html
    with open(rom_out / "report" / "rom_errors.csv") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == ERROR_COLUMNS and len(rows) == 2 * 15 * 5
    failing = [(r["set"], r["profile"], r["quantity"]) for r in rows if r["ok"] == "False"]
    assert failing == [("rom", "NL5_A0.5", "force"), ("cv", "L_A1.0", "force")]
    with open(rom_out / "report" / "rom_spearman.csv") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == SPEARMAN_COLUMNS and len(rows) == 2 * 750


def test_report_without_cv_or_speed(rom_out, cfg, fe, tmp_path):
    shutil.copytree(rom_out / "fe", tmp_path / "fe")
    shutil.copytree(rom_out / "rom", tmp_path / "rom",
                    ignore=shutil.ignore_patterns("cv", "speed.json"))
    rep = rom_report(tmp_path, fe, config_hash(cfg), tmp_path / "report", figures=False)
    assert not rep.cv_run and {r.set for r in rep.errors} == {"rom"}
    md = "\n".join(build_markdown(cfg, [], [], [], [], rep).splitlines())
    assert "Cross-validation was not run" in md and "speed.json` absent" in md


def test_report_without_rom(fe_out, cfg):
    page = report(fe_out, cfg, figures=False)
    md = (fe_out / "report" / "report.md").read_text()
    assert "No reduced model in this output folder" in md and "### 4.1" not in md
    assert not (fe_out / "report" / "rom_errors.csv").exists()
    assert "<h2>4. The reduced model against the FE</h2>" in page.read_text()
    assert md.index("## Summary") < md.index("## 1. The runs") < md.index("## Appendix A")


def test_rom_without_predictions(fe_out, fe, cfg, tmp_path):
    write_rom_file(tmp_path / "rom" / "rom.npz")
    rep = rom_report(tmp_path, fe, config_hash(cfg), tmp_path / "report")
    md = build_markdown(cfg, [], [], [], [], rep)
    assert "| POD modes | 12 |" in md and "nothing to compare" in md


def test_escaped_pipe_in_a_table_cell(tmp_path):
    page = to_html("| a | b |\n|---|---|\n| \\|Δ\\| = 0.1 | 2 |\n", tmp_path)
    assert "<td>|Δ| = 0.1</td>\n<td>2</td>" in page


def test_headline_is_defensive():
    assert rom_headline(None) == [] and len(rom_headline({})) == 2
    lines = rom_headline({"held_out_worst": {"force": 0.004, "p": None}, "cv_worst": None,
                          "speedup": 1234.5})
    assert "force 0.40%, p —" in lines[0] and "not run" in lines[1] and "1,234x" in lines[2]


# --- figures --------------------------------------------------------------------------------


def test_rom_figures(fe, tmp_path):
    rom = rom_copy(fe, {"NL5_A0.5": scaled("force", 1.02)})
    cv = rom_copy(fe, {"L_A1.0": scaled("force", 0.985), "NL10_A0.1": scaled("D_p", 1.2)},
                  held=PROFILE_NAMES)
    rows = error_rows(rom, fe, "rom") + error_rows(cv, fe, "cv")
    fig = fig17_rom_force(fe, rom, cv)
    axes = fig.axes
    assert len(axes) == 6 and all(ax.get_xlabel() or ax.get_ylabel() for ax in axes)
    assert len(axes[0].lines) == 10  # five A0 levels, FE and ROM
    fig = fig18_rom_errors(rows)
    assert len(fig.axes) == 5 and fig.axes[0].get_yscale() == "log"
    assert all(ax.get_xlabel() for ax in fig.axes) and fig.axes[0].get_ylabel()
    paths = rom_figures(fe, rom, cv, rows, tmp_path)
    assert [p.name for p in paths] == ["fig17.png", "fig17.pdf", "fig18.png", "fig18.pdf"]
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_swappable_counts_samples_a_deviation_can_reorder():
    from analysis.findings.accuracy import swappable

    ramp_then_plateau = np.concatenate([np.linspace(0, 1, 10), 1 + 1e-4 * np.arange(10)])
    assert swappable(ramp_then_plateau, 1e-3) == 11  # the plateau and the ramp's last sample
    assert swappable(np.linspace(0, 1, 20), 1e-3) == 0
    assert swappable(np.array([1.0]), 1.0) == 0
