"""Prony-series viscosity of the matrix (Eqs. 11-14, 21-22) against the exact convolution.

The reference is computed independently of the library: the hyperelastic PK2 stress
S~(t) of F = diag(l1(t), l2(t), 1) is written out by hand (isochoric-invariant derivatives,
numpy), its time derivative taken by complex step along the path, and

    H_p(t) = int_0^t exp(-(t - s)/tau_p) dS~/ds ds               (Eq. 22)

by adaptive quadrature (scipy.integrate.quad_vec). The driver's deviatoric stress
S - S_vol (a = 0 and f_P = 0 at these fibre stretches, so S_FB = 0) must equal
S~_dev + sum_p g_p H_p.
"""

import numpy as np
import pytest
from scipy.integrate import quad_vec, solve_ivp

from fullfe.base.config import load_config
from fullfe.materials import drive, load_materials, plane_strain_stretch, relaxation_step
from fullfe.materials.prony import prony_factors, prony_rate, prony_update

CFG = load_config()
MAT = CFG["matrix"]
G = np.array(CFG["prony"]["g"])
TAU = np.array(CFG["prony"]["tau"])
THETA = np.radians(CFG["geometry"]["pennation_deg"])
N_REF = np.array([np.sin(THETA), np.cos(THETA), 0.0])
RIVLIN = {(1, 0): "c10", (0, 1): "c01", (2, 0): "c20", (1, 1): "c11", (0, 2): "c02",
          (3, 0): "c30", (2, 1): "c21", (1, 2): "c12", (0, 3): "c03"}
I3 = np.eye(3)
# One history length for every driver run of this file (one jit compile): the length of
# relaxation_step(..., n=401).
N_STEPS = 401
LEN = len(relaxation_step(1.05, 1.0, 2.0, n=N_STEPS)[0])
H_STEP = 1e-30  # complex step


# ------------------------------------------------------------------ hand-written references
def S_tilde(l1, l2=None):
    """Hyperelastic PK2 of the matrix (Eqs. 3, 4) for F = diag(l1, l2, 1); l2 = 1/l1 by
    default. Works for complex l1, l2 (complex-step derivatives). Returns (S_dev, S_vol),
    each (..., 3, 3).

    S_dev = 2 [W1 dI1b/dC + W2 dI2b/dC + W4 dI4b/dC] with
    dI1b/dC = J^-2/3 (I - I1/3 C^-1), dI2b/dC = J^-4/3 (I1 I - C - 2/3 I2 C^-1),
    dI4b/dC = J^-2/3 (N x N - I4/3 C^-1);  S_vol = J U'(J) C^-1 = K ln J C^-1.
    """
    l1 = np.asarray(l1)
    l2 = 1.0 / l1 if l2 is None else np.asarray(l2) + 0 * l1
    c = np.stack([l1**2, l2**2, np.ones_like(l1)], -1)  # diagonal of C
    J = l1 * l2
    I1 = c.sum(-1)
    I2 = c[..., 0] * c[..., 1] + c[..., 1] * c[..., 2] + c[..., 0] * c[..., 2]
    I4 = N_REF[0] ** 2 * c[..., 0] + N_REF[1] ** 2 * c[..., 1]
    j23 = J ** (-2 / 3)
    x, y, i4 = j23 * I1 - 3, j23**2 * I2 - 3, j23 * I4
    W1 = sum(i * MAT[k] * x ** (i - 1) * y**j for (i, j), k in RIVLIN.items() if i > 0)
    W2 = sum(j * MAT[k] * x**i * y ** (j - 1) for (i, j), k in RIVLIN.items() if j > 0)
    W4 = MAT["k0"] * MAT["k1"] * 2 * (i4 - 1) * np.exp(MAT["k1"] * (i4 - 1) ** 2)
    diag = lambda v: np.einsum("...i,ij->...ij", v, I3)  # noqa: E731
    Ci, Cm = diag(1 / c), diag(c)
    s = lambda v: np.asarray(v)[..., None, None]  # noqa: E731
    d1 = s(j23) * (I3 - s(I1 / 3) * Ci)
    d2 = s(j23**2) * (s(I1) * I3 - Cm - s(2 * I2 / 3) * Ci)
    d4 = s(j23) * (np.outer(N_REF, N_REF) - s(I4 / 3) * Ci)
    S_dev = 2 * (s(W1) * d1 + s(W2) * d2 + s(W4) * d4)
    S_vol = MAT["bulk"] * s(np.log(J)) * Ci
    return S_dev, S_vol


