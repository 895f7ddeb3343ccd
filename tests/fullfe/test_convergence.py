"""Mesh and time-step convergence of the muscle model (slow: run with ``pytest -m slow``)."""

import pytest

from fullfe.verification.convergence import mesh_study, step_study


@pytest.mark.slow
@pytest.mark.parametrize("profile", ["NL10_A1.0", "L_A0.5"])
def test_default_mesh_converged(profile):
    rows = mesh_study(profiles=(profile,), scales=(0.5, 1.0, 2.0))
    default = next(r for r in rows if r["scale"] == 1.0)
    assert default["force_rel_err"] < 0.01  # peak force within 1 % of the 2x refined mesh
    assert default["strain_max_rel_err"] < 0.02  # RoI e1, gmax, evol at t = 1 within 2 %


@pytest.mark.slow
def test_default_steps_converged():
    rows = step_study("NL10_A1.0", steps=(50, 100, 400))
    assert next(r for r in rows if r["steps"] == 100)["force_rel_err"] < 0.005
