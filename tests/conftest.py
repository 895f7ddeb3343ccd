import contextlib
import io

import pytest

from fullfe import enable_compilation_cache
from tests.helpers import TRAINED_CALIBRATION, TRAINED_PROFILES, TRAINED_ROM, coarse_config

enable_compilation_cache()


HEAVY = ("e2e", "tests.rom.test_cli", "tests.rom.test_dynamics", "tests.rom.test_accuracy",
         "tests.rom.test_galerkin", "tests.fullfe.test_dask", "tests.rom.test_cubature",
         "tests.rom.test_observers")
"""The groups that take longest (measured from a cold compilation cache), longest first."""


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``--dist loadgroup``, pyproject's addopts) a test file runs on one
    worker, so that its module fixtures (a trained model) are built once; and every test
    that needs the ``e2e`` pipeline run joins one group, so that it runs once, and so does
    every test of the ``trained`` reduced model. The longest
    groups go first, so that the two workers finish together."""
    groups = {}
    for item in items:
        groups[item] = ("e2e" if "e2e" in item.fixturenames else
                        "tests.rom.test_cli" if "trained" in item.fixturenames else
                        item.module.__name__)
        item.add_marker(pytest.mark.xdist_group(groups[item]))
    rank = {g: i for i, g in enumerate(HEAVY)}
    items.sort(key=lambda it: rank.get(groups[it], len(HEAVY)))  # stable within a group


@pytest.fixture(scope="session")
def coarse_cfg():
    """A coarse muscle model: 32 belly elements, 10 steps (fast)."""
    return coarse_config(steps=10)


E2E_PROFILES = "L_A0.5,NL10_A0.5,NL10_A0.1"


@pytest.fixture(scope="session")
def e2e(tmp_path_factory):
    """`pennate reproduce` end to end on a coarse model (8 steps, three profiles, a reduced
    model of 8 modes trained on two of them, no greedy runs: test_rom_cli has them): ``(out folder,
    stdout)``. Shared by the tests of the pipeline, the report in a browser and the README's
    reduced-model example."""
    from analysis.reproduce import reproduce

    out = tmp_path_factory.mktemp("e2e") / "out"
    cfg = coarse_config(steps=8, rom={"training": ["L_A0.5", "NL10_A0.1"], "modes": 8,
                                      "indicator_modes": 4, "greedy_budget": 0,
                                      "calibration_runs": 0})
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        status = reproduce(out, cfg, profiles=E2E_PROFILES, jobs=1)
    assert status == 0
    return out, stdout.getvalue()


@pytest.fixture(scope="session")
def trained(tmp_path_factory):
    """A reduced model trained by `pennate rom train` (greedy, calibrated error model) on the
    coarse model, and the FE of its held-out calibration profiles: ``(fom, out folder)``
    (helpers.TRAINED_*)."""
    from fullfe.muscle.model import build_model
    from fullfe.muscle.profiles import get_profile
    from fullfe.runs.sweep import run_sweep
    from rom.training.pipeline import train

    out = tmp_path_factory.mktemp("romcli")
    cfg = coarse_config(steps=10, rom=TRAINED_ROM)
    fom = build_model(cfg)
    profiles = [get_profile(p) for p in TRAINED_PROFILES + TRAINED_CALIBRATION]
    assert run_sweep(profiles, cfg, out, jobs=2) == []
    train(fom, out)
    return fom, out
