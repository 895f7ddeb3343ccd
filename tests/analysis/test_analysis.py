"""Fast checks of the analysis package: loading, correlations, comparison, figures, claims."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from analysis.figures.background import NICENESS, BackgroundFigures
from analysis.figures.lines import line_figure
from analysis.figures.pairs import pairs_figure, rs_matrix
from analysis.figures.paper import all_figures, fig1_model, fig2_fibre, fig3_force
from analysis.figures.style import save
from analysis.findings.claims import (
    all_claims,
    claim_1,
    claim_2,
    claim_3,
    claim_4,
    claim_5,
    verdict,
)
from analysis.findings.correlations import (
    PAIRS,
    compare_sources,
    correlation_table,
    read_correlations,
    result_rows,
    spearman,
    write_correlations,
)
from analysis.findings.results import Lines, Result, load_all, load_result, read_lines
from fullfe.base.io import write_json
from fullfe.muscle.history import LINE_NAMES, QUANTITIES, ROI_NAMES, History, roi_column
from fullfe.muscle.profiles import PROFILE_NAMES, get_profile
from tests.helpers import coarse_config

T = np.linspace(0.0, 1.0, 21)


def synthetic(name, roi_fn, force=None, line_p=None, source="fe", t=T) -> Result:
    """A Result for profile ``name`` whose RoI series are ``roi_fn(roi, q, t, a, prof)``."""
    prof = get_profile(name)
    a = prof(t)
    roi = {roi_column(r, q): np.asarray(roi_fn(r, q, t, a, prof), dtype=float)
           for r in ROI_NAMES for q in QUANTITIES}
    f = a.copy() if force is None else force(t, a, prof)
    frac = np.linspace(0.0, 1.0, 51)
    dist = {ln: 3.0 * frac for ln in LINE_NAMES}
    shape_p = (lambda fr: -0.5 + 3.0 * np.sin(np.pi * fr)) if line_p is None else line_p
    vals = {}
    for ln in LINE_NAMES:
        for q in QUANTITIES:
            shape = shape_p(frac) if q == "p" else 1.0 + 0.05 * np.sin(np.pi * frac)
            vals[(ln, q)] = np.outer(a, shape)
    lines = Lines(t, dist, vals)
    meta = {"profile": {"name": name, "A0": prof.A0}}
    return Result(name, source, History(t, a, f, roi), meta, lambda: lines)


def proportional(roi, q, t, a, prof):
    return 0.01 * a * (1 + 0.01 * ROI_NAMES.index(roi))


def synthetic_set(roi_fn=proportional, **kw) -> dict[str, Result]:
    return {n: synthetic(n, roi_fn, **kw) for n in PROFILE_NAMES}


# --- correlations -------------------------------------------------------------------------


def test_spearman_monotone_reversed_constant():
    x = np.linspace(0.1, 1.0, 10)
    assert spearman(x, x**3)[0] == pytest.approx(1.0)
    assert spearman(x, -np.exp(x))[0] == pytest.approx(-1.0)
    r, pv, n, flag = spearman(x, np.full_like(x, 2.5))
    assert r is None and pv is None and n == 10 and flag == "constant"
    assert spearman(x[:2], x[:2])[3] == "too_few"
    assert spearman(x, np.where(x > 0.5, np.nan, x))[3] == "nonfinite"


def test_rows_exclude_t0_and_count_samples():
    # At t = 0 every series is 0; a series decreasing afterwards must give -1, not be pulled
    # towards +1 by the shared zero (and n must not count t = 0).
    def roi_fn(roi, q, t, a, prof):
        return np.where(t > 0, 2.0 - t, 0.0) if q == "p" else a

    res = synthetic("L_A0.5", roi_fn)
    rows = {(r.roi, r.pair): r for r in result_rows(res)}
    assert len(rows) == len(ROI_NAMES) * len(PAIRS) == 50
    assert rows[("A", "force~p")].r_s == pytest.approx(-1.0)
    assert rows[("A", "force~e1")].r_s == pytest.approx(1.0)
    assert all(r.n == T.size - 1 and r.samples == "t>0" for r in rows.values())


def test_constant_series_flagged_not_zero(tmp_path):
    def roi_fn(roi, q, t, a, prof):
        return np.zeros_like(t) if q == "evol" else a

    rows = result_rows(synthetic("NL5_A0.3", roi_fn))
    flagged = [r for r in rows if "evol" in r.pair]
    assert flagged and all(r.r_s is None and r.flag == "constant" for r in flagged)
    assert all(r.flag == "" and r.r_s is not None for r in rows if "evol" not in r.pair)
    path = write_correlations(rows, tmp_path / "sub" / "corr.csv")
    text = path.read_text().splitlines()
    assert text[0].split(",")[:5] == ["profile", "source", "roi", "pair", "r_s"]
    back = read_correlations(path)
    assert [(r.pair, r.r_s, r.flag, r.n) for r in back] == [
        (r.pair, r.r_s if r.r_s is None else pytest.approx(r.r_s), r.flag, r.n) for r in rows
    ]
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".tmp")]


def test_compare_sources():
    fe = synthetic_set()
    rows_fe = correlation_table(fe.values())

    def noisy(roi, q, t, a, prof):  # p no longer monotone at RoI A: r_s(force, p) changes
        base = proportional(roi, q, t, a, prof)
        return base * (1 + 0.5 * np.sin(40 * t)) if (q == "p" and roi == "A") else base

    rom = {n: synthetic(n, noisy, source="rom") for n in ("L_A0.5", "NL5_A0.5")}
    rows_rom = correlation_table(rom.values())
    rows_fe_2 = [r for r in rows_fe if r.profile in rom]
    same = compare_sources(
        rows_fe_2,
        [r for r in correlation_table(synthetic(n, proportional, source="rom") for n in rom)],
    )
    assert same.fraction_within == 1.0 and not same.others and same.n_rows == 100
    cmp = compare_sources(rows_fe_2, rows_rom, tol=0.05)
    bad = {(k[0], k[1], k[2]) for k, *_ in cmp.others}
    assert bad and all(roi == "A" and "p" in pair.split("~") for _, roi, pair in bad)
    assert cmp.fraction_within == pytest.approx(1 - len(bad) / 100)
    partial = compare_sources(rows_fe_2, rows_rom[:50])
    assert any(why == "missing in b" for *_, why in partial.others)


# --- loading ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_out(tmp_path_factory):
    """Two real FE runs on a tiny model (32 belly elements, 10 steps)."""
    from fullfe.muscle.model import build_model
    from fullfe.runs.run import run_profile

    out = tmp_path_factory.mktemp("fe_out")
    model = build_model(coarse_config(steps=10))
    for name in ("L_A0.5", "NL10_A0.5"):
        run_profile(model, get_profile(name), out=out)
    return out, model


def test_load_real_results(tiny_out):
    out, _ = tiny_out
    res = load_all(out)
    assert list(res) == ["L_A0.5", "NL10_A0.5"]
    r = res["NL10_A0.5"]
    assert r.source == "fe" and r.family == "NL10" and r.A0 == 0.5
    assert r.t.shape == r.force.shape == r.series("p", "D").shape == (11,)
    assert "lines" not in r.__dict__  # loaded lazily
    assert set(r.lines.distance) == set(LINE_NAMES)
    assert r.lines.values[("L_long", "p")].shape == (11, 51)
    rows = result_rows(r)
    assert all(row.n == 10 for row in rows)
    assert all(row.r_s == pytest.approx(1.0) for row in rows if row.pair == "force~e1")


def test_rom_timeseries_only(tiny_out, tmp_path):
    out, _ = tiny_out
    folder = tmp_path / "rom" / "L_A0.5"
    folder.mkdir(parents=True)
    shutil.copy(out / "fe" / "L_A0.5" / "timeseries.csv", folder)
    r = load_all(tmp_path, source="rom")["L_A0.5"]
    assert r.source == "rom" and r.A0 == pytest.approx(0.5)
    with pytest.raises(ValueError, match="no line data"):
        _ = r.lines
    with pytest.raises(ValueError, match="meta.json"):
        load_result(folder, source="fe")


def test_loading_errors_name_the_file(tiny_out, tmp_path):
    out, _ = tiny_out
    with pytest.raises(ValueError, match="does not exist"):
        load_result(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="does not exist"):
        load_all(tmp_path)
    folder = tmp_path / "fe" / "L_A0.5"
    shutil.copytree(out / "fe" / "L_A0.5", folder)
    ts = folder / "timeseries.csv"
    text = ts.read_text().splitlines()
    ts.write_text("\n".join(text[:3] + [text[3].replace(",", ",x", 1)]) + "\n")
    with pytest.raises(ValueError, match="timeseries.csv.*malformed"):
        load_result(folder)
    ts.write_text("\n".join([text[0].replace("force", "F")] + text[1:]) + "\n")
    with pytest.raises(ValueError, match="timeseries.csv.*lacks column.*force"):
        load_result(folder)
    ts.write_text(text[0] + "\n")
    with pytest.raises(ValueError, match="timeseries.csv.*no data"):
        load_result(folder)
    (folder / "meta.json").write_text("{not json")
    with pytest.raises(ValueError, match="meta.json.*not valid JSON"):
        load_result(folder)
    lines = folder / "lines.csv"
    lines.write_text("t,line,distance\n0,L1,0\n")
    with pytest.raises(ValueError, match="lines.csv.*lacks column"):
        read_lines(lines)
    with pytest.raises(ValueError, match="source"):
        load_result(folder, source="abaqus")


# --- figures ------------------------------------------------------------------------------


def _labelled(fig):
    axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert axes
    for ax in axes:
        assert ax.get_xlabel() and ax.get_ylabel(), ax.get_title()
    return axes


def test_figures_on_real_results(tiny_out, tmp_path):
    out, model = tiny_out
    res = load_all(out)
    _labelled(fig1_model(model))
    _labelled(fig2_fibre(model.cfg))
    fig = fig3_force(res)
    assert len(_labelled(fig)) == 3
    assert len(fig.axes[0].lines) == 1 and len(fig.axes[2].lines) == 1  # L and NL10 only
    for q in ("p", "evol", "e1", "gmax"):
        assert len(_labelled(line_figure(res, q, (0.5,), number=4))) == 4
    fig = pairs_figure(res, 0.5, number=9)
    assert len(_labelled(fig)) == len(PAIRS) * len(ROI_NAMES) + 1
    paths = save(fig3_force(res), tmp_path / "fig03")
    assert [p.name for p in paths] == ["fig03.png", "fig03.pdf"]
    assert all(p.stat().st_size > 1000 for p in paths)
    # drawn in two processes (each loading the results itself), the same pictures
    serial = all_figures(res, model, tmp_path / "one", numbers=(1, 2, 9))
    parallel = all_figures(res, model, tmp_path / "two", source=out, jobs=2, numbers=(1, 2, 9))
    assert [p.name for p in parallel] == [p.name for p in serial] == [
        f"fig{n:02d}.{x}" for n in (1, 2, 9) for x in ("png", "pdf")]
    assert all(a.read_bytes() == b.read_bytes()
               for a, b in zip(serial, parallel, strict=True) if a.suffix == ".png")


def _process_state(pid: int, want: str, wait_s: float = 5.0) -> str:
    """The process's state letter (``/proc/<pid>/stat``), once it is ``want`` or after
    ``wait_s``."""
    t0 = time.monotonic()
    while True:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        if state == want or time.monotonic() - t0 > wait_s:
            return state
        time.sleep(0.05)


ORPHANED = """
import json, sys, time
from analysis.figures.background import BackgroundFigures
paper = BackgroundFigures(sys.argv[1], json.load(open(sys.argv[2])), sys.argv[3])
print(paper.pid, flush=True)
time.sleep(600)
"""
"""A main job that starts the figures and waits (to be killed)."""


def _gone(pid: int, wait_s: float) -> bool:
    """Whether process ``pid`` has ended (a zombie counts: its parent is gone), within
    ``wait_s``."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < wait_s:
        try:
            if _process_state(pid, "Z", 0.0) == "Z":
                return True
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False


