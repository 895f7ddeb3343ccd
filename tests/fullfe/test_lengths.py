"""Contractions that shorten and lengthen: the length history as a second input.

Checked against things independent of the code under test: the paper's Hill law (Eqs. 5-8,
written again here) at a material point; the force-velocity relation's shape and the sign of a
work loop's net work in the whole complex."""

import csv

import numpy as np
import pytest

from fullfe.base.config import load_config
from fullfe.materials import drive, muscle_from_config
from fullfe.muscle.families import smoothstep
from fullfe.muscle.geometry import geometry_from_config
from fullfe.muscle.lengths import get_length, reference_length
from fullfe.muscle.model import build_model
from fullfe.muscle.profiles import Profile, get_profile
from fullfe.runs.run import run_profile
from tests.helpers import COARSE_MESH, coarse_config

# --- the law, from the paper (Eqs. 6 and 8), independently of fullfe.materials.fibre


def f_L(ls):
    if ls < 0.4 or ls > 1.6:
        return 0.0
    if ls <= 0.6:
        return 9.0 * (ls - 0.4) ** 2
    if ls <= 1.4:
        return 1.0 - 4.0 * (1.0 - ls) ** 2
    return 9.0 * (ls - 1.6) ** 2


def f_V(rate, fib):
    r = rate / fib["rate_min"]
    if rate <= 0.0:  # shortening: r >= 0, no force beyond the maximum rate
        return 0.0 if r > 1.0 else (1.0 - r) / (1.0 + fib["k_c"] * r)
    return fib["d"] - (fib["d"] - 1.0) * (1.0 + r) / (1.0 - fib["k_c"] * fib["k_e"] * r)


@pytest.mark.parametrize("rate", [-8.0, -2.0, -0.3, 0.3, 2.0, 40.0])
def test_constant_velocity_stretch_at_a_point_follows_the_hill_law(rate):
    """Along the fibre, an isochoric stretch at a constant rate: the active Cauchy stress (a
    history at activation a less the same history at 0) is sigma_max (lam/lam0) a f_L f_V at
    the backward-difference rate, to round-off; beyond the maximum shortening rate it is 0,
    and fast lengthening approaches the eccentric plateau."""
    cfg = load_config()
    fib = cfg["fibre"]
    N2 = geometry_from_config(cfg).fibre_direction()
    mat = muscle_from_config(cfg, N=N2)
    N = np.array([N2[0], N2[1], 0.0])
    M = np.array([-N2[1], N2[0], 0.0])
    t = np.linspace(0.0, 0.2 / abs(rate), 11)  # lam* from 0.93, within f_L's range
    lam = 1.3 + rate * t
    F = np.array([l * np.outer(N, N) + np.outer(M, M) / l + np.diag([0, 0, 1.0])
                  for l in lam])
    a = 0.7
    active = np.einsum("i,kij,j->k", N, drive(mat, F, t, a).sigma - drive(mat, F, t, 0.0).sigma,
                       N)
    lam0 = fib["lambda_opt"]
    expect = [0.0 if k == 0 else fib["sigma_max"] * (lam[k] / lam0) * a * f_L(lam[k] / lam0)
              * f_V((lam[k] - lam[k - 1]) / (t[k] - t[k - 1]), fib) for k in range(t.size)]
    expect[0] = fib["sigma_max"] * (lam[0] / lam0) * a * f_L(lam[0] / lam0)  # rate 0 at start
    assert np.allclose(active, expect, rtol=1e-12, atol=1e-12 * fib["sigma_max"])
    fv = active[-1] / (fib["sigma_max"] * lam[-1] / lam0 * a * f_L(lam[-1] / lam0))
    if rate < fib["rate_min"]:
        assert fv == 0.0
    if rate > 20.0:  # Eq. 8's plateau as the rate grows: d + (d - 1)/(k_c k_e)
        plateau = fib["d"] + (fib["d"] - 1.0) / (fib["k_c"] * fib["k_e"])
        assert 0.95 * plateau < fv < plateau


