"""rom.reduced.fields: replaying the FE's kernels along a displacement history gives the FE's
fields."""

import numpy as np
import pytest

from rom.reduced.fields import FIELD_QUANTITIES, element_fields
from rom.reduction.io import load_rom


def test_replay_of_the_fe_displacement_is_the_fe(e2e):
    out, _ = e2e
    fom = load_rom(out).reductor.fom
    snap = np.load(out / "fe" / "NL10_A0.5" / "snapshots.npz")
    fields = element_fields(fom, snap["u"], snap["activation"], snap["times"])
    for q in FIELD_QUANTITIES:
        assert np.array_equal(np.isnan(fields[q]), np.isnan(snap[q])), q
        ok = np.isfinite(snap[q])
        assert np.allclose(fields[q][ok], snap[q][ok], rtol=1e-9, atol=1e-12), q
    belly = fom.mesh.subdomains["belly"]
    some = element_fields(fom, snap["u"], snap["activation"], snap["times"], ("p",), "belly")
    assert np.allclose(some["p"][:, belly], snap["p"][:, belly])
    assert np.all(np.isnan(np.delete(some["p"], belly, axis=1)))


def test_a_failed_step_and_bad_arguments(e2e):
    out, _ = e2e
    fom = load_rom(out).reductor.fom
    snap = np.load(out / "fe" / "L_A0.5" / "snapshots.npz")
    u = snap["u"].copy()
    u[5:] = np.inf  # a reduced solve that failed at step 5
    p = element_fields(fom, u, snap["activation"], snap["times"], ("p",))["p"]
    assert np.all(np.isfinite(p[:5])) and np.all(np.isnan(p[5:]))
    with pytest.raises(ValueError, match="unknown quantity"):
        element_fields(fom, u, snap["activation"], snap["times"], ("pressure",))
    with pytest.raises(ValueError, match="u_hist must be"):
        element_fields(fom, u[:, :3], snap["activation"], snap["times"])
