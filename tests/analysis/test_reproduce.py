"""End to end: `pennate reproduce` on a coarse mesh with few steps (figures included)."""

import csv
import json
import re

import pytest


@pytest.fixture(scope="module")
def out(e2e):
    return e2e[0]


def test_results_go_to_stdout(e2e):
    _, stdout = e2e
    assert "Report:" in stdout and "claim 5:" in stdout and "held-out worst errors" in stdout


def test_the_job_says_where_its_time_went(e2e):
    """Each phase timed once, in report/timings.csv and on stdout; the shares add up to the
    job's wall time (the remainder is 'everything else', never negative)."""
    out, stdout = e2e
    with open(out / "report" / "timings.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    names = [r["phase"] for r in rows]
    for want in ("FE sweep", "reduced model: the FE profiles predicted", "cross-validation",
                 "report: the paper's figures", "everything else"):
        assert want in names and want in stdout
    assert len(set(names)) == len(names)
    shares = [float(r["share"]) for r in rows]
    assert all(s >= 0 for s in shares) and abs(sum(shares) - 1) < 0.01
    total = float(re.search(r"done in (\d+) s", stdout).group(1))
    # the CSV's tenths (0.05 each) and stdout's whole seconds (0.5) round
    assert abs(sum(float(r["seconds"]) for r in rows) - total) <= 0.05 * len(rows) + 0.5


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


E2E_ROM = {"training": ["L_A0.5", "NL10_A0.1"], "modes": 8, "indicator_modes": 4,
           "greedy_budget": 0, "calibration_runs": 0}
"""The ``e2e`` fixture's reduced-model settings (conftest), for a configuration file."""


def _toml(tables: dict) -> str:
    """A TOML file of flat tables of numbers and lists of strings."""
    out = []
    for name, table in tables.items():
        out.append(f"[{name}]")
        out += [f"{k} = {json.dumps(v)}" for k, v in table.items()]
    return "\n".join(out) + "\n"


_TIMING = re.compile(r"(\d[\d,]*(?:\.\d+)?)(\s?(?:(?:s|ms|x)\b|×))")


def _speed_tokens(*outs) -> re.Pattern:
    """The numbers of the runs' ``rom/speed.json`` as the report formats them (a table of
    them, the speed-up in its summary, the share of the target), as one pattern."""
    tokens = set()
    for out in outs:
        for v in json.loads((out / "rom" / "speed.json").read_text()).values():
            if isinstance(v, int | float) and not isinstance(v, bool):
                tokens |= {f"{v:.3g}", f"{v:,.0f}", f"{v:.1f}", f"{v:.0%}"}
    alts = "|".join(sorted((re.escape(t) for t in tokens), key=len, reverse=True))
    return re.compile(rf"(?<![\w.])({alts})(?![\w.])")


def _comparable(path, speed: re.Pattern | None = None):
    """A file's content for comparison, its run's timings taken out: JSON without its wall
    times (``speed.json`` is timings only: its keys; ``timings.csv`` only: its header, a
    resumed run times other phases), CSV without wall-time columns, the
    report's text with the numbers of seconds and speed-ups masked (and the numbers of the
    runs' ``speed`` pattern), a PDF without its creation date; anything else as bytes."""
    if path.name == "speed.json":
        return sorted(json.loads(path.read_text()))
    if path.name == "timings.csv":  # this run's phases and times: only its header compares
        return path.read_text().splitlines()[0]
    if path.suffix == ".json":
        data = json.loads(path.read_text())
        return {k: v for k, v in data.items() if "wall" not in k} if isinstance(data, dict) \
            else data
    if path.suffix == ".csv":
        rows = list(csv.reader(path.read_text().splitlines()))
        keep = [i for i, h in enumerate(rows[0]) if "wall" not in h]
        return [[r[i] for i in keep] for r in rows]
    if path.suffix in (".md", ".html"):
        text = _TIMING.sub(r"N\2", path.read_text())
        text = re.sub(r"\d+(\.\d+)?(%| times) of the target", "N of the target", text)
        return speed.sub("N", text) if speed is not None else text
    if path.suffix == ".pdf":
        return re.sub(rb"/CreationDate \(D:[^)]*\)", b"", path.read_bytes())
    if path.suffix == ".npz":
        import numpy as np

        with np.load(path) as f:
            arrays = {k: f[k] for k in f.files if k != "meta"}
            meta = json.loads(str(f["meta"])) if "meta" in f.files else None
        if meta is not None:
            meta = {k: v for k, v in meta.items() if "wall" not in k and "time" not in k}
            meta.pop("content_sha256", None)  # over the timings too
        return meta, {k: v.tobytes() for k, v in arrays.items()}
    return path.read_bytes()


@pytest.mark.slow  # four runs of the coarse main job in new processes: 3-5 min
def test_reproduce_killed_three_times_resumes_to_the_same_files(tmp_path):
    """`pennate reproduce` killed with SIGKILL at three random points and run again after
    each: the outputs equal an uninterrupted run's, every file of them (its run's timings
    apart), and no staging or temporary file is left."""
    import random
    import signal
    import subprocess
    import sys
    import time

    from tests.conftest import E2E_PROFILES
    from tests.helpers import COARSE_MESH

    toml = tmp_path / "coarse.toml"
    toml.write_text(_toml({"mesh": COARSE_MESH, "time": {"steps": 8}, "rom": E2E_ROM}))

    def cmd(out):
        return [sys.executable, "-m", "analysis.cli", "reproduce", "--config", str(toml),
                "--profiles", E2E_PROFILES, "--jobs", "1", "--out", str(out)]

    whole = tmp_path / "whole"
    t0 = time.monotonic()
    subprocess.run(cmd(whole), check=True, capture_output=True, timeout=600)
    wall = time.monotonic() - t0
    killed = tmp_path / "killed"
    rng = random.Random(20261221)
    for k in range(3):
        proc = subprocess.Popen(cmd(killed), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.1, 0.9) * wall * (k + 1) / 3)  # later each time: it resumes
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    subprocess.run(cmd(killed), check=True, capture_output=True, timeout=600)
    a = {p.relative_to(whole): p for p in whole.rglob("*") if p.is_file()}
    b = {p.relative_to(killed): p for p in killed.rglob("*") if p.is_file()}
    assert sorted(a) == sorted(b)
    speed = _speed_tokens(whole, killed)
    for rel, p in a.items():
        assert _comparable(p, speed) == _comparable(b[rel], speed), rel
    assert not [p for p in killed.rglob(".*")]
    assert not [p for p in killed.rglob("*.tmp*")]
