"""The reduced model with its default settings (``[rom]``) on a coarse model: trained on the
default six profiles, checked on held-out ones against the acceptance targets."""

import numpy as np
import pytest

from fullfe.model import build_model
from fullfe.profiles import get_profile
from rom.errors import TARGETS, output_errors, summary
from rom.settings import RomSettings
from rom.snapshots import fe_snapshots
from rom.train import fit

from .helpers import coarse_config

HELD_OUT = ("NL10_A0.3", "NL5_A0.7", "L_A0.5")


@pytest.fixture(scope="module")
def trained():
    fom = build_model(coarse_config(steps=20))
    settings = RomSettings.from_config(fom.cfg)
    train = [fe_snapshots(fom, p) for p in settings.training]
    reductor, meta = fit(fom, train, settings, quiet=True)
    return fom, train, reductor, meta


def test_default_settings_are_within_the_targets_on_held_out_profiles(trained):
    fom, _, reductor, meta = trained
    settings = RomSettings.from_config(fom.cfg)
    sv = np.asarray(meta["singular_values"])
    kept = int(np.sum(sv > settings.pod_rtol * sv[0]))  # what the POD's tolerance allows
    # the default modes, or (this coarse model's fewer snapshots) all that the tolerance keeps
    assert meta["modes"] == min(settings.modes, kept - settings.indicator_modes)
    rom = reductor.reduce()
    for name in HELD_OUT:
        sol = rom.solve(name)
        assert sol.all_converged, name
        worst = summary(output_errors(sol.history, fe_snapshots(fom, name).history))
        bad = {q: worst[q] for q, bound in TARGETS.items() if not worst[q] <= bound}
        assert not bad, (name, bad)


def test_a_csv_history_that_falls(trained, tmp_path):
    """A rise-and-fall history from a CSV file: the same answer as its values, converged."""
    fom, _, reductor, _ = trained
    path = tmp_path / "rise_fall.csv"
    path.write_text("t,a\n0,0\n0.5,0.6\n1.0,0.1\n")
    rom = reductor.reduce()
    sol = rom.solve(str(path))
    assert sol.all_converged
    same = rom.solve(get_profile(str(path))(rom.times))
    np.testing.assert_array_equal(sol.history.force, same.history.force)


@pytest.mark.xfail(strict=True, reason="issue 10: no falling history in the default training; "
                   "measured force error 1.03 % against the 1 % target")
def test_a_history_that_falls_is_within_the_force_target(trained):
    fom, _, reductor, _ = trained
    spec = "csv"  # the same rise and fall, as values on the model's grid
    a = np.interp(fom.times(), [0.0, 0.5, 1.0], [0.0, 0.6, 0.1])
    sol = reductor.reduce().solve(a)
    from fullfe.profiles import Profile

    prof = Profile(name=spec, family="csv", A0=0.6, times=(0.0, 0.5, 1.0),
                   values=(0.0, 0.6, 0.1))
    fe = fe_snapshots(fom, prof)
    assert summary(output_errors(sol.history, fe.history))["force"] <= TARGETS["force"]


def test_fibre_and_rest_contributions_cancel_only_in_sum(trained):
    """The reduced model's notes (fullfe/MODEL.md): at an FE equilibrium the projected
    internal force is ~0 (a fit of it alone is degenerate), while its fibre and rest blocks
    are not: they cancel only in sum (the cubature fits them apart)."""
    fom, train, reductor, _ = trained
    from fullfe.assembly import element_dofs
    from rom.cubature import all_points, point_forces

    s = train[-1]
    forces = point_forces(fom, s, stride=1)
    phi, dofs = reductor.full_basis(), element_dofs(fom.mesh)
    k = len(s.times) // 2
    a = s.activation[k + 1]  # point_forces keeps steps 1, 2, ...: row k is step k + 1
    total, fibre = 0.0, 0.0
    for (_, _, e, _), f in zip(all_points(fom), forces, strict=True):
        proj = np.einsum("bpj,pjr->br", f[k].astype(float), phi[dofs[e]])
        fibre = fibre + proj[1] + a * proj[2]
        total = total + proj[0] + proj[1] + a * proj[2]
    assert np.linalg.norm(fibre) > 1e3 * np.linalg.norm(total)


@pytest.mark.slow
def test_batched_solve_equals_single_solves(trained):
    _, _, reductor, _ = trained
    rom = reductor.reduce()
    many = rom.solve_many(["NL10_A0.3", "L_A0.5"])
    for mu, out in zip(["NL10_A0.3", "L_A0.5"], many, strict=True):
        one = rom.solve(mu)
        np.testing.assert_allclose(out.history.force, one.history.force, rtol=1e-10,
                                   atol=1e-12)
        np.testing.assert_allclose(out.history["D_p"], one.history["D_p"], rtol=1e-8,
                                   atol=1e-10)