def test_figures_drawn_in_the_background(tiny_out, tmp_path):
    """The paper's figures drawn by a background process are the ones drawn in this one;
    it runs at the lowest priority, is stopped while a block runs ``paused()``, and its
    failure is raised where the figures are collected; ``close`` ends one still drawing,
    which leaves no part-written file, and one whose job was killed ends by itself. (The
    processes run at once.)"""
    out, model = tiny_out
    write_json(tmp_path / "cfg.json", model.cfg)
    job = subprocess.Popen([sys.executable, "-c", ORPHANED, str(out), str(tmp_path / "cfg.json"),
                            str(tmp_path / "orphan")], stdout=subprocess.PIPE, text=True)
    paper = BackgroundFigures(out, model.cfg, tmp_path / "bg", numbers=(2,))
    bad = BackgroundFigures(out, model.cfg, tmp_path / "bad", numbers=(99,))  # no such figure
    killed = BackgroundFigures(out, model.cfg, tmp_path / "killed")  # all of them
    try:
        with paper.paused():
            assert _process_state(paper.pid, "T") == "T"  # stopped
        assert _process_state(paper.pid, "R", 0.5) != "T"
        assert os.getpriority(os.PRIO_PROCESS, paper.pid) == NICENESS
        drawn = paper.result()
        with pytest.raises(RuntimeError, match="drawing the paper's figures failed"):
            bad.result()
        t0 = time.monotonic()  # ended while drawing: once its first figure is written
        while not (tmp_path / "killed" / "fig00.pdf").exists() and time.monotonic() - t0 < 60:
            time.sleep(0.05)
        assert killed.pid is not None and Path(f"/proc/{killed.pid}").exists()
        killed.close()
        assert not list((tmp_path / "killed").glob(".tmp-*"))  # unwound: no part-written file
        assert not (tmp_path / "killed" / "fig16.png").exists()
        assert not Path(f"/proc/{killed.pid}").exists()
        orphan = int(job.stdout.readline())  # its job killed once its first figure is written
        t0 = time.monotonic()
        while not (tmp_path / "orphan" / "fig00.pdf").exists() and time.monotonic() - t0 < 60:
            time.sleep(0.05)
        job.kill()
        job.wait()
        assert _gone(orphan, 30.0)
        assert not list((tmp_path / "orphan").glob(".tmp-*"))
        assert not (tmp_path / "orphan" / "fig16.png").exists()
    finally:
        job.kill()
        for p in (paper, bad, killed):
            p.close()
    serial = all_figures(load_all(out), model, tmp_path / "one", numbers=(2,))
    assert [p.name for p in drawn] == [p.name for p in serial] == ["fig02.png", "fig02.pdf"]
    assert drawn[0].read_bytes() == serial[0].read_bytes()


