"""Bad input to the materials gives a ValueError that names the offending value."""

import copy

import numpy as np
import pytest

from fullfe.base.config import load_config
from fullfe.materials import (
    drive,
    load_materials,
    material,
    plane_strain_stretch,
    relaxation_step,
    simple_shear,
)


@pytest.fixture(scope="module")
def tendon():
    return load_materials()["tendon"]


@pytest.fixture
def cfg():
    return copy.deepcopy(load_config())


T3 = np.array([0.0, 0.5, 1.0])


# ------------------------------------------------------------------------ histories
def test_good_history_runs(tendon):
    out = drive(tendon, simple_shear([0.0, 0.1, 0.2]), T3)
    assert np.all(np.isfinite(out.sigma))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_F(tendon, bad):
    F = simple_shear([0.0, 0.1, 0.2])
    F[1, 0, 1] = bad
    with pytest.raises(ValueError, match=r"F .*must be finite"):
        drive(tendon, F, T3)


def test_non_finite_time(tendon):
    with pytest.raises(ValueError, match=r"times must be finite"):
        drive(tendon, simple_shear([0.0, 0.1, 0.2]), np.array([0.0, np.nan, 1.0]))


@pytest.mark.parametrize("l2, det", [(-1.0, "-1.1"), (0.0, "0")])
def test_inverted_F(tendon, l2, det):
    F = plane_strain_stretch([1.0, 1.1, 1.2], [1.0, l2, 1.0])
    with pytest.raises(ValueError, match=rf"det F must be > 0.*det F = {det} at index 1"):
        drive(tendon, F, T3)


@pytest.mark.parametrize("times, step", [([0.0, 1.0, 1.0], 1), ([0.0, -0.5, 1.0], 0)])
def test_non_increasing_times(tendon, times, step):
    with pytest.raises(ValueError, match=rf"times must increase strictly; time step {step}"):
        drive(tendon, simple_shear([0.0, 0.1, 0.2]), np.array(times))


@pytest.mark.parametrize("a", [-0.1, 1.5, [0.0, 0.5, 1.01], np.nan])
def test_activation_out_of_range(tendon, a):
    with pytest.raises(ValueError, match=r"activation must lie in \[0, 1\]"):
        drive(tendon, simple_shear([0.0, 0.1, 0.2]), T3, activation=a)


def test_bad_shapes(tendon):
    with pytest.raises(ValueError, match=r"F must have shape \(n, 3, 3\)"):
        drive(tendon, np.zeros((3, 2, 2)), T3)
    with pytest.raises(ValueError, match=r"times must have shape \(3,\)"):
        drive(tendon, simple_shear([0.0, 0.1, 0.2]), T3[:2])


@pytest.mark.parametrize("t_ramp, t_end", [(0.0, 1.0), (2.0, 1.0), (-1.0, 1.0)])
def test_relaxation_step_bad_times(t_ramp, t_end):
    with pytest.raises(ValueError, match=rf"t_ramp={t_ramp}, t_end={t_end}"):
        relaxation_step(1.05, t_ramp, t_end)


# ---------------------------------------------------------------- materials and config
def test_unknown_material(cfg):
    with pytest.raises(ValueError, match=r"unknown material 'bone'; allowed: muscle, tendon"):
        material("bone", cfg)


@pytest.mark.parametrize("table, key, name", [
    ("tendon", "c20", "tendon"), ("tendon", "bulk", "tendon"), ("matrix", "c11", "muscle"),
    ("matrix", "k1", "muscle"), ("fibre", "sigma_max", "muscle"), ("prony", "tau", "muscle"),
])
def test_missing_constant(cfg, table, key, name):
    del cfg[table][key]
    with pytest.raises(ValueError, match=rf"missing constant '{table}\.{key}'"):
        material(name, cfg)


@pytest.mark.parametrize("table", ["tendon", "matrix", "prony", "fibre"])
def test_missing_table(cfg, table):
    del cfg[table]
    name = "tendon" if table == "tendon" else "muscle"
    with pytest.raises(ValueError, match=rf"missing constant 'config\.{table}'"):
        material(name, cfg)


@pytest.mark.parametrize("table, name", [("tendon", "tendon"), ("matrix", "muscle")])
@pytest.mark.parametrize("bulk", [0.0, -1.0e5])
def test_non_positive_bulk(cfg, table, name, bulk):
    cfg[table]["bulk"] = bulk
    with pytest.raises(ValueError, match=rf"'{table}\.bulk' must be > 0, got {bulk!r}"):
        material(name, cfg)


