"""The reduced model with its default settings (``[rom]``) on a coarse model: trained on the
default six profiles, checked on held-out ones against the acceptance targets."""

import numpy as np
import pytest

from fullfe.muscle.model import build_model
from fullfe.muscle.profiles import get_profile
from rom.estimate.errors import TARGETS, output_errors, summary
from rom.reduction.settings import RomSettings
from rom.reduction.snapshots import fe_snapshots
from rom.training.fit import fit
from tests.helpers import coarse_config

HELD_OUT = ("NL10_A0.3", "NL5_A0.7", "L_A0.5")


@pytest.fixture(scope="module")
def trained():
    fom = build_model(coarse_config(steps=20))
    settings = RomSettings.from_config(fom.cfg)
    train = [fe_snapshots(fom, p) for p in settings.training]
    reductor, meta = fit(fom, train, settings, quiet=True)
    return fom, train, reductor, meta


MEASURED = {
    "NL10_A0.3": {"force": 2.259e-3, "p": 4.317e-3, "e1": 9.485e-5, "gmax": 9.587e-5,
                  "evol": 5.446e-5},
    "NL5_A0.7": {"force": 1.564e-3, "p": 2.365e-3, "e1": 2.066e-3, "gmax": 2.116e-3,
                 "evol": 7.882e-4},
    "L_A0.5": {"force": 7.717e-4, "p": 7.773e-4, "e1": 7.096e-6, "gmax": 7.175e-6,
               "evol": 1.294e-5},
    "risefall:A0=0.6,peak=0.5": {"force": 1.366e-2, "p": 1.775e-2, "e1": 2.272e-4,
                                 "gmax": 2.296e-4, "evol": 1.705e-4},
    "step:A0=0.5,onset=0.4,rise=0.08": {"force": 3.107e-4, "p": 1.028e-3, "e1": 2.307e-4,
                                        "gmax": 2.319e-4, "evol": 2.080e-4},
    "rhr:A0=0.6,ramp=0.25,hold=0.35,release=0.25": {"force": 2.080e-2, "p": 2.721e-2,
                                                    "e1": 3.320e-4, "gmax": 3.360e-4,
                                                    "evol": 2.326e-4},
    "random:seed=7": {"force": 2.652e-3, "p": 2.233e-3, "e1": 2.556e-4, "gmax": 2.532e-4,
                      "evol": 5.011e-4},
}
"""The worst errors of this coarse model (20 steps, the default settings, trained on the six
Table-4 profiles alone: no greedy), measured once on this code: the guards below hold each
answer to a multiple of them, so that a change that makes the reduced model worse fails."""
HELD_OUT_FACTOR = 3.0  # the held-out Table-4 profiles: about 3x the measured error
WHAT_IF_FACTOR = 1.5  # the what-if histories: about 1.5x


def _worst(trained, name):
    fom, _, reductor, _ = trained
    prof = get_profile(name)
    sol = reductor.reduce().solve(prof)
    assert sol.all_converged, name
    return summary(output_errors(sol.history, fe_snapshots(fom, prof).history))


def test_default_settings_are_within_the_targets_on_held_out_profiles(trained):
    fom, _, reductor, meta = trained
    settings = RomSettings.from_config(fom.cfg)
    sv = np.asarray(meta["singular_values"])
    kept = int(np.sum(sv > settings.pod_rtol * sv[0]))  # what the POD's tolerance allows
    # the default modes, or (this coarse model's fewer snapshots) all that the tolerance keeps
    assert meta["modes"] == min(settings.modes, kept - settings.indicator_modes)
    for name in HELD_OUT:
        worst = _worst(trained, name)
        bad = {q: worst[q] for q, bound in TARGETS.items() if not worst[q] <= bound}
        assert not bad, (name, bad)
        loose = {q: worst[q] for q in TARGETS if worst[q] > HELD_OUT_FACTOR * MEASURED[name][q]}
        assert not loose, (name, loose)


@pytest.mark.parametrize("name", [n for n in MEASURED if ":" in n])
def test_what_if_histories_stay_at_their_measured_errors(trained, name):
    """Histories that fall, step, hold and wander, which a Table-4-only training never saw
    (the rise-fall's force is 1.4 % off, the ramp-hold-release's 2.1 %: beyond the 1 %
    target, which the greedy's training meets on the default model): each guarded at about
    1.5x its measured errors, so that a change that makes them worse fails."""
    worst = _worst(trained, name)
    loose = {q: (worst[q], MEASURED[name][q]) for q in TARGETS
             if worst[q] > WHAT_IF_FACTOR * MEASURED[name][q]}
    assert not loose, loose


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


def test_fibre_and_rest_contributions_cancel_only_in_sum(trained):
    """The reduced model's notes (fullfe/MODEL.md): at an FE equilibrium the projected
    internal force is ~0 (a fit of it alone is degenerate), while its fibre and rest blocks
    are not: they cancel only in sum (the cubature fits them apart)."""
    fom, train, reductor, _ = trained
    from fullfe.fem.assembly import element_dofs
    from rom.reduction.cubature import all_points, point_forces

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
