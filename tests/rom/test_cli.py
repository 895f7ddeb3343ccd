"""`pennate rom train` / `pennate query` on a tiny model: provenance, the greedy training,
the calibrated error model, the FE fallback of an untrusted answer."""

import csv
import json

import numpy as np
import pytest

from fullfe.base.layout import rom_file as rom_path
from fullfe.muscle.history import COLUMNS
from fullfe.muscle.model import build_model
from fullfe.muscle.profiles import get_profile
from rom.estimate.envelope import turns
from rom.query import envelope_warnings, query
from rom.reduction.io import load_rom, read_meta
from rom.reduction.settings import RomSettings
from rom.training.greedy import GreedyState, _score, add_pair, informative
from rom.training.pipeline import train
from tests.helpers import TRAINED_PROFILES as TRAIN
from tests.helpers import TRAINED_ROM as ROM
from tests.helpers import coarse_config, history_of


def test_train_writes_provenance_and_calibration(trained):
    fom, out = trained
    meta = read_meta(rom_path(out))
    assert meta["config_hash"] == fom.hash and meta["modes"] == 12
    assert meta["training_profiles"][:4] == list(TRAIN) and meta["settings"]["modes"] == 12
    assert meta["greedy"]["fe_runs"] == 2 and len(meta["greedy"]["iterations"]) == 2
    assert len(meta["calibration"]["histories"]) >= 6  # greedy's and the held-out Table 4
    # the calibration runs: candidates the greedy did not run, calibrating and never trained on
    extra = meta["calibration_runs"]
    assert len(extra) == 2 and set(extra) <= set(meta["calibration"]["histories"])
    assert not set(extra) & set(meta["training_profiles"])
    assert meta["config"] == fom.cfg
    model = load_rom(out)  # rebuilt from the file alone, error model included
    assert model.n_modes == 12 and model.reductor.error_model is not None


def test_query_matches_fe_columns_and_records_its_source(trained):
    fom, out = trained
    res = query(fom, "NL10_A0.3", rom_path(out), out, verify=True)
    folder = out / "query" / "NL10_A0.3"
    with open(folder / "timeseries.csv") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == COLUMNS and len(rows) == 12
    assert np.allclose([float(r[0]) for r in rows[1:]], fom.times())
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["source"] == res.source and meta["converged"] is True
    est = meta["estimate"]
    # the estimate is the reduced answer's; the FE answers when it is not trusted
    assert set(est["upper"]) == {"force", "strain", "p"}
    assert est["trusted"] == (res.source == "rom") and res.trusted
    assert res.errors["force"] < 0.05  # the reduced answer's: 12 modes, tiny model
    assert res.lines()[0].startswith("NL10_A0.3: peak force")


def test_a_deliberately_bad_model_is_not_trusted_and_its_bound_covers_its_error(
        trained, tmp_path, capsys):
    """A model of 2 modes, trained and calibrated as any other: a query is not trusted, its
    upper bound covers the error measured against the FE, and the FE answers; with
    `--no-fallback` the command exits with status 1 and says UNTRUSTED."""
    from analysis.cli import main

    fom, out = trained
    bad = tmp_path / "bad"
    (bad / "fe").mkdir(parents=True)
    for p in (out / "fe").iterdir():
        (bad / "fe" / p.name).symlink_to(p, target_is_directory=True)
    settings = RomSettings.from_config(fom.cfg).replace(modes=2, indicator_modes=2,
                                                        greedy_budget=0, calibration_runs=0)
    train(fom, bad, settings)
    res = query(fom, "NL5_A0.5", rom_path(bad), tmp_path, verify=True)
    assert not res.solution.estimate.trusted and res.source == "fe"
    assert res.errors["force"] > 0.01  # bad indeed: beyond the force target
    upper = res.solution.estimate.upper
    for g, qs in (("force", ("force",)), ("p", ("p",)), ("strain", ("e1", "gmax", "evol"))):
        assert max(res.errors[q] for q in qs) <= upper[g], (g, upper)
    toml = tmp_path / "coarse.toml"
    toml.write_text("[mesh]\n" + "".join(f"{k} = {v}\n" for k, v in fom.cfg["mesh"].items())
                    + f"[time]\nsteps = {fom.times().size - 1}\n")
    capsys.readouterr()
    status = main(["query", "--profile", "NL5_A0.5", "--rom", str(rom_path(bad)), "--out",
                   str(tmp_path), "--config", str(toml), "--no-fallback", "--local"])
    assert status == 1 and "UNTRUSTED" in capsys.readouterr().out


