"""The observers (rom/reduced/observers.py): the force, RoI and indicator points evaluated after
the solve, for the whole history at once, are what a step-by-step evaluation inside the loop
gives; through a cut-back step they integrate the sub-steps the loop made."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fullfe.fem.quasistatic import SLOW
from fullfe.muscle.model import build_model
from fullfe.muscle.profiles import Profile
from rom.reduced import dynamics as dyn
from rom.reduced import operator as opr
from rom.reduced.newton import NewtonControl
from rom.reduced.observers import observe
from rom.reduced.pointwise import fbar, point_force
from rom.reduction.pod import pod
from rom.reduction.reductor import GalerkinReductor
from rom.reduction.snapshots import fe_snapshots, snapshot_matrix

PROFILE = "NL10_A0.3"
JUMP = Profile(name="jump", family="csv", A0=1.0, times=(0.0, 0.2, 0.3, 1.0),
               values=(0.0, 0.0, 1.0, 1.0))
"""The activation jumps from 0 to 1 within a step (t = 0.2 to 0.3)."""


@pytest.fixture(scope="module")
def model(coarse_cfg):
    """A reduced model of 8 POD modes at every Gauss point, with an indicator of 4 more modes
    at every Gauss point too."""
    fom = build_model(coarse_cfg)
    snaps = [fe_snapshots(fom, p) for p in (PROFILE, "L_A0.5")]
    red0 = GalerkinReductor(fom, np.eye(int((~fom.problem.constrained()).sum())))
    U = snapshot_matrix(snaps, red0.free, normalize=True)
    modes = pod(U, modes=12)[0]
    red = GalerkinReductor(fom, modes[:, :8], indicator=(modes[:, 8:], red0.wdet.copy()))
    return red.reduce()


def _step_by_step(op, times, a, Q):
    """The force, the RoI points' (F-bar, S, S_vol) and the indicator's residual at each
    step, each point set's states advanced step by step (what the loop did before)."""
    def update(mat, pts, q, states, h, an):
        fz = opr.freeze(mat, states, h)
        f = opr.point_f(pts, q)
        d, (S, S_vol, parts), _ = jax.vmap(point_force, in_axes=opr._P)(mat, f, pts.weight,
                                                                        fz, an)
        return d, opr.advance(mat, states, parts, h), S, S_vol, f

    @jax.jit
    def run(Q, a, h):
        sets = ([(m, p) for m, p in zip(op.materials, op.force, strict=True)]
                + [(op.materials[op.roi_group], op.roi)]
                + [(m, p) for m, p in zip(op.materials, op.indicator, strict=True)])
        states = [opr.init_states(m, p, jnp.zeros(p.G.shape[-1])) for m, p in sets]

        def step(states, x):
            q, an, hn = x
            out = [update(m, p, q, s, hn, an) for (m, p), s in zip(sets, states, strict=True)]
            nf = len(op.force)
            force = -op.thickness * sum(jnp.sum(h * o[0]) for h, o in
                                        zip(op.force_rows, out[:nf], strict=True))
            _, _, S, S_vol, f = out[nf]
            R = op.thickness * sum(o[0].reshape(-1) @ p.G.reshape(-1, p.G.shape[-1])
                                   for o, p in zip(out[nf + 1:], op.indicator, strict=True))
            return [o[1] for o in out], (force, (jax.vmap(fbar)(f), S, S_vol), R)

        return jax.lax.scan(step, states, (Q, a, h))[1]

    h = jnp.concatenate([jnp.asarray([SLOW]), jnp.diff(times)])
    return run(Q, a, h)


def test_the_observers_are_the_step_by_step_outputs(model):
    op, times = model.op, jnp.asarray(model.times)
    a = jnp.asarray(model.contraction(PROFILE)[0])
    out = dyn.solve(op, times, a, model.control)
    assert bool(np.all(out["converged"])) and int(out["substeps"]) == 0
    force, (Fb, S, S_vol), R = _step_by_step(op, times, a, out["q"])
    np.testing.assert_allclose(out["force"], force, rtol=1e-10,
                               atol=1e-12 * float(jnp.max(jnp.abs(force))))
    for got, ref in zip(out["fields"], (Fb, S, S_vol), strict=True):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * float(jnp.max(jnp.abs(ref))))
    scale = float(jnp.max(jnp.abs(R)))
    assert scale > 0 and R.shape == out["indicator"].shape
    np.testing.assert_allclose(out["indicator"], R, rtol=0, atol=1e-7 * scale)


def test_through_a_cut_back_step_they_integrate_its_sub_steps(model):
    """Held to 6 Newton evaluations, the jump's step is cut back. The observers then give
    what a solve on the grid with the sub-steps' ends added gives (where no step is cut
    back): their history integrated over the sub-steps. Integrated over the whole step
    instead, the RoI stress there moves by far more."""
    op, times = model.op, np.asarray(model.times)
    ctl = NewtonControl(xtol=1e-8, max_iter=6)
    a = model.contraction(JUMP)[0]
    out = dyn.solve(op, jnp.asarray(times), jnp.asarray(a), ctl)
    assert bool(np.all(out["converged"])) and out["cutbacks"][3] >= 1
    n = int(out["substeps"])
    subs = np.asarray(out["substep_times"])
    assert 1 <= n <= dyn.SUBSTEPS and np.all(np.isfinite(subs[:n]))
    assert np.all(np.isinf(subs[n:])) and np.any((subs > times[2]) & (subs < times[3]))
    assert np.min(np.abs(subs[:n, None] - times[None, :])) > 1e-6  # strictly inside steps
    fine_t = np.sort(np.concatenate([times, subs[:n]]))
    fine = dyn.solve(op, jnp.asarray(fine_t), jnp.asarray(np.interp(fine_t, times, a)), ctl)
    assert bool(np.all(fine["converged"])) and not np.any(fine["cutbacks"])
    keep = np.searchsorted(fine_t, times)
    S, S_fine = out["fields"][1], fine["fields"][1][keep]
    scale = float(np.max(np.abs(S_fine)))
    np.testing.assert_allclose(out["q"], fine["q"][keep], rtol=0,
                               atol=1e-7 * float(np.max(np.abs(fine["q"]))))
    np.testing.assert_allclose(out["force"], fine["force"][keep], rtol=1e-6,
                               atol=1e-9 * float(np.max(np.abs(fine["force"]))))
    np.testing.assert_allclose(S, S_fine, rtol=0, atol=1e-6 * scale)
    whole = observe(op, jnp.asarray(times), jnp.asarray(a), out["q"])  # no sub-steps
    assert float(np.max(np.abs(whole["fields"][1] - S))) > 1e-4 * scale


def test_a_solve_that_fails_reports_inf_outputs(model):
    a = np.linspace(0.0, 0.3, model.times.size)
    a[4:] = np.nan
    out = dyn.solve(model.op, jnp.asarray(model.times), jnp.asarray(a), model.control)
    ok = np.asarray(out["converged"])
    assert ok[:4].all() and not ok[4:].any()
    assert np.all(np.isfinite(out["force"][:4])) and np.all(np.isinf(out["force"][4:]))
    assert np.all(np.isfinite(out["indicator"][:4])) and np.all(np.isinf(out["indicator"][4:]))
    roi = model.roi_outputs(out["fields"])  # the RoI columns too: finite, then inf
    assert all(np.all(np.isfinite(v[:4])) and np.all(np.isinf(v[4:])) for v in roi.values())