def test_rs_matrix_marks_undefined():
    def roi_fn(roi, q, t, a, prof):
        return np.ones_like(t) if q == "p" else a

    mat, labels = rs_matrix({"linear": synthetic("L_A0.1", roi_fn)})
    assert mat.shape == (10, 5) and labels[0] == "A\nL"
    assert np.isnan(mat[0]).all() and np.allclose(mat[-1], 1.0)


def test_line_figure_rejects_unknown_quantity():
    with pytest.raises(ValueError, match="q must be"):
        line_figure({}, "stress")


# --- claims -------------------------------------------------------------------------------


def test_verdict_rule():
    assert verdict({"a": True, "b": True}) == "holds"
    assert verdict({"a": True, "b": False}) == "partly"
    assert verdict({"a": False}) == "does not hold"
    # a check within 1 % of its threshold decides nothing: it is borderline
    assert verdict({"a": True, "b": False}, {"b": -4e-5}) == "borderline"
    assert verdict({"a": False, "b": False}, {"b": -4e-5}) == "does not hold"
    assert verdict({"a": True, "b": False, "c": False}, {"b": -4e-5}) == "partly"


def test_a_score_on_its_threshold_is_borderline_with_its_margin():
    """Claim 5(b) scored 0.79997 against 0.8 (round-off of the ranks could flip it): it is
    reported borderline with its margin, not failed; a score 2 % off is decided."""
    from analysis.findings.claims import BORDER, _make, margin

    assert margin(0.79997, 0.8, True) == pytest.approx(-3.75e-5)
    assert margin(0.1, 0.2, False) == pytest.approx(0.5)
    near = _make(5, "m", {}, {"(b) x = 0.79997 >= 0.8": False, "(c) y >= 0.8": True},
                 margins={"(b) x = 0.79997 >= 0.8": margin(0.79997, 0.8, True),
                          "(c) y >= 0.8": margin(0.95, 0.8, True)})
    assert near.verdict == "borderline" and list(near.borderline) == ["(b) x = 0.79997 >= 0.8"]
    assert "borderline: (b) x = 0.79997 >= 0.8 (margin -0.004%)" in near.why
    far = _make(5, "m", {}, {"(b) x >= 0.8": False},
                margins={"(b) x >= 0.8": margin(0.8 * (1 - 2 * BORDER), 0.8, True)})
    assert far.verdict == "does not hold" and not far.borderline