def test_an_untrusted_answer_goes_to_the_fe(trained, tmp_path):
    """A model without an error model can never be trusted: the query runs the FE (and
    writes its answer); with --no-fallback it returns the reduced answer, marked."""
    fom, out = trained
    bare = load_rom(out).reductor
    bare.error_model = None
    from rom.reduction.io import save_reductor

    path = save_reductor(tmp_path / "bare.npz", bare, **{k: v for k, v in read_meta(
        rom_path(out)).items() if k not in ("format", "config_hash", "config", "version",
                                            "packages", "n_modes", "n_points")})
    res = query(fom, "L_A0.3", path, tmp_path)
    assert res.source == "fe" and res.trusted
    fe_force = np.array([float(r[2]) for r in list(csv.reader(open(
        tmp_path / "query" / "L_A0.3" / "timeseries.csv")))[1:]])
    np.testing.assert_allclose(fe_force, res.history.force, rtol=1e-9)
    raw = query(fom, "L_A0.3", path, tmp_path, fallback=False)
    assert raw.source == "rom" and not raw.trusted and "UNTRUSTED" in raw.lines()[0]
    meta = json.loads((tmp_path / "query" / "L_A0.3" / "meta.json").read_text())
    assert meta["source"] == "rom" and meta["estimate"]["trusted"] is False


