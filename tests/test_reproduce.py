"""End to end: `pennate reproduce` on a coarse mesh with few steps (figures included)."""

import csv
import json

import pytest


@pytest.fixture(scope="module")
def out(e2e):
    return e2e[0]


def test_results_go_to_stdout(e2e):
    _, stdout = e2e
    assert "Report:" in stdout and "claim 5:" in stdout and "held-out worst errors" in stdout


def test_report_files(out):
    rep = out / "report"
    md = (rep / "report.md").read_text()
    assert "## 2. The paper's findings" in md and "**[choice]**" in md
    assert md.index("## Summary") < md.index("## Appendix A")  # summary first
    html = (rep / "index.html").read_text()
    assert html.count("data:image/png;base64,") == 19  # every figure embedded (2 of the ROM)
    assert "<table>" in html
    for n in (1, 2, 3, 4, 8, 16):
        assert (rep / f"fig{n:02d}.png").stat().st_size > 10_000
        assert (rep / f"fig{n:02d}.pdf").is_file()
    claims = json.loads((rep / "claims.json").read_text())
    assert [c["number"] for c in claims] == [1, 2, 3, 4, 5]


def test_correlations_consistent(out):
    with open(out / "report" / "correlations.csv") as f:
        rows = list(csv.DictReader(f))
    lin = [r for r in rows if r["profile"] == "L_A0.5" and r["pair"] == "force~e1"]
    assert len(lin) == 5  # five RoIs
    assert all(float(r["r_s"]) > 0.9 for r in lin)  # strains track force (linear profile)
    assert all(int(r["n"]) == 8 for r in lin)  # t = 0 excluded


def test_reduced_model_outputs(out):
    """The ROM stage: trained on two profiles, predicts all three, cross-validated, timed, and
    reported against the FE."""
    rom = out / "rom"
    assert (rom / "rom.npz").is_file()
    for name in ("L_A0.5", "NL10_A0.5", "NL10_A0.1"):
        meta = json.loads((rom / name / "meta.json").read_text())
        assert meta["held_out"] == (name == "NL10_A0.5")
        assert (rom / "cv" / name / "timeseries.csv").is_file()
        # leave one out: each profile predicted by a model fitted on all the others
        fold = json.loads((rom / "cv" / name / "meta.json").read_text())
        assert fold["held_out"] and name not in fold["training"]
        assert set(fold["training"]) >= {"L_A0.5", "NL10_A0.5", "NL10_A0.1"} - {name}
    speed = json.loads((rom / "speed.json").read_text())
    assert speed["fe_s"] > 0 and speed["rom_s"] > 0
    assert speed["compile_s"] is not None and speed["compile_s"] >= 0
    with open(out / "report" / "rom_errors.csv") as f:
        rows = list(csv.DictReader(f))
    force = [r for r in rows if r["quantity"] == "force" and r["set"] == "rom"]
    assert len(force) == 3
    # trained on L_A0.5 with 8 modes: its own force is reproduced closely
    assert float(next(r for r in force if r["profile"] == "L_A0.5")["error"]) < 0.01
    md = (out / "report" / "report.md").read_text()
    assert "Cross-validation" in md and "speed" in md.lower()
