"""Cook's membrane (finite strain, nearly incompressible neo-Hookean): the Q1/P0 element
converges to the reference tip displacement, displacement-only Q1 locks.

Reference (see :mod:`fullfe.verification.cook`): the OpenGeoSys LargeDeformation benchmark
(Wang & Nagel 2024, the de Souza Neto et al. 1996 / Elguedj et al. 2008 problem with
nu = 0.499): top-right corner u_y = 6.8914 mm with Q1 F-bar at 30 elements per side;
displacement-only Q1 2.2867 mm at 4 per side.
"""

import pytest

from fullfe.verification.cook import OGS_FBAR, OGS_Q1, REFERENCE_TIP, format_table, solve_cook


def rel(x, ref=REFERENCE_TIP):
    return abs(x - ref) / ref


@pytest.fixture(scope="module")
def coarse():
    return {(e, n): solve_cook(n, e, steps=5) for e in ("q1p0", "q1") for n in (4, 8)}


def test_cook_coarse_q1p0_approaches_reference(coarse):
    print("\n" + format_table(list(coarse.values())))
    u4, u8 = coarse["q1p0", 4].tip_uy, coarse["q1p0", 8].tip_uy
    assert u4 < u8 < REFERENCE_TIP * 1.01  # monotone approach from below (stiff side)
    assert rel(u8) < 0.5 * rel(u4)  # the error at least halves
    assert rel(u8) < 0.05
    # cross-code: OGS's Q1 F-bar (element-centre F) at the same structured 4x4 mesh
    assert rel(u4, OGS_FBAR[4]) < 0.01


def test_cook_coarse_q1_locks(coarse):
    for n in (4, 8):
        q1, q1p0 = coarse["q1", n].tip_uy, coarse["q1p0", n].tip_uy
        assert 0 < q1 < 0.45 * q1p0  # volumetric locking: less than half the F-bar value
        assert q1 < 0.45 * REFERENCE_TIP
    # cross-code: the same displacement-only Q1 in OGS, 4x4
    assert rel(coarse["q1", 4].tip_uy, OGS_Q1[4]) < 0.005


@pytest.mark.slow
def test_cook_refinement():
    ns = (2, 4, 8, 16, 32, 64)
    res = {(e, n): solve_cook(n, e, steps=5) for e in ("q1p0", "q1") for n in ns}
    print("\n" + format_table(list(res.values())))
    fbar = [res["q1p0", n].tip_uy for n in ns]
    q1 = [res["q1", n].tip_uy for n in ns]
    assert all(a < b for a, b in zip(fbar, fbar[1:], strict=False))
    assert all(a < b for a, b in zip(q1, q1[1:], strict=False))
    for n in (16, 32, 64):
        assert rel(res["q1p0", n].tip_uy) < 0.01
    assert rel(res["q1p0", 32].tip_uy) < 0.005
    # Q1 still locks at 32 per side, and is far from converged at 64
    assert q1[ns.index(32)] < 0.75 * REFERENCE_TIP
    assert q1[-1] < 0.9 * REFERENCE_TIP
    # cross-code, displacement-only Q1 between OGS's 15/20 and 25/30 meshes
    assert OGS_Q1[15] < res["q1", 16].tip_uy < OGS_Q1[20]
    assert OGS_Q1[30] < res["q1", 32].tip_uy < OGS_Q1[30] * 1.05