def test_specs_parse_and_bad_ones_name_the_value(tmp_path):
    assert get_length(None).isometric and get_length("isometric").isometric
    ramp = get_length("ramp:v=-2")
    assert ramp.name == "ramp_v-2_onset0.5" and ramp(0.25) == 0.0 and ramp(1.0) == -1.0
    assert ramp.velocity(0.75) == -2.0
    hold = get_length("ramphold:dL=0.4,onset=0.2,ramp=0.4")
    assert hold(0.4) == pytest.approx(0.2) and hold(0.9) == pytest.approx(0.4)
    sine = get_length("sine:amp=0.1,f=2")
    assert sine(0.125) == pytest.approx(0.1) and sine.velocity(0.0) == pytest.approx(
        0.1 * 4 * np.pi)
    for bad, match in [("ramp", "missing v"), ("ramp:v=fast", "is not a number"),
                       ("ramp:v=99", r"outside the allowed range \[-50, 50\]"),
                       ("ramp:w=1", "allowed for ramp: v, onset"),
                       ("ramphold:dL=1,onset=0.8,ramp=0.5", "onset \\+ ramp"),
                       ("walk:v=1", "unknown length history 'walk:v=1'")]:
        with pytest.raises(ValueError, match=match):
            get_length(bad)
    path = tmp_path / "moved.csv"
    path.write_text("t,dL\n0,0.1\n1,0\n")
    with pytest.raises(ValueError, match="dL at t = 0 must be 0"):
        get_length(str(path))
    path.write_text("t,dL\n0,0\n0.5,nan\n1,0\n")
    with pytest.raises(ValueError, match="data row 2 is not finite"):
        get_length(str(path))
    path.write_text("t,dL\n0,0\n0.5,-0.2\n1,-0.2\n")
    csv_length = get_length(str(path))
    assert csv_length.name.startswith("moved_") and csv_length(0.25) == pytest.approx(-0.1)
    path.write_text("t,dL\n0,0\n0.5,-0.3\n1,-0.3\n")  # same file, new content: a new name
    assert get_length(str(path)).name not in (csv_length.name, "moved")


def test_the_isometric_problem_is_the_models_own_and_too_far_is_an_error():
    fom = build_model(coarse_config(steps=4))
    assert fom.problem_for(None) is fom.problem
    assert fom.problem_for(get_length("isometric")) is fom.problem
    L0 = reference_length(fom.geometry)
    with pytest.raises(ValueError, match=r"allowed: within ±1\.2\d* cm \(0\.1 of its reference"):
        fom.problem_for(get_length(f"ramphold:dL={-0.15 * L0:.3f}"))


@pytest.fixture(scope="module")
def coarse():
    return build_model(coarse_config(steps=20))


def _force(fom, profile, spec):
    rec = {}
    run_profile(fom, profile, recorder=rec, length=get_length(spec))
    return rec["history"]


def test_force_velocity_of_the_complex(coarse):
    """Constant-velocity ramps over the last tenth of a tetanus, the force at their end
    against the isometric force at the same length (reached early and held): below 1 when
    shortening, above when lengthening, rising with the speed and bending over below the
    fibre law's eccentric plateau d (the literature's normalised force-velocity curve)."""
    tetanus = get_profile("step:A0=1,onset=0,rise=0.1")
    ratios = {}
    for v in (-1.0, 1.0, 4.0, 11.0):
        ramp = _force(coarse, tetanus, f"ramp:v={v},onset=0.9").force[-1]
        held = _force(coarse, tetanus, f"ramphold:dL={0.1 * v},onset=0,ramp=0.3").force[-1]
        ratios[v] = ramp / held
    r = np.array([ratios[v] for v in sorted(ratios)])
    assert r[0] < 1.0 < r[1] and np.all(np.diff(r) > 0)
    slopes = np.diff(r[1:]) / np.diff([1.0, 4.0, 11.0])
    assert slopes[1] < slopes[0] and r[-1] < load_config()["fibre"]["d"]


def test_a_work_loop_does_work_when_active_while_shortening(coarse):
    """A sinusoidal length change, the muscle stimulated while it shortens: positive net work
    by the muscle, -∮F dL; stimulated while it lengthens: negative (it absorbs work)."""
    t = np.linspace(0.0, 1.0, 201)
    work = {}
    for name, (lo, hi) in {"shortening": (0.3, 0.7), "lengthening": (0.78, 0.98)}.items():
        a = smoothstep((t - lo) / 0.05) * (1.0 - smoothstep((t - hi + 0.05) / 0.05))
        prof = Profile(name=name, family="csv", A0=float(a.max()), times=tuple(t),
                       values=tuple(a))
        h = _force(coarse, prof, "sine:amp=0.1,f=1")
        dL = get_length("sine:amp=0.1,f=1")(h.times)
        work[name] = -np.sum(0.5 * (h.force[1:] + h.force[:-1]) * np.diff(dL))
    assert work["shortening"] > 0.0 > work["lengthening"]