def test_claim_1():
    assert claim_1(synthetic_set()).verdict == "holds"  # e^-5 < 1% apart at t = 1
    boost = synthetic_set(force=lambda t, a, p: a * (1.3 if p.family == "nonlinear" else 1.0))
    c = claim_1(boost)
    assert c.verdict == "partly" and c.values["max_rel_force_diff_t1"] == pytest.approx(0.3, 0.05)


def test_claim_2():
    c = claim_2(synthetic_set())
    assert c.verdict == "holds", c.why
    assert c.values["median_peak_frac"] == pytest.approx(0.5)
    flat = claim_2(synthetic_set(line_p=lambda fr: 1.0 + 0.1 * fr))
    assert flat.verdict == "partly" and flat.values["median_spread_lines_p"] < 0.2


def test_claim_3():
    def plateau(roi, q, t, a, prof):
        if q == "p" and prof.family == "nonlinear":
            p05 = prof(0.5)
            return np.where(t <= 0.5, a, p05 * (1 - 0.02 * (t - 0.5)))
        return 0.01 * prof.A0 * t if q in ("e1", "gmax", "evol") else a

    c = claim_3(synthetic_set(plateau))
    assert c.verdict == "holds", c.why
    assert c.values["min_dp"] < 0
    growing_p = claim_3(synthetic_set(lambda r, q, t, a, p: 0.01 * p.A0 * t))
    assert growing_p.verdict == "does not hold"  # p grows as fast as the strains


