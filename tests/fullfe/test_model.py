"""The muscle model on a coarse mesh: geometry, sanity against physics, outputs."""

import numpy as np
import pytest

from fullfe.base.config import load_config, merge
from fullfe.muscle.geometry import build_mesh, geometry_from_config
from fullfe.muscle.model import build_model
from fullfe.muscle.outputs import build_sampler
from fullfe.muscle.profiles import get_profile
from fullfe.runs.run import run_profile


@pytest.fixture(scope="module")
def model(coarse_cfg):
    return build_model(coarse_cfg)


def _run(model, name):
    rec = {}
    summary = run_profile(model, get_profile(name), recorder=rec)
    return summary, rec


def test_geometry_and_mesh(coarse_cfg):
    geo = geometry_from_config(coarse_cfg)
    mesh = build_mesh(geo)
    W, h, La = geo.W, geo.h, geo.aponeurosis_length
    assert W == pytest.approx(3.0 * np.sin(np.radians(47)))
    assert h == pytest.approx(3.0 * np.cos(np.radians(47)))
    from skfem import CellBasis, ElementQuad1

    dx = CellBasis(mesh, ElementQuad1(), intorder=2).dx
    assert dx.min() > 0  # every element positively oriented
    areas = {k: dx[v].sum() for k, v in mesh.subdomains.items()}
    assert areas["belly"] == pytest.approx(W * La)
    assert areas["aponeurosis"] == pytest.approx(2 * 0.3 * La)
    assert areas["tendon"] == pytest.approx(2 * 0.3 * 2.0)
    bottom = mesh.p[:, np.unique(mesh.facets[:, mesh.boundaries["bottom"]])]
    top = mesh.p[:, np.unique(mesh.facets[:, mesh.boundaries["top"]])]
    assert np.allclose(bottom[1], -2.0) and np.all(bottom[0] <= 0)
    assert np.allclose(top[1], h + La + 2.0) and np.all(top[0] >= W)
    # belly elements follow the fibres: their u-edges are parallel to N
    t = mesh.t[:, mesh.subdomains["belly"]]
    edge = mesh.p[:, t[1]] - mesh.p[:, t[0]]
    N = geo.fibre_direction()[:2]
    assert np.allclose(np.abs(N @ edge) / np.linalg.norm(edge, axis=0), 1.0)


def test_sampler_rois_and_lines(model):
    belly = model.mesh.subdomains["belly"]
    s = build_sampler(model.mesh, model.geometry, belly, model.sites)
    for _, (_, _, w) in s.roi_index.items():
        assert w.sum() == pytest.approx(1.0) and np.all(w > 0)
    for d in s.line_distance.values():
        assert d.size >= 50 and d[0] == 0.0 and np.all(np.diff(d) > 0)
    assert s.line_distance["L1"][-1] == pytest.approx(3.0)
    g = model.geometry
    assert s.line_distance["L_long"][-1] == pytest.approx(np.hypot(g.W, g.h + 6.0))
    assert s.line_distance["L_short"][-1] == pytest.approx(np.hypot(g.W, 6.0 - g.h))
    # a linear field in (s, u) is reproduced exactly along the lines
    ss, uu = np.meshgrid((np.arange(g.n_along) + 0.5) / g.n_along,
                         (np.arange(g.n_fibre) + 0.5) / g.n_fibre, indexing="ij")
    field = {"f": (2 * ss + 3 * uu).ravel()}
    vals = s.lines(field)
    st = s.line_st["L2"]
    inner = (st[:, 1] > 1 / g.n_fibre) & (st[:, 1] < 1 - 1 / g.n_fibre)
    assert np.allclose(vals["L2"]["f"][inner], (2 * st[:, 0] + 3 * st[:, 1])[inner])


def test_force_sanity(model):
    res = {n: _run(model, n) for n in ("L_A0.1", "L_A0.5", "L_A1.0", "NL10_A1.0")}
    forces = {n: r[1]["history"].force for n, r in res.items()}
    for n, f in forces.items():
        assert f[0] == pytest.approx(0.0, abs=1e-9), n  # zero at t = 0
        assert res[n][0]["equilibrium_imbalance_N"] < 1e-8  # top and bottom reactions balance
    assert forces["L_A0.1"][-1] < forces["L_A0.5"][-1] < forces["L_A1.0"][-1]
    assert np.all(np.diff(forces["L_A1.0"]) > 0)  # linear profile: monotone
    assert forces["NL10_A1.0"][-1] > 0


def test_path_independent_without_viscosity(coarse_cfg):
    """Without Prony terms and with f_V = 1 the model is hyperelastic: the state at t = 1
    depends only on a(1), not on the path (linear vs non-linear)."""
    elastic = merge(coarse_cfg, {"prony": {"g": [0.0] * 5},
                                 "fibre": {"velocity_dependence": False}})
    m = build_model(elastic)
    a1 = float(0.5 * -np.expm1(-10.0))  # NL10_A0.5 reaches A0 (1 - e^-10) at t = 1
    _, nl = _run(m, "NL10_A0.5")
    _, lin = _run(m, f"linear:A0={a1!r}")
    assert nl["history"].force[-1] > 0.1
    assert lin["history"].force[-1] == pytest.approx(nl["history"].force[-1], rel=1e-8)
    # with viscosity the paths differ measurably (the check above can fail)
    _, visc = _run(build_model(coarse_cfg), "NL10_A0.5")
    _, visc_lin = _run(build_model(coarse_cfg), f"linear:A0={a1!r}")
    assert abs(visc["history"].force[-1] / visc_lin["history"].force[-1] - 1) > 1e-4


def test_bad_configuration():
    with pytest.raises(ValueError, match="pennation_deg"):
        build_model(load_config(geometry={"pennation_deg": 95.0}))
    with pytest.raises(ValueError, match="n_fibre"):
        build_model(load_config(mesh={"n_fibre": 0}))
    with pytest.raises(ValueError, match="strip_width"):
        build_model(load_config(geometry={"strip_width": -0.3}))
    with pytest.raises(ValueError, match="unknown configuration key"):
        load_config(mesh={"n_fiber": 3})


def test_falling_activation_from_a_csv_file(model, tmp_path):
    """A rise-and-fall history given as a CSV file: the force follows it up and down (the
    viscous matrix makes it lag a little), and the supports stay in balance."""
    path = tmp_path / "rise_fall.csv"
    path.write_text("t,a\n0,0\n0.5,0.6\n1.0,0.1\n")
    prof = get_profile(str(path))
    summary, rec = _run(model, str(path))
    h = rec["history"]
    np.testing.assert_allclose(h.activation, prof(h.times), rtol=0, atol=0)
    k = int(np.argmax(h.force))
    assert 0.4 <= h.times[k] <= 0.7  # the peak follows the activation's
    assert h.force[-1] < 0.5 * h.force[k]  # ... and so does the fall (measured 0.41)
    assert np.all(np.diff(h.force[h.times > 0.7]) < 0)
    assert summary["equilibrium_imbalance_N"] < 1e-8