def test_non_numeric_constant(cfg):
    cfg["matrix"]["c10"] = "2.23"
    with pytest.raises(ValueError, match=r"'matrix\.c10' must be a number, got '2\.23'"):
        material("muscle", cfg)
    cfg = load_config(tendon={"bulk": float("inf")})
    with pytest.raises(ValueError, match=r"'tendon\.bulk' must be finite, got inf"):
        material("tendon", cfg)


def test_negative_prony_g():
    cfg = load_config(prony={"g": [3.78, -1.63, 0.46, 0.54, 0.72]})
    with pytest.raises(ValueError, match=r"'prony\.g' must be finite and >= 0.*-1\.63"):
        material("muscle", cfg)


@pytest.mark.parametrize("tau", [[0.6, 0.0, 30.0, 60.0, 300.0], [-0.6, 6.0, 30.0, 60.0, 300.0]])
def test_non_positive_tau(tau):
    cfg = load_config(prony={"tau": tau})
    with pytest.raises(ValueError, match=r"'prony\.tau' must be finite and > 0"):
        material("muscle", cfg)


def test_prony_length_mismatch():
    cfg = load_config(prony={"g": [1.0, 2.0]})
    with pytest.raises(ValueError, match=r"'prony\.g' and 'prony\.tau' must be lists of one"):
        material("muscle", cfg)


def test_fibre_constants(cfg):
    bad = copy.deepcopy(cfg)
    bad["fibre"]["rate_min"] = 5.0
    with pytest.raises(ValueError, match=r"'fibre\.rate_min'.*must be < 0, got 5\.0"):
        material("muscle", bad)
    bad = copy.deepcopy(cfg)
    bad["fibre"]["lambda_opt"] = 0.0
    with pytest.raises(ValueError, match=r"'fibre\.lambda_opt' must be > 0"):
        material("muscle", bad)
    bad = copy.deepcopy(cfg)
    bad["fibre"]["fl_range"] = [1.6, 0.4]
    with pytest.raises(ValueError, match=r"'fibre\.fl_range' must be 0 <= lo < hi"):
        material("muscle", bad)
    with pytest.raises(ValueError, match=r"fibre direction N must be a unit 3-vector"):
        material("muscle", cfg, N=[1.0, 1.0, 0.0])


def test_unknown_override_key():
    with pytest.raises(ValueError, match=r"unknown configuration key 'matrix\.nope'"):
        load_config(matrix={"nope": 1})
    with pytest.raises(ValueError, match=r"unknown configuration key 'bone'"):
        load_config(bone={"c10": 1.0})
    with pytest.raises(ValueError, match=r"configuration 'matrix' must be a table"):
        load_config(matrix=5)
    with pytest.raises(ValueError, match=r"unknown configuration key 'tendon\.nope'"):
        load_materials(tendon={"nope": 1})


def test_missing_config_file(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(ValueError, match=r"nope\.toml' does not exist"):
        load_config(missing)
    bad = tmp_path / "bad.toml"
    bad.write_text("[matrix\nc10 = ")
    with pytest.raises(ValueError, match=r"bad\.toml' is not valid TOML"):
        load_config(bad)
    user = tmp_path / "user.toml"
    user.write_text("[matrix]\nnope = 1.0\n")
    with pytest.raises(ValueError, match=r"unknown configuration key 'matrix\.nope'"):
        load_config(user)


def test_non_positive_shear_modulus():
    with pytest.raises(ValueError, match=r"'tendon\.c10'.*must be > 0, got -30\.0"):
        material("tendon", load_config(tendon={"c10": -30.0}))
    with pytest.raises(ValueError, match=r"2\(c10\+c01\) must be > 0, got \[1\.0, -1\.0\]"):
        material("muscle", load_config(matrix={"c10": 1.0, "c01": -1.0}))


# ------------------------------------------------ validation gaps (found by these tests, fixed)
def test_activation_wrong_length(tendon):
    with pytest.raises(ValueError, match=r"activation"):
        drive(tendon, simple_shear([0.0, 0.1, 0.2]), T3, activation=[0.1, 0.2])


@pytest.mark.parametrize("fl_range", [[0.4], [0.4, 1.6, 2.0], 0.5])
def test_fl_range_malformed(fl_range):
    with pytest.raises(ValueError, match=r"fibre\.fl_range"):
        material("muscle", load_config(fibre={"fl_range": fl_range}))


def test_switch_must_be_boolean():
    with pytest.raises(ValueError, match=r"velocity_dependence"):
        material("muscle", load_config(fibre={"velocity_dependence": "false"}))