def test_claim_4():
    assert claim_4(synthetic_set()).verdict == "holds"

    def wavy(roi, q, t, a, prof):
        return np.sin(6 * t) if q == "gmax" and roi == "C" else a

    c = claim_4(synthetic_set(wavy))
    assert c.verdict == "does not hold" and c.values["min_rs"] < 0.5


def test_claim_5():
    def paper_like(roi, q, t, a, prof):
        if q != "p" or prof.family == "linear":
            return a
        if prof.k == 10 and roi in "ABC":
            return np.sin(np.pi * t)  # rises then falls: r_s with the force near 0
        m = 0.5 + 0.5 * max(prof.A0 - 0.3, 0.0) / 0.7  # monotone for A0 <= 0.3
        return np.sin(np.pi * m * t)

    c = claim_5(synthetic_set(paper_like))
    assert c.verdict == "holds", c.why
    plain = claim_5(synthetic_set())  # p proportional to the force everywhere
    assert plain.verdict == "partly"
    failed = {k[:3] for k, ok in plain.checks.items() if not ok}
    assert failed == {"(a)", "(d)", "(e)"}, plain.why  # k = 10 at A-C, and no weakening
    assert not math.isnan(plain.values["linear_min"])

    def k5_weak(roi, q, t, a, prof):  # the k = 5 family as the k = 10 one: (c) fails alone
        if q == "p" and prof.k == 5 and roi in "ABC":
            return np.sin(np.pi * t)
        return paper_like(roi, q, t, a, prof)

    split = claim_5(synthetic_set(k5_weak))
    assert [k[:3] for k, ok in split.checks.items() if not ok] == ["(c)"], split.why


def test_all_claims_run_on_real_results(tiny_out):
    out, _ = tiny_out
    res = load_all(out)
    claims = all_claims(res)
    assert [c.number for c in claims] == [1, 2, 3, 4, 5]
    assert all(c.verdict in ("holds", "borderline", "partly", "does not hold") for c in claims)
    assert claims[3].verdict == "holds"


def test_table4_name():
    from fullfe.muscle.profiles import table4_family, table4_name

    assert table4_name("NL5", 0.3) == "NL5_A0.3" and table4_name("linear", 1) == "L_A1.0"
    assert all(table4_name(table4_family(n), get_profile(n).A0) == n for n in PROFILE_NAMES)
    with pytest.raises(ValueError, match="family"):
        table4_name("NL7", 0.3)
