"""Material-point checks of the constitutive laws against closed forms written out by hand.

Every expected value here is computed with numpy from the Cauchy-stress formulas of the
isochoric-invariant formulation (no autodiff, no call into ``fullfe.materials`` for the
formulas), so a wrong sign, factor or invariant in the library's energy/autodiff path shows up.

    sigma = (2/J) dev[(W1 + I1b W2) bb - W2 bb^2 + W4 ab x ab] + U'(J) I + sigma_FB/J n x n

with bb = J^(-2/3) F F^T, ab = J^(-1/3) F N, n = F N / |F N|, dev(A) = A - tr(A)/3 I.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

from fullfe.base.config import load_config
from fullfe.materials import (
    drive,
    load_materials,
    material,
    plane_strain_stretch,
    simple_shear,
    uniaxial_plane_strain,
)
from fullfe.materials.energies import matrix_dev, matrix_vol, pk2, tendon_dev, tendon_vol
from fullfe.materials.fibre import force_length, force_passive, force_velocity
from fullfe.materials.kinematics import VOIGT_SCALE, invariants

CFG = load_config()
TEN = CFG["tendon"]
MAT = CFG["matrix"]
FIB = CFG["fibre"]
THETA = np.radians(CFG["geometry"]["pennation_deg"])
N_REF = np.array([np.sin(THETA), np.cos(THETA), 0.0])
RIVLIN = {(1, 0): "c10", (0, 1): "c01", (2, 0): "c20", (1, 1): "c11", (0, 2): "c02",
          (3, 0): "c30", (2, 1): "c21", (1, 2): "c12", (0, 3): "c03"}
NO_VISC = {"g": [0.0] * 5}
I3 = np.eye(3)


# ----------------------------------------------------------------- hand-written closed forms
def dev(A):
    return A - np.trace(A) / 3.0 * I3


def fl_ref(ls):
    """Eq. 6, zero outside [0.4, 1.6]."""
    ls = np.asarray(ls, dtype=float)
    f = np.where(ls <= 0.6, 9 * (ls - 0.4) ** 2,
                 np.where(ls <= 1.4, 1 - 4 * (1 - ls) ** 2, 9 * (ls - 1.6) ** 2))
    return np.where((ls < 0.4) | (ls > 1.6), 0.0, f)


def fp_ref(ls, g1=FIB["gamma1"], g2=FIB["gamma2"]):
    """Eq. 7."""
    ls = np.asarray(ls, dtype=float)
    e = np.exp(0.4 * g2)
    expo = g1 * (np.exp(g2 * (np.minimum(ls, 1.4) - 1)) - 1)
    lin = g1 * g2 * e * ls + g1 * ((1 - 1.4 * g2) * e - 1)
    return np.where(ls <= 1.0, 0.0, np.where(ls <= 1.4, expo, lin))


def fv_ref(rate, rmin=FIB["rate_min"], kc=FIB["k_c"], ke=FIB["k_e"], d=FIB["d"]):
    """Eq. 8, floored at 0 for shortening faster than rate_min."""
    out = []
    for v in np.atleast_1d(rate):
        r = v / rmin
        if v <= 0:
            out.append(max((1 - r) / (1 + kc * r), 0.0) if r <= 1 else 0.0)
        else:
            out.append(d - (d - 1) * (1 + r) / (1 - kc * ke * r))
    return np.array(out)


def tendon_sigma(F):
    """Eq. 1: sigma = (2/J) W1 dev(bb) + K (J - 1) I."""
    J = np.linalg.det(F)
    bb = J ** (-2 / 3) * F @ F.T
    x = np.trace(bb) - 3
    W1 = TEN["c10"] + 2 * TEN["c20"] * x + 3 * TEN["c30"] * x**2
    return 2 / J * W1 * dev(bb) + TEN["bulk"] * (J - 1) * I3


def muscle_sigma(F, a=0.0, rate=0.0, N=N_REF, exp_comp=True):
    """Eqs. 2-8 in Cauchy form; returns (sigma, sigma_vol, sigma_fibre)."""
    J = np.linalg.det(F)
    bb = J ** (-2 / 3) * F @ F.T
    I1 = np.trace(bb)
    I2 = 0.5 * (I1**2 - np.trace(bb @ bb))
    ab = J ** (-1 / 3) * F @ N
    I4 = ab @ ab
    x, y = I1 - 3, I2 - 3
    W1 = sum(i * MAT[k] * x ** (i - 1) * y**j for (i, j), k in RIVLIN.items() if i > 0)
    W2 = sum(j * MAT[k] * x**i * y ** (j - 1) for (i, j), k in RIVLIN.items() if j > 0)
    W4 = MAT["k0"] * MAT["k1"] * 2 * (I4 - 1) * np.exp(MAT["k1"] * (I4 - 1) ** 2)
    if I4 < 1 and not exp_comp:
        W4 = 0.0
    s_iso = 2 / J * dev((W1 + I1 * W2) * bb - W2 * bb @ bb + W4 * np.outer(ab, ab))
    s_vol = MAT["bulk"] * np.log(J) / J * I3
    FN = F @ N
    lam = np.linalg.norm(FN)
    ls = lam / FIB["lambda_opt"]
    s_fb = FIB["sigma_max"] * ls * (a * fl_ref(ls) * fv_ref(rate)[0] + fp_ref(ls))
    n = FN / lam
    s_f = s_fb / J * np.outer(n, n)
    return s_iso + s_vol + s_f, s_vol, s_f


def assert_sigma(got, want, rtol=1e-10):
    """All 3x3 components, relative to the largest one; the deviator separately (the bulk
    modulus K = 1e5 makes the spherical part dominate when J != 1)."""
    scale = np.abs(want).max()
    np.testing.assert_allclose(got, want, rtol=rtol, atol=rtol * scale)
    dg, dw = dev(got), dev(want)
    np.testing.assert_allclose(dg, dw, rtol=rtol, atol=rtol * np.abs(dw).max())


# ------------------------------------------------------------------------ deformation sets
# (l1, l2): isochoric and not (J = l1 l2 != 1), tension and compression
STRETCHES = [(1.1, 1 / 1.1), (0.85, 1 / 0.85), (1.2, 0.9), (1.05, 1.01), (0.95, 0.99),
             (1.001, 0.9995), (1.3, 1 / 1.3), (0.7, 1.6)]
# 2.0 reaches lambda* > 1.4 (f_L right branch, f_P linear); -0.5, -0.8 shorten the fibre to
# lambda* < 0.6 (f_L left branch, I4bar < 1)
GAMMAS = [0.05, 0.3, 1.0, 2.0, -0.5, -0.8]


NH = 2 * (len(STRETCHES) + len(GAMMAS))  # one history length for all runs: one jit compile


def all_F():
    Fs = [plane_strain_stretch(l1, l2)[0] for l1, l2 in STRETCHES]
    Fs += list(simple_shear(GAMMAS))
    return np.array(Fs)


def paired(Fs):
    """Each F twice: the second entry of each pair has fibre rate 0 (constant F)."""
    return np.repeat(Fs, 2, axis=0), np.arange(2 * len(Fs), dtype=float)


@pytest.fixture(scope="module")
def mats():
    return load_materials(prony=NO_VISC)


def test_deformations_cover_regimes():
    Fs = all_F()
    J = np.linalg.det(Fs)
    ls = np.linalg.norm(Fs @ N_REF, axis=1) / FIB["lambda_opt"]
    assert np.any(np.abs(J - 1) > 0.05) and np.any(np.abs(J - 1) < 1e-12)
    assert ls.min() < 0.6 and np.any((ls > 1.0) & (ls < 1.4)) and ls.max() > 1.4


def test_tendon_closed_form(mats):
    Fs = all_F()
    out = drive(mats["tendon"], *paired(Fs))
    for k, F in enumerate(Fs):
        want = tendon_sigma(F)
        for j in (2 * k, 2 * k + 1):
            assert_sigma(out.sigma[j], want)
        J = np.linalg.det(F)
        assert out.p[2 * k] == pytest.approx(-TEN["bulk"] * (J - 1), rel=1e-10, abs=1e-9)
        assert out.p_hyd[2 * k] == pytest.approx(-np.trace(want) / 3, rel=1e-10, abs=1e-9)


@pytest.mark.parametrize("a", [0.0, 0.4, 1.0])
def test_muscle_closed_form(mats, a):
    """Viscosity off; a = 0 passive, a > 0 active with constant F (rate 0, f_V = 1)."""
    Fs = all_F()
    F_hist, t = paired(Fs)
    out = drive(mats["muscle"], F_hist, t, activation=a)
    for k, F in enumerate(Fs):
        want, s_vol, s_f = muscle_sigma(F, a=a)
        j = 2 * k + 1  # constant F over this step: rate 0
        assert_sigma(out.sigma[j], want)
        if a == 0:  # no active stress: the history does not matter
            assert_sigma(out.sigma[2 * k], want)
        J = np.linalg.det(F)
        # pressure of the volumetric stress = -U'(J) = -K ln J / J
        assert out.p[j] == pytest.approx(-MAT["bulk"] * np.log(J) / J, rel=1e-10, abs=1e-9)
        assert out.p[j] == pytest.approx(-np.trace(s_vol) / 3, rel=1e-10, abs=1e-9)
        # hydrostatic pressure of the whole 3-D stress, sigma_33 included
        assert out.p_hyd[j] == pytest.approx(-np.trace(want) / 3, rel=1e-10,
                                             abs=1e-10 * np.abs(want).max())
        if abs(J - 1) < 1e-12 and np.abs(want[2, 2]) > 1e-3:
            # plane strain: sigma_33 != 0, and p_hyd is not the in-plane mean
            assert abs(out.p_hyd[j] + (want[0, 0] + want[1, 1]) / 3) > 1e-3
        # PK2 consistency: S = J F^-1 sigma F^-T
        Fi = np.linalg.inv(F)
        np.testing.assert_allclose(out.S[j], np.linalg.det(F) * Fi @ want @ Fi.T,
                                   rtol=1e-10, atol=1e-10 * np.abs(out.S[j]).max())


def test_pk2_chain_rule_matches_autodiff_over_c(mats):
    """The PK2 by the invariants' closed-form derivatives (``pk2``) equals ``jax.grad`` of
    the same energy over the six components of C (the off-diagonal ones counted twice), to
    round-off: both laws' energies, at full 3-D deformations (no plane strain) and a fibre
    direction out of the plane."""
    def by_autodiff(energy, c, N):
        v = tuple(c[i] for i in range(6))
        dW = jax.grad(lambda *x: energy(*invariants(x, N)), argnums=tuple(range(6)))(*v)
        return jnp.asarray(VOIGT_SCALE) * jnp.stack(dW)

    rng = np.random.default_rng(7)
    N = jnp.asarray(np.array([0.6, 0.64, 0.48]))
    m, t = mats["muscle"], mats["tendon"]
    energies = [
        lambda i1, i2, i4, J: matrix_dev(i1, i2, i4, m.c, m.k0, m.k1, m.exp_in_compression),
        lambda i1, i2, i4, J: matrix_vol(J, m.bulk),
        lambda i1, i2, i4, J: tendon_dev(i1, t.c),
        lambda i1, i2, i4, J: tendon_vol(J, t.bulk)]
    cs = []
    for _ in range(40):
        F = np.eye(3) + 0.25 * rng.standard_normal((3, 3))
        if np.linalg.det(F) < 0.3:
            continue
        C = F.T @ F
        cs.append([C[0, 0], C[1, 1], C[2, 2], C[0, 1], C[0, 2], C[1, 2]])
    cs = jnp.asarray(np.array(cs))
    assert cs.shape[0] > 20
    for energy in energies:  # every state at once (jitted: eager dispatch was most of the time)
        want = np.asarray(jax.jit(jax.vmap(lambda c, e=energy: by_autodiff(e, c, N)))(cs))
        got = np.asarray(jax.jit(jax.vmap(lambda c, e=energy: pk2(e, c, N)))(cs))
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12 * np.abs(w).max())


def test_active_fibre_stress_is_along_fibre(mats):
    """sigma(a) - sigma(0) is the active fibre stress sigma_max (lam/lam0) a f_L / J n x n."""
    Fs = all_F()
    F_hist, t = paired(Fs)
    s1 = drive(mats["muscle"], F_hist, t, activation=1.0).sigma[1::2]
    s0 = drive(mats["muscle"], F_hist, t, activation=0.0).sigma[1::2]
    for k, F in enumerate(Fs):
        FN = F @ N_REF
        lam = np.linalg.norm(FN)
        n = FN / lam
        ls = lam / FIB["lambda_opt"]
        want = FIB["sigma_max"] * ls * fl_ref(ls) / np.linalg.det(F) * np.outer(n, n)
        np.testing.assert_allclose(s1[k] - s0[k], want, rtol=1e-8, atol=1e-8)


def test_exp_term_switch_in_compression():
    m = load_materials(prony=NO_VISC, matrix={"fibre_exp_in_compression": False})["muscle"]
    Fs = all_F()
    out = drive(m, *paired(Fs))
    I4 = np.array([np.linalg.det(F) ** (-2 / 3) * np.sum((F @ N_REF) ** 2) for F in Fs])
    assert np.any(I4 < 1) and np.any(I4 > 1)
    for k, F in enumerate(Fs):
        want = muscle_sigma(F, exp_comp=False)[0]
        assert_sigma(out.sigma[2 * k + 1], want)
        if I4[k] < 0.9:  # the switch matters there
            assert np.abs(want - muscle_sigma(F)[0]).max() > 1e-3


def test_viscous_muscle_at_constant_F_is_hyperelastic():
    """With the Prony terms on, a history at constant F has no stress rate: H = 0."""
    m = load_materials()["muscle"]
    F = plane_strain_stretch(1.2, 0.9)[0]
    out = drive(m, np.repeat(F[None], NH, axis=0), np.geomspace(1.0, 100.0, NH) - 1.0, 0.7)
    for s in out.sigma:
        assert_sigma(s, muscle_sigma(F, a=0.7)[0])



@pytest.mark.parametrize("lag", [0.0, 1e-4])
def test_frozen_history_is_the_step_by_step_update(lag):
    """``Muscle.frozen_history`` (the closed form of the state recurrences, one product over
    the steps) gives what ``freeze`` after ``advance`` through every earlier step gives, at
    uneven steps from an infinitely slow first one, for a lagged and an unlagged fibre
    rate."""
    import equinox as eqx

    from fullfe.fem.quasistatic import SLOW
    from fullfe.materials.kinematics import to_voigt

    m = eqx.tree_at(lambda x: x.rate_lag, load_materials()["muscle"], lag)
    rng = np.random.default_rng(3)
    nt, P = 17, 3
    h = np.concatenate([[SLOW], rng.uniform(0.002, 0.08, nt - 1)])
    stretch = 1.0 + np.cumsum(rng.normal(0.0, 0.03, (nt, P)), axis=0)
    F = plane_strain_stretch(stretch.ravel(), (1.0 / stretch.ravel()) ** 0.9)
    c = to_voigt(jnp.einsum("nki,nkj->nij", F, F)).reshape(nt, P, 6)
    rest = jax.vmap(m.init_state)(to_voigt(jnp.tile(jnp.eye(3), (P, 1, 1))))
    parts = jax.vmap(jax.vmap(m.parts))(c)
    state, loop = rest, []
    for n in range(nt):
        loop.append(jax.vmap(m.freeze, in_axes=(0, None))(state, h[n]))
        state = jax.vmap(m.advance, in_axes=(0, 0, None))(
            state, jax.tree.map(lambda x, n=n: x[n], parts), h[n])
    loop = jax.tree.map(lambda *x: np.stack(x), *loop)
    closed = m.frozen_history(rest, parts, jnp.asarray(h))
    for name, a, b in zip(loop._fields, loop, closed, strict=True):
        assert np.shape(b) == np.shape(a), name
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * np.max(np.abs(a)),
                                   err_msg=name)
    assert np.max(np.abs(loop.h_dev[2:])) > 1e-3  # the history terms are not trivially zero
    # a failed step (non-finite parts at step 9 of point 1) reaches no earlier step, no
    # other point
    broken = m.frozen_history(rest, jax.tree.map(lambda x: x.at[9, 1].set(jnp.nan), parts),
                              jnp.asarray(h))
    for a, b in zip(closed, broken, strict=True):
        np.testing.assert_array_equal(np.delete(b, 1, axis=1), np.delete(a, 1, axis=1))
        np.testing.assert_array_equal(b[:9, 1], a[:9, 1])
        assert np.all(np.isnan(b[9:, 1]))

# ------------------------------------------------------------------------- fibre curves
def test_force_length_curve():
    ls = np.linspace(0.2, 1.8, 321)
    np.testing.assert_allclose(np.asarray(force_length(ls)), fl_ref(ls), rtol=1e-14, atol=1e-15)
    for b in (0.6, 1.4):  # continuity at the branch points
        lo, hi = force_length(b - 1e-10), force_length(b + 1e-10)
        assert float(lo) == pytest.approx(0.36, abs=1e-8) and float(hi) == pytest.approx(
            0.36, abs=1e-8)
    assert float(force_length(1.0)) == 1.0
    for out in (0.0, 0.3, 0.399, 1.601, 2.0, 3.0):  # 9(l-0.4)^2 or 9(l-1.6)^2 would be > 0
        assert float(force_length(out)) == 0.0
    assert float(force_length(0.45)) == pytest.approx(9 * 0.05**2, rel=1e-12)
    assert float(force_length(1.55)) == pytest.approx(9 * 0.05**2, rel=1e-12)


def test_force_passive_curve():
    g1, g2 = FIB["gamma1"], FIB["gamma2"]
    ls = np.linspace(0.5, 2.0, 301)
    np.testing.assert_allclose(np.asarray(force_passive(ls, g1, g2)), fp_ref(ls), rtol=1e-13,
                               atol=1e-15)
    assert float(force_passive(0.9, g1, g2)) == 0.0
    assert float(force_passive(1.2, g1, g2)) == pytest.approx(g1 * (np.exp(0.2 * g2) - 1))
    # C1 continuity at 1.4 (value and slope) and C0 at 1
    h = 1e-6
    f = lambda v: float(force_passive(v, g1, g2))  # noqa: E731
    assert f(1.4 - 1e-12) == pytest.approx(f(1.4 + 1e-12), rel=1e-9)
    assert (f(1.4) - f(1.4 - h)) / h == pytest.approx((f(1.4 + h) - f(1.4)) / h, rel=1e-4)
    assert f(1.0 + 1e-12) == pytest.approx(0.0, abs=1e-11)
    assert (f(1.6) - f(1.5)) / 0.1 == pytest.approx(g1 * g2 * np.exp(0.4 * g2), rel=1e-12)


def test_force_velocity_curve():
    p = (FIB["rate_min"], FIB["k_c"], FIB["k_e"], FIB["d"])
    rmin = p[0]
    rates = np.concatenate([np.linspace(2 * rmin, -2 * rmin, 201), [rmin, 0.0]])
    np.testing.assert_allclose(np.asarray(force_velocity(rates, *p)), fv_ref(rates),
                               rtol=1e-13, atol=1e-15)
    assert float(force_velocity(0.0, *p)) == 1.0
    assert float(force_velocity(rmin, *p)) == pytest.approx(0.0, abs=1e-15)
    assert float(force_velocity(1.5 * rmin, *p)) == 0.0  # beyond max shortening: floored
    assert float(force_velocity(1e-9, *p)) == pytest.approx(1.0, abs=1e-8)  # continuous at 0
    assert float(force_velocity(-1e-9, *p)) == pytest.approx(1.0, abs=1e-8)
    r = 0.5  # shortening at half the maximum rate: (1 - 0.5)/(1 + 5*0.5)
    assert float(force_velocity(r * rmin, *p)) == pytest.approx(0.5 / 3.5, rel=1e-13)
    r = -0.2  # lengthening at rate = 0.2 |rate_min|: d - (d-1)(0.8)/(1 + 25*0.2)
    assert float(force_velocity(r * rmin, *p)) == pytest.approx(1.5 - 0.5 * 0.8 / 6, rel=1e-13)
    big = float(force_velocity(-1e6 * rmin, *p))  # eccentric plateau d + (d-1)/(k_c k_e)
    assert big == pytest.approx(1.5 + 0.5 / 25, rel=1e-5)


# ------------------------------------------------------------------------ velocity path
@pytest.mark.parametrize("l_start, l_end, T", [(1.0, 1.3, 1.0), (1.3, 1.0, 0.02),
                                              (1.15, 1.0, 0.1)])
def test_fibre_rate_backward_difference(mats, l_start, l_end, T):
    """F = diag(l, 1/l, 1), l linear in t: the active fibre stress uses
    f_V((lam_{n+1} - lam_n)/dt), the first entry rate 0."""
    t = np.linspace(0.0, T, NH)
    l = l_start + (l_end - l_start) * t / T
    F = plane_strain_stretch(l)
    a = 0.8
    s_act = drive(mats["muscle"], F, t, a).S - drive(mats["muscle"], F, t, 0.0).S
    lam = np.sqrt(np.sin(THETA) ** 2 * l**2 + np.cos(THETA) ** 2 / l**2)
    rate = np.concatenate([[0.0], np.diff(lam) / np.diff(t)])
    ls = lam / FIB["lambda_opt"]
    want = FIB["sigma_max"] * ls * a * fl_ref(ls) * fv_ref(rate) / lam**2
    got = np.einsum("i,nij,j->n", N_REF, s_act, N_REF)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-10)
    # the difference is a pure N x N tensor
    np.testing.assert_allclose(s_act, got[:, None, None] * np.outer(N_REF, N_REF), atol=1e-9)
    fv = fv_ref(rate[1:])
    if l_end > l_start:
        assert np.all(rate[1:] > 0) and np.all(fv > 1.05)  # eccentric: f_V > 1 visible
    else:
        assert np.all(rate[1:] < 0) and np.all(fv < 0.95)
    if T == 0.02:
        assert np.any(rate < FIB["rate_min"]) and np.any(fv == 0.0)  # floored region hit


def test_velocity_dependence_switch():
    m = load_materials(prony=NO_VISC, fibre={"velocity_dependence": False})["muscle"]
    t = np.linspace(0.0, 0.1, NH)
    F = plane_strain_stretch(1.0 + 2.0 * t)
    out = drive(m, F, t, 1.0)
    for k in range(len(t)):
        assert_sigma(out.sigma[k], muscle_sigma(F[k], a=1.0)[0], rtol=1e-9)


# ----------------------------------------------------------------- uniaxial plane strain
def _lateral_ref(sig, l1, **kw):
    return brentq(lambda l2: sig(plane_strain_stretch(l1, l2)[0], **kw)[1, 1], 0.3, 3.0,
                  xtol=1e-15, rtol=1e-15)


@pytest.mark.parametrize("name", ["tendon", "muscle"])
def test_uniaxial_plane_strain_hyperelastic(mats, name):
    stretch = np.resize([1.0, 1.02, 1.05, 1.1, 0.95, 0.9, 1.2, 1.01, 1.0, 0.98, 1.03, 1.15], NH)
    t = np.arange(NH, dtype=float)
    m = mats[name]
    out = uniaxial_plane_strain(m, stretch, t, activation=0.0)
    sig = tendon_sigma if name == "tendon" else (lambda F: muscle_sigma(F)[0])
    for k, l1 in enumerate(stretch):
        l2 = _lateral_ref(sig, l1)
        assert out.F[k, 1, 1] == pytest.approx(l2, rel=1e-10)
        want = sig(plane_strain_stretch(l1, l2)[0])
        assert abs(out.sigma[k, 1, 1]) < 1e-9 * max(abs(want[0, 0]), 1.0)
        assert out.sigma[k, 0, 0] == pytest.approx(want[0, 0], rel=1e-8, abs=1e-10)
    # nearly incompressible: J ~ 1 but not exactly
    J = np.linalg.det(out.F)
    assert np.all(np.abs(J - 1) < 1e-3)


def test_uniaxial_plane_strain_viscous_active():
    m = material("muscle", CFG)
    t = np.linspace(0.0, 1.0, NH)
    stretch = 1.0 + 0.05 * t
    out = uniaxial_plane_strain(m, stretch, t, activation=t)
    s11 = np.abs(out.sigma[:, 0, 0]).max()
    assert s11 > 1.0
    np.testing.assert_allclose(out.sigma[:, 1, 1], 0.0, atol=1e-9 * s11)
    np.testing.assert_allclose(out.F[:, 0, 0], stretch, rtol=0, atol=0)


@pytest.mark.parametrize("visc, s0, a0", [(True, 1.1, 0.0), (True, 1.0, 1.0), (False, 1.0, 1.0)])
def test_uniaxial_plane_strain_first_entry(visc, s0, a0):
    m = load_materials(prony={} if visc else NO_VISC)["muscle"]
    t = np.linspace(0.0, 1.0, NH)
    out = uniaxial_plane_strain(m, s0 + 0.02 * t, t, activation=a0)
    s11 = max(np.abs(out.sigma[:, 0, 0]).max(), 1.0)
    np.testing.assert_allclose(out.sigma[1:, 1, 1], 0.0, atol=1e-9 * s11)  # later steps: fine
    assert abs(out.sigma[0, 1, 1]) < 1e-9 * s11  # entry 0: measured -0.55, 5.6, 2.5e-4