def H_exact(path, t_grid, part=0):
    """H_p (5, 3, 3) at the sorted times ``t_grid`` (first 0) for the stretch path
    ``path(s) -> (l1, l2)``, analytic on each interval of t_grid; ``part`` 0: dev, 1: vol."""
    def rate(s):
        return S_tilde(*path(s + 1j * H_STEP))[part].imag / H_STEP

    out = [np.zeros((len(TAU), 3, 3))]
    for a, b in zip(t_grid[:-1], t_grid[1:], strict=True):
        def f(s, b=b):
            return np.exp(-(b - s) / TAU)[:, None, None] * rate(s)[None]

        integral, _ = quad_vec(f, a, b, epsabs=1e-14, epsrel=1e-13)
        out.append(np.exp(-(b - a) / TAU)[:, None, None] * out[-1] + integral)
    return np.array(out)


def visco(S_t, H):
    return S_t + np.einsum("p,...pij->...ij", G, H)


def rel_err(got, want):
    return np.abs(got - want).max() / np.abs(want).max()


@pytest.fixture(scope="module")
def muscle():
    return load_materials()["muscle"]


def test_reference_matches_hyperelastic_driver():
    """The hand-written S~ agrees with the g = 0 material point (and S_FB = 0 here)."""
    m0 = load_materials(prony={"g": [0.0] * 5})["muscle"]
    t = np.arange(LEN, dtype=float)
    l1 = np.linspace(0.9, 1.1, LEN)
    l2 = np.where(np.arange(LEN) % 2 == 0, 1 / l1, 1.001 / l1)  # some J != 1
    out = drive(m0, plane_strain_stretch(l1, l2), t)
    S_dev, S_vol = S_tilde(l1, l2)
    np.testing.assert_allclose(out.S_vol, S_vol, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(out.S - out.S_vol, S_dev, rtol=1e-10, atol=1e-12)
    lam = np.sqrt(np.einsum("i,nij,j->n", N_REF, np.einsum("nki,nkj->nij", out.F, out.F), N_REF))
    assert lam.max() / CFG["fibre"]["lambda_opt"] < 1.0  # f_P = 0: no fibre stress at a = 0


@pytest.mark.parametrize("t_r", [1.0, 0.1])
def test_ramp_and_hold_exact_convolution(muscle, t_r):
    t, l = relaxation_step(1.05, t_r, 600.0, n=N_STEPS)
    out = drive(muscle, plane_strain_stretch(l), t)
    S_dev = out.S - out.S_vol
    ramp = t <= t_r

    def path(s):
        return 1.0 + 0.05 * s / t_r, 1.0 / (1.0 + 0.05 * s / t_r)

    H_ramp = H_exact(path, t[ramp])  # chained over the driver's ramp grid
    want_ramp = visco(S_tilde(l[ramp])[0], H_ramp)
    hold = t >= t_r
    H_hold = np.exp(-(t[hold, None] - t_r) / TAU)[:, :, None, None] * H_ramp[-1][None]
    want_hold = visco(S_tilde(l[hold])[0], H_hold)
    # the recursion is exact on the hold (S~ constant) and O(dt^2) on the ramp
    # (dt = t_r / 39); measured: 1.6e-5 (t_r = 1), 1.9e-6 (t_r = 0.1)
    tol = 3e-5 if t_r == 1.0 else 4e-6
    assert rel_err(S_dev[hold], want_hold) < tol
    assert rel_err(S_dev[ramp], want_ramp) < tol
    # it does relax: from more than 6 x the long-term stress towards it
    s_inf = S_tilde(1.05)[0]
    assert S_dev[hold][0, 0, 0] > 6 * s_inf[0, 0]
    assert S_dev[-1, 0, 0] < 1.2 * s_inf[0, 0]
    assert np.all(np.diff(S_dev[hold][:, 0, 0]) < 0)
    # the volumetric part is not excited by an isochoric stretch
    assert np.abs(out.S_vol).max() < 1e-8


def test_fast_ramp_limit(muscle):
    """t_r -> 0: S_dev -> S~ (1 + sum_p g_p exp(-(t - t_r)/tau_p)); instantaneous 8.13 x."""
    t_r = 1e-3
    t, l = relaxation_step(1.05, t_r, 600.0, n=N_STEPS)
    out = drive(muscle, plane_strain_stretch(l), t)
    hold = t >= t_r
    S_dev = (out.S - out.S_vol)[hold]
    s_inf = S_tilde(1.05)[0]
    limit = s_inf[None] * (1 + np.exp(-(t[hold, None] - t_r) / TAU) @ G)[:, None, None]
    assert rel_err(S_dev, limit) < 1e-3  # measured 3.8e-4 (O(t_r / tau_1))
    assert S_dev[0, 0, 0] / s_inf[0, 0] == pytest.approx(1 + G.sum(), rel=1e-3)
    assert 1 + G.sum() == pytest.approx(8.13)


def test_volumetric_prony(muscle):
    """A dilatational ramp (F = diag(l, 1, 1)): S_vol = S~_vol + sum_p g_p L_p; p from it."""
    t_r = 1.0
    t, l = relaxation_step(1.0005, t_r, 60.0, n=N_STEPS)
    out = drive(muscle, plane_strain_stretch(l, 1.0), t)
    ramp = t <= t_r

    def path(s):
        return 1.0 + 0.0005 * s / t_r, 1.0 + 0 * s

    L_ramp = H_exact(path, t[ramp], part=1)
    hold = t >= t_r
    L_hold = np.exp(-(t[hold, None] - t_r) / TAU)[:, :, None, None] * L_ramp[-1][None]
    want = visco(S_tilde(l[hold], 1.0)[1], L_hold)
    assert rel_err(out.S_vol[hold], want) < 1e-5
    assert rel_err(out.S_vol[ramp], visco(S_tilde(l[ramp], 1.0)[1], L_ramp)) < 1e-5
    # pressure of the viscous volumetric stress: p = -tr(J^-1 F S_vol F^T)/3
    J = l[hold]
    sig_vol = np.einsum("nij,njk,nlk->nil", out.F[hold], want, out.F[hold]) / J[:, None, None]
    np.testing.assert_allclose(out.p[hold], -np.trace(sig_vol, axis1=1, axis2=2) / 3,
                               rtol=1e-5)
    p_hold = out.p[hold]
    assert np.all(p_hold < 0) and np.all(np.diff(p_hold) > 0)  # tensile, relaxing
    assert p_hold[0] < 3 * p_hold[-1]  # measured -302 -> -92.6 N/cm^2 over 59 s of hold


# ---------------------------------------------------------------- convergence of Eq. 13
def _sine(s):
    l1 = 1.0 + 0.05 * np.sin(2 * np.pi * s)
    return l1, 1.0 / l1


T_CHECK = np.linspace(0.0, 2.0, 21)


@pytest.fixture(scope="module")
def sine_reference():
    H = H_exact(_sine, T_CHECK)
    return H, visco(S_tilde(*_sine(T_CHECK))[0], H)


def test_recursion_second_order(muscle, sine_reference):
    """Eq. 13 assumes S~ linear over a step: second order in dt for a smooth history.
    Measured errors 5.39e-3, 1.34e-3, 3.35e-4, 8.38e-5; slope 2.002."""
    want = sine_reference[1]
    dts = np.array([1 / 10, 1 / 20, 1 / 40, 1 / 80])
    errs = []
    for dt in dts:
        t = dt * np.arange(LEN)  # runs past t = 2, only T_CHECK is compared
        out = drive(muscle, plane_strain_stretch(_sine(t)[0]), t)
        idx = np.round(T_CHECK / dt).astype(int)
        np.testing.assert_allclose(t[idx], T_CHECK, atol=1e-12)
        errs.append(rel_err((out.S - out.S_vol)[idx], want))
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 1.9 < slope < 2.1, (slope, errs)
    assert errs[-1] < 1.5e-4
    assert np.all(np.diff(errs) < 0)


def test_prony_rate_ode_reproduces_convolution(sine_reference):
    """dz/dt = -(z + S~)/tau, z = H - S~, z(0) = 0, by a tight DOP853: H = z + S~."""
    H_ref = sine_reference[0]
    comps = [(0, 0), (1, 1), (2, 2), (0, 1)]

    def s_vec(t):
        S = S_tilde(*_sine(t))[0]
        return np.array([S[i, j] for i, j in comps])

    def rhs(t, z):
        return np.asarray(prony_rate(z.reshape(len(TAU), -1), s_vec(t), TAU)).ravel()

    sol = solve_ivp(rhs, (0.0, 2.0), np.zeros(len(TAU) * len(comps)), method="DOP853",
                    t_eval=T_CHECK, rtol=1e-12, atol=1e-14)
    assert sol.success
    z = sol.y.T.reshape(len(T_CHECK), len(TAU), len(comps))
    H = z + np.array([s_vec(t) for t in T_CHECK])[:, None, :]
    want = np.stack([H_ref[:, :, i, j] for i, j in comps], axis=-1)
    np.testing.assert_allclose(H, want, rtol=1e-8, atol=1e-9 * np.abs(want).max())


def test_prony_factors_and_exactness_for_linear_stress():
    decay, gain = (np.asarray(v) for v in prony_factors(0.3, TAU))
    assert np.all((0 < decay) & (decay < 1) & (decay < gain) & (gain < 1))
    huge = np.asarray(prony_factors(1e6, TAU)[1])
    np.testing.assert_allclose(huge, TAU / 1e6, rtol=1e-12)  # slow steps: no memory left
    tiny = np.asarray(prony_factors(1e-12, TAU)[1])
    np.testing.assert_allclose(tiny, 1.0, rtol=1e-11)  # no cancellation for dt << tau
    # piecewise-linear S~ (slopes k) on uneven steps: the recursion is exact,
    # H(t) = k tau (1 - e^{-t/tau}) on the first piece, then the convolution continued
    t = np.array([0.0, 0.1, 0.35, 0.5, 1.3, 2.0, 2.05])
    k1, k2 = 2.0, -0.7  # slope changes at t = 0.5 (a grid point)
    S = np.where(t <= 0.5, k1 * t, k1 * 0.5 + k2 * (t - 0.5))
    H = np.zeros((5, 6))
    for n in range(1, len(t)):
        H = np.asarray(prony_update(H, np.full(6, S[n] - S[n - 1]), t[n] - t[n - 1], TAU))
        tn = t[n]
        if tn <= 0.5:
            want = k1 * TAU * (1 - np.exp(-tn / TAU))
        else:
            want = (k1 * TAU * (1 - np.exp(-0.5 / TAU)) * np.exp(-(tn - 0.5) / TAU)
                    + k2 * TAU * (1 - np.exp(-(tn - 0.5) / TAU)))
        np.testing.assert_allclose(H, np.repeat(want[:, None], 6, axis=1), rtol=1e-12)
