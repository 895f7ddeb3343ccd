"""Shared test helpers (one place, as diffrax's ``test/helpers.py``)."""

from __future__ import annotations

import numpy as np

from fullfe.muscle.history import ROI_COLUMNS, History

COARSE_MESH = {"n_fibre": 4, "n_along": 8, "n_strip": 1}
"""A coarse muscle model: 32 belly elements (fast); steps are chosen per test."""


def coarse_config(steps: int = 10, **overrides):
    """The default configuration on the coarse mesh with ``steps`` time steps."""
    from fullfe.base.config import load_config

    return load_config(mesh=COARSE_MESH, time={"steps": steps}, **overrides)


TRAINED_PROFILES = ("L_A0.1", "L_A0.5", "NL10_A0.1", "NL10_A0.5")
TRAINED_CALIBRATION = ("L_A0.3", "L_A1.0", "NL5_A0.3", "NL5_A0.7", "NL10_A0.3", "NL10_A0.7")
TRAINED_ROM = {"modes": 12, "indicator_modes": 4, "greedy_budget": 2, "greedy_candidates": 4,
               "calibration_runs": 2,
               "training": list(TRAINED_PROFILES)}
"""The ``trained`` fixture's model (conftest): the FE of the training and the calibration
profiles (held out of the training: the inference tests' measurements) on a coarse model of
10 steps, and a reduced model of 12 modes with a greedy of 2 FE runs."""


def history_of(t, activation, force, roi_fn) -> History:
    """A History whose column ``<RoI>_<q>`` is ``roi_fn(roi, q)`` (an array over ``t``)."""
    roi = {c: np.asarray(roi_fn(*c.split("_", 1)), dtype=float) * np.ones_like(t)
           for c in ROI_COLUMNS}
    return History(t, activation, force, roi)


def rel(a, b) -> float:
    """max |a - b| / max |b|."""
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
"""Debian's chromium and chromium-driver, named explicitly (no downloads: .ci/run installs)."""
BROWSER_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage")


def browser(tmp_path, width: int = 1200, height: int = 900):
    """A Selenium Chrome driver on Debian's chromium. Skips when it is not installed, except
    under CI (``CI=true``), where a missing browser is a failure."""
    import os
    import shutil

    import pytest

    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if shutil.which(p) is None]
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        missing.append("selenium (pip)")
    if missing:
        msg = f"browser test needs {', '.join(missing)}"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(msg + " (CI=true: .ci/run installs them)")
        pytest.skip(msg)
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in (*BROWSER_FLAGS, f"--window-size={width},{height}",
                 f"--user-data-dir={tmp_path / 'chromium-profile'}"):
        opts.add_argument(flag)
    return webdriver.Chrome(options=opts, service=Service(executable_path=CHROMEDRIVER))