def test_pennate_fe_with_a_length_history_writes_its_own_folder(tmp_path):
    """`pennate fe --length`: the run's folder is named after both histories and holds
    length.csv; the isometric folder of the same profile is left alone; a bad history is
    one clear error (exit status 2) before any run."""
    from analysis.cli import main

    cfg = tmp_path / "coarse.toml"
    cfg.write_text("[mesh]\n" + "".join(f"{k} = {v}\n" for k, v in COARSE_MESH.items())
                   + "[time]\nsteps = 6\n")
    out = tmp_path / "out"
    assert main(["fe", "--profiles", "L_A0.5", "--config", str(cfg), "--out", str(out),
                 "--jobs", "1", "--length", "ramp:v=0.5", "--outputs", "none"]) == 0
    folder = out / "fe" / "L_A0.5+ramp_v0.5_onset0.5"
    rows = list(csv.DictReader(open(folder / "length.csv")))
    assert float(rows[-1]["dL"]) == pytest.approx(0.25)
    assert float(rows[-1]["mtc_velocity"]) == 0.5 and "D_stretch_rate" in rows[0]
    assert not (out / "fe" / "L_A0.5").exists()
    assert main(["fe", "--profiles", "L_A0.5", "--config", str(cfg), "--out", str(out),
                 "--length", "sine:amp=3"]) == 2
    # beside the isometric run of the same profile, the isometric analyses read that one
    assert main(["fe", "--profiles", "L_A0.5", "--config", str(cfg), "--out", str(out),
                 "--jobs", "1", "--outputs", "none"]) == 0
    from analysis.findings.results import load_all

    results = load_all(out)
    assert list(results) == ["L_A0.5"] and "length" not in results["L_A0.5"].meta
    names = [r["profile"] for r in csv.DictReader(open(out / "fe" / "summary.csv"))]
    assert sorted(names) == ["L_A0.5", "L_A0.5+ramp_v0.5_onset0.5"]


def test_an_afterloaded_isotonic_contraction_holds_the_force_at_the_load(coarse):
    """On its stop until the force reaches the load, then shortening with the force equal to
    the load; back on the stop as the activation falls; identical to the isometric run while
    it has not lifted, and throughout for a load above the isometric peak; a load the
    complex cannot hold within [length] max_change is a clear failure."""
    from fullfe.fem.quasistatic import StepFailure
    from fullfe.muscle.isotonic import FORCE_RTOL

    prof = get_profile("rhr:A0=1,ramp=0.3,hold=0.4,release=0.2")
    iso = _force(coarse, prof, "isometric").force
    rec = {}
    run_profile(coarse, prof, recorder=rec, length=get_length("isotonic:load=0.5"))
    force = rec["history"].force
    dL = np.array([u[rec["recorder"].top_node, 1] for u in rec["recorder"].u])
    lifted = dL < 0.0
    first = int(np.argmax(lifted))
    assert lifted.any() and not lifted[-1] and np.all(dL <= 0.0)
    assert np.array_equal(force[:first], iso[:first]) and iso[first] > 0.5
    assert np.allclose(force[lifted], 0.5, rtol=10 * FORCE_RTOL, atol=0.0)
    assert np.all(force[~lifted][first:] <= 0.5 * (1 + FORCE_RTOL))
    assert dL.min() < -0.05  # it shortened
    heavy = _force(coarse, prof, "isotonic:load=2").force
    assert np.array_equal(heavy, iso)
    tight = build_model(coarse_config(steps=20, length={"max_change": 0.005}))
    with pytest.raises(StepFailure, match=r"would shorten the complex by more than 0\.06"):
        run_profile(tight, prof, length=get_length("isotonic:load=0.5"))


def test_a_sweep_takes_one_length_history_per_profile(tmp_path):
    """`run_sweep(..., length=[...])`: each profile under its own history (None:
    isometric), in one sweep, each in its own folder; a list of the wrong size, or a bad
    history among them, is one clear error before any run."""
    from fullfe.muscle.lengths import get_length
    from fullfe.muscle.profiles import get_profile
    from fullfe.runs.sweep import run_sweep
    from tests.helpers import coarse_config

    cfg = coarse_config(steps=4)
    profiles = [get_profile("L_A0.5"), get_profile("L_A0.5"), get_profile("NL10_A0.5")]
    lengths = [None, get_length("ramp:v=0.5"), get_length("sine:amp=0.02,f=1")]
    assert run_sweep(profiles, cfg, tmp_path, jobs=1, outputs=(), length=lengths) == []
    names = sorted(p.name for p in (tmp_path / "fe").iterdir() if p.is_dir())
    assert names == ["L_A0.5", "L_A0.5+ramp_v0.5_onset0.5", "NL10_A0.5+sine_amp0.02_f1"]
    with pytest.raises(ValueError, match="2 length histories for 3 profiles"):
        run_sweep(profiles, cfg, tmp_path, jobs=1, length=lengths[:2])
    with pytest.raises(ValueError, match="moves the complex"):
        run_sweep(profiles, cfg, tmp_path / "bad", jobs=1,
                  length=[None, get_length("sine:amp=3"), None])
    assert not (tmp_path / "bad").exists()
