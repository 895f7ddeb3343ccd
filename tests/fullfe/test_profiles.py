import math

import numpy as np
import pytest

from fullfe.muscle.profiles import PROFILE_NAMES, Profile, get_profile, parse_profiles

A0S = (0.1, 0.3, 0.5, 0.7, 1.0)
TBAR = np.array([0.0, 0.05, 0.2, 0.5, 0.8, 1.0])


def closed_form(name):
    """(A0, k, a(t̄)) from a Table-4 name, written out independently of the module."""
    kind, level = name.split("_A")
    A0 = float(level)
    if kind == "L":
        return A0, None, lambda tb: A0 * tb
    k = float(kind[2:])
    return A0, k, lambda tb: A0 * (1.0 - np.exp(-k * tb))


def test_names_in_order():
    expected = tuple([f"L_A{a}" for a in ("0.1", "0.3", "0.5", "0.7", "1.0")]
                     + [f"NL5_A{a}" for a in ("0.1", "0.3", "0.5", "0.7", "1.0")]
                     + [f"NL10_A{a}" for a in ("0.1", "0.3", "0.5", "0.7", "1.0")])
    assert PROFILE_NAMES == expected
    assert len(set(PROFILE_NAMES)) == 15


@pytest.mark.parametrize("name", PROFILE_NAMES)
def test_table4_values(name):
    A0, k, f = closed_form(name)
    p = get_profile(name)
    assert p.name == name
    assert p.family == ("linear" if k is None else "nonlinear")
    assert p.A0 == A0
    assert p.k == k
    assert p.duration == 1.0
    np.testing.assert_allclose(p(TBAR), f(TBAR), rtol=1e-13, atol=0.0)
    assert p(0.0) == 0.0
    assert isinstance(p(0.5), float)
    assert p(1.0) == pytest.approx(A0 if k is None else A0 * (1 - math.exp(-k)), rel=1e-13)


def test_specific_values():
    assert get_profile("L_A0.7")(0.5) == pytest.approx(0.35, rel=1e-14)
    assert get_profile("NL5_A1.0")(0.2) == pytest.approx(1 - math.exp(-1), rel=1e-14)
    assert get_profile("NL10_A0.3")(1.0) == pytest.approx(0.3 * (1 - math.exp(-10)), rel=1e-14)


@pytest.mark.parametrize("name", ["L_A0.5", "NL5_A0.7", "NL10_A1.0"])
def test_duration_scaling(name):
    T = 2.5
    A0, k, f = closed_form(name)
    p = get_profile(name, duration=T)
    assert p.duration == T
    t = TBAR * T
    np.testing.assert_allclose(p(t), f(TBAR), rtol=1e-13, atol=0.0)
    assert p(T) == pytest.approx(f(1.0), rel=1e-13)
    # the same time in seconds gives a smaller t̄, hence (for a rising profile) a smaller a
    assert p(1.0) < get_profile(name)(1.0)


def test_vectorised_shape_and_clamping():
    p = get_profile("NL5_A0.5")
    t = np.linspace(0.0, 1.0, 12).reshape(3, 4)
    out = p(t)
    assert isinstance(out, np.ndarray) and out.shape == (3, 4)
    assert p(-0.3) == 0.0
    assert p(1.7) == p(1.0)


@pytest.mark.parametrize(("spec", "name"), [
    ("nonlinear:k=10,A0=0.5", "NL10_A0.5"),
    ("nonlinear:A0=0.3, k=5", "NL5_A0.3"),
    ("linear:A0=1.0", "L_A1.0"),
    (" linear : A0 = 0.1 ", "L_A0.1"),
])
def test_spec_equals_table4(spec, name):
    assert get_profile(spec) == get_profile(name)
    assert get_profile(spec, duration=3.0) == get_profile(name, duration=3.0)


