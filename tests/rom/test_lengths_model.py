"""The reduced model of length histories (rom.training.lengths): trained, calibrated and
validated on contractions that move the grip, answering `pennate query --length` where it
trusts itself and handing the rest to the FE.

The tests of a trained model are marked slow: training the tiny coarse model costs about
100 s from a cold compilation cache, beyond the fast suite's budget. Run them with
``pytest -m slow tests/rom/test_lengths_model.py`` (7 passed, 106 s, cold cache)."""

import json

import numpy as np
import pytest

from fullfe.muscle.lengths import get_length, split_contraction
from rom.estimate.envelope import ISOMETRIC_ONLY, PASSIVE, length_beyond, length_envelope
from tests.conftest import coarse_config

ROM = {"modes": 8, "indicator_modes": 4, "length_greedy_budget": 2, "length_modes": 8,
       "greedy_candidates": 9, "length_greedy_per_iteration": 2, "calibration_runs": 9,
       "length_calibration_runs": 9,
       "training": ["L_A0.5", "NL10_A0.5", "NL10_A1.0"]}


def test_a_contraction_spec_splits_into_its_activation_and_length():
    assert split_contraction("rhr:A0=0.6+ramp:v=0.5") == ("rhr:A0=0.6", "ramp:v=0.5")
    assert split_contraction("NL10_A0.3") == ("NL10_A0.3", None)
    with pytest.raises(ValueError, match="expected '<activation>\\+<length>'"):
        split_contraction("NL10_A0.3+")


def test_the_length_envelope_bounds_extremes_speed_and_reversals():
    t = np.linspace(0.0, 1.0, 101)
    ramp = get_length("ramp:v=0.5,onset=0.5")(t)
    env = length_envelope([(np.zeros_like(t), t), (ramp, t)])
    assert env["dL_min"] == 0.0 and env["dL_max"] == pytest.approx(0.25)
    assert env["dL_rate"] == pytest.approx(0.5) and env["dL_turns"] == 0
    assert length_beyond(ramp, t, env) == [] and length_beyond(None, t, env) == []
    assert length_beyond(0.5 * ramp, t, env) == []
    faster = length_beyond(get_length("ramp:v=1,onset=0.5")(t), t, env)
    assert any("speed of the grip" in r for r in faster)
    assert any("lengthening to" in r for r in faster)
    assert any("shortening to" in r for r in length_beyond(-ramp, t, env))
    assert any("reversals" in r for r in length_beyond(get_length("sine:amp=0.1,f=1")(t), t,
                                                       env))
    passive = length_beyond(ramp, t, env, activation=np.zeros_like(t))
    assert passive == [PASSIVE] and length_beyond(ramp, t, env, activation=t) == []
    assert length_beyond(np.zeros_like(t), t, env, activation=np.zeros_like(t)) == []
    iso = {"A0": 1.0, "rate": 1.0, "turns": 0.0}  # a model trained on isometric histories
    assert length_beyond(ramp, t, iso) == [ISOMETRIC_ONLY]
    assert length_beyond(np.zeros_like(t), t, iso) == []


@pytest.fixture(scope="module")
def lengths_model(tmp_path_factory):
    from fullfe.muscle.model import build_model
    from rom.training.lengths import lengths_file, train_lengths

    out = tmp_path_factory.mktemp("lengths")
    fom = build_model(coarse_config(steps=6, rom=ROM))
    path = train_lengths(fom, out, jobs=1)
    assert path == lengths_file(out)
    return fom, out, path


@pytest.mark.slow
def test_the_model_of_length_histories_is_trained_on_them(lengths_model):
    from rom.reduction.io import load_reductor, read_meta

    fom, out, path = lengths_model
    meta = read_meta(path)
    assert meta["lifted"] is True
    training = meta["greedy"]["training"]
    assert sum("+" in n for n in training) >= 4  # two seeds and the greedy's two
    assert {"L_A0.5", "NL10_A0.5"} <= set(training)  # and the isometric seeds
    env = meta["envelope"]
    assert env["dL_min"] < 0.0 < env["dL_max"] and env["dL_rate"] > 0 and env["dL_turns"] >= 1
    assert len(meta["calibration"]["histories"]) >= 6
    red = load_reductor(path, fom)
    assert red.lifted and red.error_model is not None
    # the FE runs are resumable: a second call finds the model up to date
    from rom.training.lengths import train_lengths

    stamp = path.stat().st_mtime_ns
    assert train_lengths(fom, out, jobs=1) == path and path.stat().st_mtime_ns == stamp


