"""`pennate study nonisometric`: claims 3-5 under contractions that shorten, lengthen and
cycle, scored as the main job scores the isometric ones; resumable; its report section."""

import csv
import json

from analysis.report.document import build_markdown
from analysis.report.nonisometric import nonisometric_section, summary_lines
from analysis.studies.nonisometric import CONTRACTIONS, run_nonisometric
from tests.helpers import coarse_config


def test_the_study_scores_every_contraction_and_resumes(tmp_path):
    cfg = coarse_config(steps=6)
    study = run_nonisometric(tmp_path, cfg, jobs=1, levels=(0.3, 1.0))
    assert not study.failures
    rows = list(csv.DictReader(open(study.folder / "claims.csv")))
    assert [(r["contraction"], r["claim"]) for r in rows] == [
        (c, n) for c in CONTRACTIONS for n in ("3", "4", "5")]
    by = {(r["contraction"], r["claim"]): r for r in rows}
    # isometric: the paper's claim 4, r_s(force, strain) = +1 everywhere
    assert by[("isometric", "4")]["verdict"] == "holds"
    assert json.loads(by[("isometric", "4")]["values"])["min_rs"] >= 0.95
    # once the complex shortens under load, force and strain no longer rise together
    assert json.loads(by[("shortening", "4")]["values"])["min_rs"] < 0.95
    corr = list(csv.DictReader(open(study.folder / "correlations.csv")))
    assert {r["contraction"] for r in corr} == set(CONTRACTIONS)
    assert len(corr) == len(CONTRACTIONS) * 6 * 5 * 4  # profiles x RoIs x pairs
    assert (study.folder / "fig_nonisometric.png").stat().st_size > 10_000
    run = next((study.folder / "fe").glob("NL10_A1.0+sine_*"))
    assert (run / "length.csv").is_file()
    stamp = (run / "meta.json").stat().st_mtime_ns
    again = run_nonisometric(tmp_path, cfg, jobs=1, levels=(0.3, 1.0), figure=False)
    assert (run / "meta.json").stat().st_mtime_ns == stamp and not again.failures
    assert len(summary_lines(study.folder)) == len(CONTRACTIONS)
    md = nonisometric_section(tmp_path, tmp_path / "report")
    assert any(line.startswith("| shortening | ") for line in md)
    assert any("isometric: force–p" in line and "force–strain 1.00 (100%)" in line
               for line in md)
    assert (tmp_path / "report" / "fig_nonisometric.png").is_file()
    text = build_markdown(cfg, [], [], [], [], nonisometric=md)
    assert "## 7. Beyond isometric" in text


def test_a_query_with_a_length_history_is_answered_by_the_fe(tmp_path, capsys):
    """Without a reduced model of length histories (`pennate rom train --lengths`),
    `pennate query --length` says so and the FE answers (source fe, length.csv); with
    --no-fallback there is no answer, status 1, UNTRUSTED, nothing written; a bad length
    history is status 2."""
    from analysis.cli import main
    from tests.helpers import COARSE_MESH

    cfg = tmp_path / "coarse.toml"
    cfg.write_text("[mesh]\n" + "".join(f"{k} = {v}\n" for k, v in COARSE_MESH.items())
                   + "[time]\nsteps = 6\n")
    common = ["query", "--profile", "L_A0.5", "--config", str(cfg), "--out", str(tmp_path)]
    assert main([*common, "--length", "ramp:v=0.5", "--no-fallback"]) == 1
    assert "UNTRUSTED" in capsys.readouterr().err and not (tmp_path / "query").exists()
    assert main([*common, "--length", "ramp:v=0.5"]) == 0
    out = capsys.readouterr()
    assert "from the FE (no reduced model of length histories)" in out.out
    folder = tmp_path / "query" / "L_A0.5+ramp_v0.5_onset0.5"
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["source"] == "fe" and meta["length"] == "ramp:v=0.5,onset=0.5"
    assert (folder / "length.csv").is_file() and (folder / "timeseries.csv").is_file()
    assert main([*common, "--length", "ramp:v=500"]) == 2