def test_an_answer_outside_the_envelope_is_never_trusted(trained):
    """Beyond the training's peak, rate or reversals (an oscillating history) an answer is
    untrusted, whatever its error model says, and the reasons name what it exceeds."""
    fom, out = trained
    meta = read_meta(rom_path(out))
    t = fom.times()
    assert set(meta["envelope"]) == {"A0", "rate", "turns"}
    assert envelope_warnings(get_profile("linear:A0=0.05"), meta, t) == []
    f = min(20, (t.size - 1) // 5)  # five samples a cycle on the model's grid
    fast, oscillating = "nonlinear:k=40,A0=1.0", f"sine:A0=0.3,f={f}"
    assert turns(get_profile(oscillating)(t)) > meta["envelope"]["turns"]
    assert any("rate" in m for m in envelope_warnings(get_profile(fast), meta, t))
    assert any("reversals" in m for m in envelope_warnings(get_profile(oscillating), meta, t))
    model = load_rom(out)
    for spec, why in ((fast, "rate"), (oscillating, "reversals")):
        est = model.solve(get_profile(spec)).estimate
        assert not est.trusted
        assert any(r.startswith("outside the training") and why in r for r in est.reasons)


def test_train_without_fe_results_is_a_clear_error(tmp_path, trained):
    fom, _ = trained
    with pytest.raises(ValueError, match="run `pennate fe"):
        train(fom, tmp_path, RomSettings.from_config(fom.cfg).replace(training=("L_A0.1",)))


def test_train_refuses_results_of_another_configuration(trained):
    _, out = trained
    other = build_model(coarse_config(steps=10, rom=ROM, fibre={"sigma_max": 20.0}))
    with pytest.raises(ValueError, match="not computed with this configuration"):
        train(other, out)


def test_settings_are_validated():
    cfg = coarse_config()
    base = RomSettings.from_config(cfg)
    for change, match in (({"modes": 0}, "rom.modes"),
                          ({"cubature_rtol": -1.0}, "rom.cubature_rtol"),
                          ({"training": ("L_A0.9",)}, "L_A0.9"),
                          ({"training": ("L_A0.1", "L_A0.1")}, "twice"),
                          ({"normalize": "yes"}, "rom.normalize")):
        with pytest.raises(ValueError, match=match):
            base.replace(**change)
    with pytest.raises(ValueError, match="unknown key.*modez"):
        RomSettings.from_config({**cfg, "rom": {**cfg["rom"], "modez": 3}})


def test_a_history_without_activation_is_neither_run_nor_calibrated_on():
    """``random:seed=20`` stays at zero: its answer is the rest state, exactly. The greedy
    spends no FE run on it, and it is no calibration pair (no force to be off by)."""
    from types import SimpleNamespace

    t = np.linspace(0.0, 1.0, 11)
    a = np.array([get_profile("random:seed=20")(x) for x in t])
    assert np.all(a == 0)
    zero = history_of(t, a, np.zeros_like(t), lambda r, q: 0.0)
    sol = SimpleNamespace(history=zero, all_converged=True, estimate=None)
    assert _score(sol, None) == 0.0
    state = GreedyState([])
    assert not informative(SimpleNamespace(history=zero))
    assert not add_pair(state, sol, SimpleNamespace(history=zero), "random_20") and not state.X
    active = history_of(t, t, 0.1 * t, lambda r, q: 0.0)
    assert informative(SimpleNamespace(history=active))
    assert _score(SimpleNamespace(history=active, all_converged=True, estimate=None),
                  None) == np.inf  # no estimate: the worst, as before


def test_step_costs_time_and_count_each_piece_at_the_models_points(trained):
    """`rom.bench.costs` (the bench's table of where a step's time goes): each piece at the model's
    own point sets, XLA's count of the tangent's operations at least that of its projection
    alone (2 x 8P x r^2 for P Newton points and r modes: counted here independently), the
    observers' points those of the force, RoI and indicator sets, and the solve's evaluations
    at least one per step."""
    from rom.bench.costs import OBSERVERS, step_costs

    _, out = trained
    model = load_rom(rom_path(out))
    c = step_costs(model, "NL5_A0.5", repeat=2)
    p, op = c["pieces"], model.op
    P, r = op.n_points, model.n_modes
    assert p["residual"]["points"] == p["residual and tangent"]["points"] == P
    assert p[OBSERVERS]["points"] == (sum(x.size for x in op.indicator) + op.roi.size
                                      + sum(x.size for x in op.force))
    assert sum(x.size for x in op.indicator) > 0
    assert p["residual and tangent"]["mflop"] * 1e6 >= 2 * 8 * P * r * r
    assert p["residual and tangent"]["mflop"] > p["residual"]["mflop"] > 0
    assert all(np.isfinite(x["ms"]) and x["ms"] > 0 and x["mb"] > 0 for x in p.values())
    assert c["steps"] >= model.times.size and c["evaluations"] >= c["steps"]
    assert 1 <= c["tangents"] <= c["evaluations"]
    assert c["floor_ms"] > 0 and c["pieces_ms"] > 0


def test_compile_seconds_are_the_first_solve_less_a_warm_one_never_negative():
    """speed.json's compile_s: the first solve less the best warm solve of the same profile;
    a program compiled before in the process gives noise around 0, reported as 0."""
    from types import SimpleNamespace

    from rom.training.pipeline import compile_seconds

    walls = iter([0.30, 0.25])
    model = SimpleNamespace(solve=lambda name: SimpleNamespace(wall_s=next(walls)))
    assert compile_seconds(model, "L_A0.1", 5.25) == 5.0
    walls = iter([0.30, 0.31])
    assert compile_seconds(model, "L_A0.1", 0.29) == 0.0


def test_a_small_validation_reports_no_misses_and_its_bounds(trained, tmp_path):
    """`pennate bench rom --validate`'s validation, small (six histories of the validation
    set and the oscillating ones beyond the training, on the coarse model): no answer outside
    the targets is trusted, the summary says how many were flagged, and the
    summary's coverage is the rows' (an infinite bound, outside the envelope, covers any, and
    such an answer is never trusted). On the calibration histories themselves every error
    lies under its bound."""
    from rom.estimate.calibration import ErrorModel
    from rom.training.validate import validate

    fom, out = trained
    work = tmp_path / "v"
    (work / "rom").mkdir(parents=True)
    model = load_rom(out)
    summary = validate(model, fom, work, n=6, jobs=2)
    assert summary["histories"] == 10 and summary["misses"] == 0
    assert summary["converged"] == 10
    rows = list(csv.DictReader(open(work / "rom" / "validation" / "validation.csv")))
    assert {r["history"] for r in rows} >= {"sine_A0.8_f4", "sine_A0.6_f12"}
    for g, b in summary["bounds"].items():  # what the summary says is what the rows hold
        true = np.array([float(r[f"true_{g}"]) for r in rows])
        upper = np.array([float(r[f"upper_{g}"]) for r in rows])
        assert b["outside"] == int(np.sum(np.isinf(upper) & (true > 0)))
        assert b["coverage"] == pytest.approx(np.mean((upper >= true)[true > 0]))
        assert all(r["trusted"] == "False" for r, u in zip(rows, upper, strict=True)
                   if np.isinf(u))  # no bound: never trusted
    em: ErrorModel = model.reductor.error_model
    for x, e in zip(em.X, 10.0 ** em.Y, strict=True):
        up = em.predict(x)[1]
        assert all(e[i] <= up[g] * (1 + 1e-9) for i, g in enumerate(("force", "strain", "p")))


def test_the_cost_table_never_prints_a_negative_loop_share(capsys):
    """Pieces jitted alone can cost more than inside the solve: then the bench says that it
    measured nothing outside them instead of a negative share; else it prints the share."""
    from rom.bench.costs import print_costs

    c = {"profile": "x", "steps": 10, "evaluations": 20, "tangents": 10, "floor_ms": 50.0,
         "pieces_ms": 300.0,
         "pieces": {"residual": {"points": 1, "ms": 1.0, "mflop": 1.0, "mb": 1.0}}}
    print_costs(c, fe_s=2.0, solve_s=0.25)
    said = capsys.readouterr().out
    assert "measures nothing outside them" in said and "-" not in said.split("ms;")[1]
    print_costs(c, fe_s=2.0, solve_s=0.35)
    assert "outside them 50 ms (14 %)" in capsys.readouterr().out