@pytest.mark.slow
def test_its_answers_carry_bounds_inside_the_envelope_and_none_beyond(lengths_model):
    from rom.reduction.io import load_reductor, read_meta

    fom, _, path = lengths_model
    model = load_reductor(path, fom).reduce()
    meta = read_meta(path)
    env = meta["envelope"]
    # one of its calibration runs: inside the envelope and the calibrated range by
    # construction (the grip's speed and excursion are range-checked on both sides)
    from fullfe.muscle.profiles import get_profile
    from fullfe.runs.run import run_name
    from rom.training.lengths import candidate_contractions

    T = float(fom.cfg["time"]["duration"])
    cal = set(meta["calibration"]["histories"])
    spec = next(c for c in candidate_contractions(ROM["greedy_candidates"])
                if run_name(get_profile(split_contraction(c)[0], duration=T),
                            get_length(split_contraction(c)[1], duration=T)) in cal)
    inside = model.solve(*model.contraction(spec))
    assert inside.all_converged and inside.estimate is not None
    assert all(np.isfinite(v) for v in inside.estimate.upper.values())
    fast = 2.0 * env["dL_rate"]
    beyond = model.solve("NL10_A0.3", length=get_length(f"ramp:v={fast:g},onset=0.8"))
    assert not beyond.estimate.trusted
    assert any("speed of the grip" in r for r in beyond.estimate.reasons)
    assert all(np.isinf(v) for v in beyond.estimate.upper.values())
    # several contractions in one call, isometric ones among them as ΔL = 0 (one program;
    # that ΔL = 0 is the isometric solve bit for bit, test_galerkin holds)
    many = model.solve_many([spec, "NL10_A0.3"])
    assert np.array_equal(many[0].history.force, inside.history.force)
    still = model.solve("NL10_A0.3", length=np.zeros(model.times.size))
    assert np.array_equal(many[1].history.force, still.history.force)


@pytest.mark.slow
def test_a_length_query_is_answered_by_it_or_by_the_fe_with_the_reason(lengths_model):
    from rom.query import query_length

    fom, out, path = lengths_model
    res = query_length(fom, "NL10_A0.3", "ramp:v=0.3,onset=0.5", out)
    meta = json.loads((res.folder / "meta.json").read_text())
    assert res.solution is not None and meta["estimate"] is not None
    if res.solution.estimate.trusted:
        assert res.source == meta["source"] == "rom" and meta["why"] is None
    else:  # the FE under the same history, and why
        assert res.source == meta["source"] == "fe" and "not trusted" in meta["why"]
    assert (res.folder / "length.csv").is_file()
    header = (res.folder / "length.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t", "dL", "mtc_length", "mtc_velocity"]
    fast = query_length(fom, "NL10_A0.3", "ramp:v=3,onset=0.8", out)
    assert fast.source == "fe" and "speed of the grip" in json.loads(
        (fast.folder / "meta.json").read_text())["why"]
    untrusted = query_length(fom, "NL10_A0.3", "ramp:v=3,onset=0.8", out, fallback=False)
    assert untrusted.source == "rom" and not untrusted.trusted


@pytest.mark.slow
def test_its_validation_scores_every_held_out_mixed_history(lengths_model):
    from fullfe.base.io import read_csv
    from fullfe.muscle.profiles import get_profile
    from fullfe.runs.run import run_name
    from rom.training.lengths import validate_lengths, validation_contractions

    fom, out, _ = lengths_model
    summary = validate_lengths(fom, out, n=4, jobs=1)
    header, rows = read_csv(out / "rom" / "lengths" / "validation" / "validation.csv")
    names = []
    for spec in validation_contractions(4):
        act, length = split_contraction(spec)
        names.append(run_name(get_profile(act), get_length(length)))
    assert [r[0] for r in rows] == names and all("+" in n for n in names)
    assert summary["histories"] == 4 and summary["converged"] == 4
    col = {h: i for i, h in enumerate(header)}
    trusted = [r[col["trusted"]] == "True" for r in rows]
    within = [r[col["within"]] == "True" for r in rows]
    assert summary["misses"] == sum(t and not w for t, w in zip(trusted, within, strict=True))
    assert summary["flagged"] == sum(not t for t in trusted)


@pytest.mark.slow
def test_the_explorer_draws_its_answer_with_the_work_loop(lengths_model, monkeypatch):
    """`pennate explore` beside a model of length histories (``rom/lengths/rom.npz`` next to
    the main ``rom/rom.npz``) loads it; a contraction it trusts is drawn from its answer: the
    work loop over the grip's motion, the force its solve's, the belly map on the moved
    grip. (Whether this tiny model trusts an answer is not the point: the trusted branch is
    taken here by declaring it trusted.)"""
    import shutil

    from analysis.explore import app as explore
    from analysis.explore.session import Session
    from fullfe.muscle.profiles import get_profile

    fom, out, path = lengths_model
    main = out / "rom" / "rom.npz"
    shutil.copy(path, main)  # any model file serves as the main one here
    session = Session.from_file(main)
    assert session.lengths is not None and session.lengths.reductor.lifted
    monkeypatch.setattr(explore, "distrust", lambda sol: None)
    length = get_length("ramp:v=0.3,onset=0.5", session.duration)
    view = explore.length_views(session, get_profile("NL10_A0.3"), length, "p", ["D"], None)
    assert "the reduced model of length histories" in view["timing"]
    entry = session.entry(view["current"]["key"])
    loop = view["loop_fig"]["data"][0]
    L, F = np.array(loop["x"]), np.array(loop["y"])
    assert np.ptp(L) == pytest.approx(0.15) and np.array_equal(F, entry.solution.history.force)
    u, _ = session.fields(entry)
    top = fom.problem.boundary_nodes("top")
    assert np.allclose(u[:, top, 1], length(entry.solution.history.times)[:, None])
