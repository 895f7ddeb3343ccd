"""``pennate study choices``: designs, refusal of bad keys and values before anything runs,
a two-variant study on a coarse model (claims.csv, figure, resumable, report section), and
runs that write only what the scoring needs."""

import csv
import json
import subprocess
import sys

import pytest

from analysis.studies.design import design, parse_vary
from analysis.studies.run import run_study
from fullfe.base.config import default_config
from fullfe.muscle.profiles import get_profile
from fullfe.runs.sweep import run_sweep
from tests.helpers import coarse_config

PROFILES = "L_A0.1,L_A1.0,NL5_A0.1,NL10_A0.1,NL10_A1.0"


@pytest.fixture
def no_runs(monkeypatch):
    """Fail the test if any profile is run."""
    import fullfe.runs.sweep as sweep

    def boom(*a, **k):
        raise AssertionError("a profile ran")

    monkeypatch.setattr(sweep, "run_one", boom)


@pytest.mark.parametrize("vary, match", [
    (["geometry.fibre_len=2.5"], "unknown configuration key 'geometry.fibre_len'"),
    (["geometri.fibre_length=2.5"], "unknown configuration key 'geometri.fibre_length'"),
    (["roi.A=0.5"], "'roi.A' is a list"),
    (["mesh.n_fibre=4"], "discretisation"),
    (["fibre.sigma_max=abc"], "numbers or true/false"),
    (["fibre.sigma_max"], "KEY=V1,V2"),
    (["geometry.fibre_length=-1"], "geometry.fibre_length=-1: 'geometry.fibre_length' must be"),
    (["roi.radius=0"], "'roi.radius' must be a length > 0"),
    (["solver.max_iter=2.5"], "whole numbers"),
])
def test_bad_vary_is_refused_before_anything_runs(vary, match, no_runs, tmp_path):
    with pytest.raises(ValueError, match=match.replace("(", r"\(").replace(".", r"\.")):
        run_study(tmp_path, coarse_config(steps=2), vary=vary, profiles="L_A0.1", jobs=1)
    assert not (tmp_path / "study").exists()


def test_cli_bad_vary_exit_code(tmp_path):
    cmd = [sys.executable, "-m", "analysis.cli", "study", "choices", "--out", str(tmp_path),
           "--vary", "fibre.sigma_maxx=20"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 2 and "fibre.sigma_maxx" in res.stderr, res.stderr


def test_designs():
    base = default_config()
    oat = design(base, parse_vary(["fibre.sigma_max=25,30,35", "fibre.k_c=4"]), "oat")
    assert [v.label for v in oat] == ["default", "fibre.sigma_max=25", "fibre.sigma_max=35",
                                      "fibre.k_c=4"]  # the default's own value is skipped
    assert oat[3].cfg["fibre"]["k_c"] == 4.0 and oat[3].cfg["fibre"]["sigma_max"] == 30.0
    vary = parse_vary(["geometry.fibre_length=2.5,3.5", "solver.max_iter=10,30"])
    lhs = design(base, vary, "lhs:4", seed=3)
    assert len(lhs) == 5 and lhs[0].label == "default"
    lf = sorted(v.settings["geometry.fibre_length"] for v in lhs[1:])
    assert all(2.5 <= x <= 3.5 for x in lf)
    assert [int((x - 2.5) / 0.25) for x in lf] == [0, 1, 2, 3]  # one sample per stratum
    assert all(isinstance(v.settings["solver.max_iter"], int) for v in lhs[1:])
    assert [v.hash for v in design(base, vary, "lhs:4", seed=3)] == [v.hash for v in lhs]
    with pytest.raises(ValueError, match="lhs:N"):
        design(base, vary, "lhs")
    with pytest.raises(ValueError, match="LOW,HIGH"):
        design(base, parse_vary(["fibre.k_c=1,2,3"]), "lhs:3")


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    res = run_study(out, coarse_config(steps=3), vary=["fibre.sigma_max=25"],
                    profiles=PROFILES, jobs=1)
    return out, res


def test_two_variant_study(study):
    out, res = study
    assert res.failures == [] and len(res.variants) == 2
    with open(out / "study" / "claims.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 5
    assert {r["label"] for r in rows} == {"default", "fibre.sigma_max=25"}
    assert {r["fibre.sigma_max"] for r in rows} == {"30", "25"}
    assert {r["verdict"] for r in rows} <= {"holds", "borderline", "partly", "does not hold"}
    assert all(json.loads(r["measured"]) for r in rows)
    assert all(len(r["checks"]) == int(r["passed"].split("/")[1]) for r in rows)
    for ext in ("png", "pdf"):
        assert (out / "study" / f"fig_study.{ext}").is_file()
    for v in res.variants:  # the variants apart, each with only what the scoring needs
        folder = out / "study" / v.hash / "fe" / "L_A0.1"
        assert {p.name for p in folder.iterdir()} == {"timeseries.csv", "lines.csv",
                                                      "meta.json"}


def test_study_resumes_without_running(study, no_runs):
    out, res = study
    before = (out / "study" / "claims.csv").read_text()
    again = run_study(out, coarse_config(steps=3), vary=["fibre.sigma_max=25"],
                      profiles=PROFILES, jobs=1)
    assert [v.hash for v in again.variants] == [v.hash for v in res.variants]
    assert (out / "study" / "claims.csv").read_text() == before


def test_report_section(study, tmp_path):
    from analysis.report.study import study_section

    out, _ = study
    md = "\n".join(study_section(out, tmp_path))
    assert "| claim | default |" in md and "fibre.sigma_max=25" in md
    assert (tmp_path / "fig_study.png").is_file()
    assert study_section(tmp_path, tmp_path) is None  # no study there


def test_main_report_gains_the_study_section(study, tmp_path):
    """`pennate report` on an output folder with a study: section 5, its figure embedded."""
    import shutil

    from analysis.reproduce import report

    src, res = study
    default = next(v for v in res.variants if v.label == "default")
    shutil.copytree(src / "study", tmp_path / "study")
    shutil.copytree(src / "study" / default.hash / "fe", tmp_path / "fe")
    html = report(tmp_path, coarse_config(steps=3), figures=False)
    md = (tmp_path / "report" / "report.md").read_text()
    assert "## 5. Robustness of the findings to the [choice]s" in md
    section = md.split("## 5. Robustness", 1)[1].split("## Appendix", 1)[0]
    assert "fibre.sigma_max=25" in section and "![fig_study](fig_study.png)" in section
    assert "data:image/png;base64" in html.read_text()  # the figure embedded in the HTML
    shutil.rmtree(tmp_path / "study")
    report(tmp_path, coarse_config(steps=3), figures=False)
    assert "## 5. Robustness" not in (tmp_path / "report" / "report.md").read_text()


def test_fewer_outputs_then_all_reruns(tmp_path):
    cfg = coarse_config(steps=2)
    prof = [get_profile("L_A0.1")]
    run_sweep(prof, cfg, tmp_path, jobs=1, outputs=())
    folder = tmp_path / "fe" / "L_A0.1"
    assert {p.name for p in folder.iterdir()} == {"timeseries.csv", "meta.json"}
    run_sweep(prof, cfg, tmp_path, jobs=1)  # all outputs asked: not complete, run again
    assert {"lines.csv", "snapshots.npz", "fields.pvd"} <= {p.name for p in folder.iterdir()}
    with pytest.raises(ValueError, match="unknown output"):
        run_sweep(prof, cfg, tmp_path, jobs=1, outputs=("vtk",))
