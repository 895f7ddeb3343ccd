"""POD invariants: orthonormal in its product, full rank reproduces, best approximation."""

import numpy as np
import pytest

from fullfe.muscle.history import ROI_COLUMNS
from fullfe.muscle.model import build_model
from rom.reduction.pod import pod
from rom.reduction.products import energy_product, mass_product


def _snapshots(n=40, m=12, rank=7, seed=0):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, rank)) @ rng.standard_normal((rank, m))


def _spd(n, seed=1):
    A = np.random.default_rng(seed).standard_normal((n, n))
    return A @ A.T + n * np.eye(n)


@pytest.mark.parametrize("product", [None, "spd"])
def test_basis_is_orthonormal_in_its_product(product):
    U = _snapshots()
    M = None if product is None else _spd(U.shape[0])
    basis, _ = pod(U, product=M)
    G = basis.T @ (basis if M is None else M @ basis)
    assert basis.shape[1] == 7
    np.testing.assert_allclose(G, np.eye(7), atol=1e-12)


@pytest.mark.parametrize("product", [None, "spd"])
def test_full_rank_basis_reproduces_the_snapshots(product):
    U = _snapshots()
    M = None if product is None else _spd(U.shape[0])
    basis, _ = pod(U, product=M, rtol=1e-12)
    P = basis @ (basis.T @ (U if M is None else M @ U))
    np.testing.assert_allclose(P, U, atol=1e-10 * np.abs(U).max())


def test_truncation_error_is_the_discarded_singular_values():
    """Eckart-Young: the squared projection error is the sum of the discarded sigma^2."""
    U = np.random.default_rng(3).standard_normal((30, 10))
    basis, s = pod(U, modes=4)
    err = np.linalg.norm(U - basis @ (basis.T @ U)) ** 2
    assert basis.shape == (30, 4)
    np.testing.assert_allclose(err, np.sum(s[4:] ** 2), rtol=1e-10)


def test_rtol_drops_small_modes():
    U = _snapshots() + 1e-9 * np.random.default_rng(5).standard_normal((40, 12))
    assert pod(U, rtol=1e-6)[0].shape[1] == 7
    assert pod(U, rtol=1e-14)[0].shape[1] == 12


@pytest.mark.parametrize("bad", [np.zeros((5, 3)), np.full((4, 2), np.nan), np.ones(4)])
def test_bad_snapshots_are_refused(bad):
    with pytest.raises(ValueError):
        pod(bad)


def test_model_products_are_spd_on_free_dofs(coarse_cfg):
    problem = build_model(coarse_cfg).problem
    n_free = int((~problem.constrained()).sum())
    U = _snapshots(n=n_free, m=6, rank=6)
    for M in (mass_product(problem), energy_product(problem)):
        assert M.shape == (n_free, n_free)
        basis, _ = pod(U, product=M)
        np.testing.assert_allclose(basis.T @ (M @ basis), np.eye(6), atol=1e-10)


def test_normalized_snapshots_weigh_small_and_large_contractions_alike():
    """With normalised columns, scaling one history (a contraction ten times larger) changes
    nothing in the POD: the basis and the singular values stay (why the default normalises),
    while without normalisation the large history dominates the first mode."""
    from fullfe.muscle.history import History
    from rom.reduction.snapshots import Snapshots, snapshot_matrix

    rng = np.random.default_rng(4)
    t = np.arange(5.0)
    h = History(t, np.zeros(5), np.zeros(5), {c: np.zeros(5) for c in ROI_COLUMNS})
    u = [rng.standard_normal((5, 6, 2)) for _ in range(2)]
    for x in u:
        x[0] = 0.0  # the initial state: zero, dropped
    free = np.ones(12, dtype=bool)
    free[:2] = False

    def basis(scale, normalize):
        snaps = [Snapshots("a", u[0], h), Snapshots("b", scale * u[1], h)]
        U = snapshot_matrix(snaps, free, normalize=normalize)
        return U, pod(U, modes=3)

    U, (b1, s1) = basis(1.0, True)
    assert U.shape == (10, 8)
    np.testing.assert_allclose(np.linalg.norm(U, axis=0), 1.0)
    _, (b10, s10) = basis(10.0, True)
    np.testing.assert_allclose(s10, s1, rtol=1e-12)
    np.testing.assert_allclose(np.abs(b10.T @ b1), np.eye(3), atol=1e-10)
    _, (raw, _) = basis(10.0, False)
    big = snapshot_matrix([Snapshots("b", u[1], h)], free)
    assert np.linalg.norm(big.T @ raw[:, 0]) > 0.9 * np.linalg.norm(big, 2)