def test_spec_user_values_and_names():
    p = get_profile("nonlinear:k=7,A0=0.6")
    assert (p.name, p.family, p.k, p.A0) == ("nonlinear_k7_A0.6", "nonlinear", 7.0, 0.6)
    np.testing.assert_allclose(p(TBAR), 0.6 * (1 - np.exp(-7 * TBAR)), rtol=1e-13)
    q = get_profile("linear:A0=0.6", duration=2.0)
    assert (q.name, q.family, q.k, q.duration) == ("linear_A0.6", "linear", None, 2.0)
    assert q(1.0) == pytest.approx(0.3, rel=1e-14)
    assert get_profile("nonlinear:k=7.5,A0=0.25").name == "nonlinear_k7.5_A0.25"
    # Table-4 A0 but not a Table-4 k: not renamed to a Table-4 name
    assert get_profile("nonlinear:k=6,A0=0.5").name == "nonlinear_k6_A0.5"


def write(tmp_path, text, name="ramp.csv"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("header", ["", "t,a\n"])
def test_csv_round_trip(tmp_path, header):
    path = write(tmp_path, header + "0,0\n0.25,0.5\n0.5,0.5\n1.0,0.2\n")
    p = get_profile(path)
    assert (p.name, p.family, p.k, p.A0) == ("ramp", "csv", None, 0.5)
    t = np.array([0.0, 0.125, 0.25, 0.4, 0.75, 1.0])
    np.testing.assert_allclose(p(t), [0.0, 0.25, 0.5, 0.5, 0.35, 0.2], rtol=1e-14, atol=1e-15)
    assert p(0.625) == pytest.approx(0.425, rel=1e-14)


def test_csv_times_in_seconds(tmp_path):
    path = write(tmp_path, "t,a\n0,0\n1,0.4\n2,0.8\n")
    p = get_profile(path, duration=2.0)
    assert p(1.5) == pytest.approx(0.6, rel=1e-14)
    assert p.max_rate() == pytest.approx(0.8, rel=1e-14)  # 0.4 per s times T = 2 s


def test_csv_matches_linear(tmp_path):
    path = write(tmp_path, "time,activation\n0.0,0.0\n1.0,0.7\n", name="lin.csv")
    t = np.linspace(0, 1, 7)
    np.testing.assert_allclose(get_profile(path)(t), get_profile("L_A0.7")(t), rtol=1e-14)


def test_max_rate():
    assert get_profile("L_A0.3").max_rate() == pytest.approx(0.3)
    assert get_profile("NL5_A0.7").max_rate() == pytest.approx(3.5)
    assert get_profile("NL10_A1.0").max_rate() == pytest.approx(10.0)
    # normalised time: independent of the duration
    assert get_profile("NL10_A0.5", duration=4.0).max_rate() == pytest.approx(5.0)
    assert get_profile("nonlinear:k=7,A0=0.6").max_rate() == pytest.approx(4.2)


def test_max_rate_csv(tmp_path):
    p = get_profile(write(tmp_path, "0,0\n0.1,0.3\n0.5,0.5\n1,0.5\n"))
    assert p.max_rate() == pytest.approx(3.0, rel=1e-12)
    # a steep fall counts; a steep segment wholly after T does not
    p = get_profile(write(tmp_path, "0,0.5\n0.9,0.5\n1.0,0.1\n1.1,1.0\n", name="fall.csv"))
    assert p.max_rate() == pytest.approx(4.0, rel=1e-12)


@pytest.mark.parametrize(("spec", "match"), [
    ("linear:A0=1.5", r"A0 = 1\.5.*\[0, 1\]"),
    ("linear:A0=-0.1", r"A0 = -0\.1.*\[0, 1\]"),
    ("nonlinear:k=0,A0=0.5", r"k = 0\.0 must be > 0"),
    ("nonlinear:k=-3,A0=0.5", r"k = -3\.0 must be > 0"),
    ("nonlinear:k=abc,A0=0.5", r"'abc' of k is not a number"),
    ("nonlinear:k=nan,A0=0.5", r"'nan' of k is not finite"),
    ("linear:A0=inf", r"'inf' of A0 is not finite"),
    ("linear:A0=0.5,k=3", r"unknown key 'k'.*allowed for linear: A0"),
    ("nonlinear:k=5,A0=0.5,B=1", r"unknown key 'B'.*k, A0"),
    ("nonlinear:A0=0.5", r"missing k"),
    ("linear:", r"missing A0"),
    ("linear:A0", r"bad parameter 'A0'"),
    ("linear:A0=0.1,A0=0.2", r"'A0' given twice"),
    ("cubic:A0=0.5", r"unknown family 'cubic'.*linear, nonlinear"),
    ("L_A0.2", r"unknown activation profile 'L_A0\.2'.*did you mean"),
    ("missing.csv", r"'missing\.csv' does not exist"),
])
def test_bad_specs(spec, match):
    with pytest.raises(ValueError, match=match):
        get_profile(spec)


@pytest.mark.parametrize(("text", "match"), [
    ("0,0\n0.5,1.2\n1,0.5\n", r"activation 1\.2 at t = 0\.5 s.*\[0, 1\]"),
    ("0,0\n0.5,-0.01\n1,0.5\n", r"activation -0\.01 .*\[0, 1\]"),
    ("0,0\n0.5,nan\n1,0.5\n", r"activation nan .*not finite"),
    ("0,0\ninf,0.5\n", r"time inf .*not finite"),
    ("0,0\n0.5,0.2\n0.5,0.3\n1,0.5\n", r"strictly increasing, got t = 0\.5 s after t = 0\.5"),
    ("0,0\n0.6,0.2\n0.4,0.3\n1,0.5\n", r"t = 0\.4 s after t = 0\.6"),
    ("0.1,0\n1,0.5\n", r"\[0\.1, 1\.0\] s.*does not cover.*\[0, 1\.0\]"),
    ("0,0\n0.9,0.5\n", r"\[0\.0, 0\.9\] s.*does not cover"),
    ("t,a\n0,0\nx,0.5\n1,1\n", r"line 3: 'x' is not a number"),
    ("t,0\n1,1\n", r"line 1: 't' is not a number"),
    ("0,0,0\n1,1,1\n", r"expected two columns"),
    ("t,a\n0,0\n", r"at least two"),
])
def test_bad_csv(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        get_profile(write(tmp_path, text))


@pytest.mark.parametrize("duration", [0.0, -1.0, float("nan"), float("inf"), "x"])
def test_bad_duration(duration):
    with pytest.raises(ValueError, match=r"duration must be a finite number > 0"):
        get_profile("L_A0.1", duration=duration)
    with pytest.raises(ValueError, match=r"duration must be a finite number > 0"):
        parse_profiles("all", duration=duration)


def test_csv_must_cover_longer_duration(tmp_path):
    path = write(tmp_path, "0,0\n1,1\n")
    assert get_profile(path, duration=1.0)(1.0) == 1.0
    with pytest.raises(ValueError, match=r"does not cover the contraction \[0, 2\.0\]"):
        get_profile(path, duration=2.0)


def test_bad_times_in_call():
    with pytest.raises(ValueError, match=r"times must be finite seconds, got nan"):
        get_profile("L_A0.1")(np.array([0.0, np.nan]))


def test_bad_profile_fields():
    with pytest.raises(ValueError, match=r"A0 must be in \[0, 1\], got 2\.0"):
        Profile(name="x", family="linear", A0=2.0)
    with pytest.raises(ValueError, match=r"family must be one of .*got 'cubic'"):
        Profile(name="x", family="cubic", A0=0.5)
    with pytest.raises(ValueError, match=r"k must be a finite number > 0, got None"):
        Profile(name="x", family="nonlinear", A0=0.5)


def names(profiles):
    return [p.name for p in profiles]


def test_parse_all():
    ps = parse_profiles("all")
    assert names(ps) == list(PROFILE_NAMES)
    assert ps[7] == get_profile("NL5_A0.5")
    assert all(p.duration == 2.0 for p in parse_profiles(" ALL ", duration=2.0))


@pytest.mark.parametrize(("arg", "expected"), [
    ("L_A0.1,NL5_A0.3", ["L_A0.1", "NL5_A0.3"]),
    ("nonlinear:k=7,A0=0.6", ["nonlinear_k7_A0.6"]),
    ("L_A0.1,nonlinear:k=7,A0=0.6", ["L_A0.1", "nonlinear_k7_A0.6"]),
    ("nonlinear:k=7,A0=0.6,L_A0.1", ["nonlinear_k7_A0.6", "L_A0.1"]),
    ("linear:A0=0.6,nonlinear:A0=0.2,k=3", ["linear_A0.6", "nonlinear_k3_A0.2"]),
    ("NL10_A1.0, L_A0.1 ,NL10_A1.0", ["NL10_A1.0", "L_A0.1"]),
    ("NL10_A0.5,nonlinear:k=10,A0=0.5", ["NL10_A0.5"]),
    ("L_A0.5,all", list(dict.fromkeys(["L_A0.5", *PROFILE_NAMES]))),
])
def test_parse_splitting(arg, expected):
    assert names(parse_profiles(arg)) == expected


def test_parse_with_csv(tmp_path):
    path = write(tmp_path, "0,0\n1,0.5\n", name="my ramp.csv")
    ps = parse_profiles(f"L_A0.1,{path},NL5_A0.1")
    assert names(ps) == ["L_A0.1", "my_ramp", "NL5_A0.1"]
    assert ps[1].family == "csv"


@pytest.mark.parametrize(("arg", "match"), [
    ("", r"non-empty"),
    ("L_A0.1,,NL5_A0.3", r"empty entry"),
    ("k=7,A0=0.6", r"parameter 'k=7' does not follow a spec"),
    ("L_A0.1,A0=0.6", r"parameter 'A0=0\.6' does not follow a spec"),
    ("L_A0.1,bogus", r"unknown activation profile 'bogus'"),
])
def test_parse_errors(arg, match):
    with pytest.raises(ValueError, match=match):
        parse_profiles(arg)


def test_parse_name_clash(tmp_path):
    path = write(tmp_path, "0,0\n1,0.3\n", name="L_A0.1.csv")
    with pytest.raises(ValueError, match=r"two different profiles are named 'L_A0\.1'"):
        parse_profiles(f"L_A0.1,{path}")


# --- the what-if families (fullfe/muscle/families.py) -----------------------------------------


@pytest.mark.parametrize("spec", ["power:A0=0.8,n=3", "step:A0=0.6,onset=0.3,rise=0.05",
                                  "rhr:A0=0.4,ramp=0.2,hold=0.5,release=0.2",
                                  "risefall:A0=0.02,peak=0.5", "pulses:A0=0.5,n=3",
                                  "random:seed=7"])
def test_families_are_bounded_smooth_and_reproducible(spec):
    p = get_profile(spec)
    assert get_profile(spec) == p and get_profile(p.name if ":" in p.name else spec) == p
    t = np.linspace(0.0, 1.0, 20001)
    a = p(t)
    assert a.min() >= 0.0 and a.max() <= 1.0 and a.max() == pytest.approx(p.A0, abs=1e-3)
    slope = np.abs(np.diff(a) / np.diff(t))
    assert slope.max() <= 1.01 * p.max_rate() and np.all(np.abs(np.diff(slope)) < 0.5)  # C1
    assert get_profile(spec, duration=2.0)(2.0 * t).tolist() == pytest.approx(a.tolist())


def test_each_family_has_its_shape():
    t = np.linspace(0.0, 1.0, 101)
    step = get_profile("step:A0=0.6,onset=0.3,rise=0.1")(t)
    assert np.all(step[t <= 0.3] == 0.0) and np.all(step[t >= 0.4] == pytest.approx(0.6))
    rhr = get_profile("rhr:A0=0.5,ramp=0.2,hold=0.3,release=0.2")(t)
    assert rhr[30:50].tolist() == pytest.approx([0.5] * 20) and rhr[-1] == 0.0
    rf = get_profile("risefall:A0=0.7,peak=0.3")(t)
    assert np.argmax(rf) == 30 and rf[0] == rf[-1] == 0.0
    pulses = get_profile("pulses:A0=0.5,n=4,duty=0.5")(t)
    rising = np.flatnonzero((pulses[1:] > 0.25) & (pulses[:-1] <= 0.25))
    assert rising.size == 4 and get_profile("power:A0=0.9,n=3")(0.5) == pytest.approx(0.1125)


def test_random_histories_have_a_bounded_rate_and_low_levels():
    from fullfe.muscle.families import RANDOM_MAX_RATE

    t = np.linspace(0.0, 1.0, 4001)
    peaks, rates = [], []
    for seed in range(300):
        a = get_profile(f"random:seed={seed}")(t)
        peaks.append(a.max())
        rates.append(np.max(np.abs(np.diff(a) / np.diff(t))))
    assert max(rates) <= RANDOM_MAX_RATE * (1 + 1e-6)
    assert min(peaks) < 0.05 and max(peaks) > 0.9  # low levels and high ones
    assert get_profile("random:seed=3")(t).tolist() != get_profile("random:seed=4")(t).tolist()


@pytest.mark.parametrize("spec, match", [
    ("step:A0=1.5", r"A0 = 1\.5 is outside the allowed range \[0\.02, 1\]"),
    ("step:A0=0.01", r"A0 = 0\.01 is outside"),
    ("step:A0=0.5,rise=0.001", r"rise = 0\.001 is outside"),
    ("pulses:A0=0.5,n=2.5", r"n = 2\.5 must be a whole number"),
    ("rhr:A0=0.5,ramp=0.5,hold=0.5", r"ramp \+ hold \+ release = 1\.2 must be <= 1"),
    ("random:seed=1.5", r"seed = 1\.5 must be a whole number"),
    ("step:A0=0.5,foo=1", r"unknown key 'foo'; allowed for step: A0, onset, rise"),
    ("random:", r"missing seed"),
    ("wave:A0=0.5", r"unknown family 'wave'.*power, step, rhr, risefall, pulses, sine, random"),
])
def test_bad_family_specs(spec, match):
    with pytest.raises(ValueError, match=match):
        get_profile(spec)


def test_a_csv_parser_error_is_the_one_line_error_naming_its_line(tmp_path):
    """A field over the csv module's limit (131,072 characters) is a clear error, not a
    traceback; a byte-order mark is dropped."""
    with pytest.raises(ValueError, match=r"line 3: field larger than field limit"):
        get_profile(write(tmp_path, "t,a\n0,0\n0.5," + "1" * 200_000 + "\n1,1\n"))
    assert get_profile(write(tmp_path, "\ufefft,a\n0,0\n1,1\n"))(0.5) == 0.5


def test_csv_inputs_are_bounded_with_an_error_naming_the_limit(tmp_path):
    from fullfe.base.io import MAX_CSV_ROWS

    n = MAX_CSV_ROWS + 1
    rows = "\n".join(f"{i / (n - 1)!r},0.5" for i in range(n))
    with pytest.raises(ValueError, match=rf"{n} data rows; a CSV input may have at most "
                                         rf"{MAX_CSV_ROWS}"):
        get_profile(write(tmp_path, "t,a\n" + rows + "\n"))


def test_a_history_finer_than_the_time_grid_gets_a_warning_naming_steps(tmp_path):
    """A 60 Hz oscillation sampled at 2 kHz is not resolved by 100 steps (the models see the
    grid's values only): the warning names the --steps that resolve it. The fifteen and the
    named families are resolved by the default grid."""
    from fullfe.muscle.profiles import RESOLUTION, resolution_warning, unresolved

    t = np.linspace(0.0, 1.0, 2001)
    text = "t,a\n" + "\n".join(f"{x},{0.5 + 0.4 * np.sin(120 * np.pi * x)}" for x in t)
    osc = get_profile(write(tmp_path, text, "osc.csv"))
    grid = np.linspace(0.0, 1.0, 101)
    warning = resolution_warning(osc, grid)
    assert warning is not None and "--steps 800 resolves it" in warning, warning
    assert unresolved(osc, np.linspace(0.0, 1.0, 801)) <= RESOLUTION
    for p in parse_profiles("all") + [get_profile(s) for s in (
            "pulses:A0=0.5,n=3", "rhr:A0=0.6", "risefall:A0=0.8,peak=0.3", "random:seed=3")]:
        assert resolution_warning(p, grid) is None, p.name
    coarse = resolution_warning(get_profile("pulses:A0=0.5,n=3"), np.linspace(0, 1, 11))
    assert coarse is not None and "10-step time grid" in coarse and "--steps" in coarse
