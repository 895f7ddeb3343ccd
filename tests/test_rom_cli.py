"""`pennate rom train` / `pennate query` operations on a tiny model."""

import csv

import numpy as np
import pytest

from fullfe.history import COLUMNS
from fullfe.model import build_model
from fullfe.profiles import get_profile
from fullfe.sweep import run_sweep
from rom.io import load_rom, read_meta
from rom.query import envelope_warnings, query
from rom.settings import RomSettings
from rom.train import rom_path, train

from .helpers import coarse_config

TRAIN = ("L_A0.1", "L_A0.5", "NL10_A0.1", "NL10_A0.5")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("romcli")
    cfg = coarse_config(steps=10)
    fom = build_model(cfg)
    assert run_sweep([get_profile(p) for p in TRAIN], cfg, out, jobs=1) == []
    settings = RomSettings.from_config(cfg).replace(training=TRAIN, modes=12)
    train(fom, out, settings)
    return fom, out


def test_train_writes_provenance(trained):
    fom, out = trained
    meta = read_meta(rom_path(out))
    assert meta["config_hash"] == fom.hash and meta["modes"] == 12
    assert meta["training_profiles"] == list(TRAIN) and meta["settings"]["modes"] == 12
    assert meta["envelope"] == {"A0": 0.5, "rate": pytest.approx(5.0)}
    assert meta["config"] == fom.cfg
    assert load_rom(out).n_modes == 12  # rebuilt from the file alone


def test_query_matches_fe_columns_and_force(trained):
    fom, out = trained
    res = query(fom, "NL10_A0.3", rom_path(out), out, verify=True)
    path = out / "query" / "NL10_A0.3" / "timeseries.csv"
    with open(path) as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == COLUMNS and len(rows) == 12
    assert np.allclose([float(r[0]) for r in rows[1:]], fom.times())
    assert res.errors["force"] < 0.05  # an interpolating query, 12 modes, tiny model
    assert res.lines()[0].startswith("NL10_A0.3: peak force")


def test_envelope_warning(trained):
    fom, out = trained
    meta = read_meta(rom_path(out))
    assert envelope_warnings(get_profile("NL10_A0.3"), meta) == []
    msgs = envelope_warnings(get_profile("NL10_A1.0"), meta)
    assert any("A0 = 0.5" in m for m in msgs)
    assert any("rate" in m for m in envelope_warnings(get_profile("nonlinear:k=20,A0=0.5"),
                                                        meta))
    with pytest.warns(UserWarning, match="training envelope"):
        query(fom, "L_A1.0", rom_path(out), out)


def test_train_without_fe_results_is_a_clear_error(tmp_path, trained):
    fom, _ = trained
    with pytest.raises(ValueError, match="run `pennate fe"):
        train(fom, tmp_path, RomSettings.from_config(fom.cfg).replace(training=("L_A0.1",)))


def test_train_refuses_results_of_another_configuration(trained):
    _, out = trained
    other = build_model(coarse_config(steps=10, fibre={"sigma_max": 20.0}))
    with pytest.raises(ValueError, match="not computed with this configuration"):
        train(other, out, RomSettings.from_config(other.cfg).replace(training=TRAIN, modes=4))


def test_settings_are_validated():
    cfg = coarse_config()
    base = RomSettings.from_config(cfg)
    for change, match in (({"modes": 0}, "rom.modes"), ({"ecsw_rtol": -1.0}, "rom.ecsw_rtol"),
                          ({"training": ("L_A0.9",)}, "L_A0.9"),
                          ({"training": ("L_A0.1", "L_A0.1")}, "twice"),
                          ({"normalize": "yes"}, "rom.normalize")):
        with pytest.raises(ValueError, match=match):
            base.replace(**change)
    with pytest.raises(ValueError, match="unknown key.*modez"):
        RomSettings.from_config({**cfg, "rom": {**cfg["rom"], "modez": 3}})
