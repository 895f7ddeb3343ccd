r"""Proper orthogonal decomposition of a snapshot matrix in an explicit inner product.

The snapshots ``U`` (n_dofs, n_snapshots) live on the free dofs only, so every linear
combination of the modes satisfies the (homogeneous) supports exactly. With a symmetric
positive definite product :math:`M = LL^T` the POD modes are the left singular vectors of
:math:`L^T U` mapped back by :math:`L^{-T}`:

.. math::
    L^T U = W\Sigma V^T, \qquad \Phi = L^{-T} W_{:, :r}, \qquad \Phi^T M \Phi = I_r,

so :math:`\Phi` is the best rank-``r`` approximation space of the snapshots in the
:math:`M`-norm (Eckart-Young), computed by an SVD of the data (not by the method of
snapshots, whose Gram matrix squares the condition number: the small modes that carry the
pressure would be lost to round-off).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp


def _cholesky(product) -> np.ndarray:
    """Lower Cholesky factor of a (dense or sparse) SPD product matrix."""
    M = product.toarray() if sp.issparse(product) else np.asarray(product, dtype=float)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ValueError(f"product must be a square matrix, got shape {M.shape}")
    try:
        return sla.cholesky(M, lower=True)
    except np.linalg.LinAlgError as err:
        raise ValueError("product must be symmetric positive definite (Cholesky failed)") from err


def pod(U: np.ndarray, product=None, rtol: float = 1e-10, modes: int | None = None):
    r"""POD basis and singular values of the snapshot matrix ``U`` (n_dofs, n_snapshots).

    Parameters
    ----------
    U
        Snapshots as columns, on the free dofs.
    product
        SPD inner-product matrix (n_dofs, n_dofs), dense or sparse; ``None``: Euclidean.
    rtol
        Keep the modes with :math:`\sigma_i > \mathrm{rtol}\,\sigma_0`.
    modes
        At most this many modes (after ``rtol``).

    Returns
    -------
    basis, singular_values
        ``basis`` (n_dofs, r), orthonormal in ``product``; all singular values (descending).
    """
    U = np.asarray(U, dtype=float)
    if U.ndim != 2 or U.shape[1] == 0:
        raise ValueError(f"U must be (n_dofs, n_snapshots) with n_snapshots > 0, got {U.shape}")
    if not np.all(np.isfinite(U)):
        raise ValueError("U has non-finite entries")
    if modes is not None and modes < 1:
        raise ValueError(f"modes must be >= 1 or None, got {modes}")
    L = None if product is None else _cholesky(product)
    if L is not None and L.shape[0] != U.shape[0]:
        raise ValueError(f"product is {L.shape[0]}x{L.shape[0]} but U has {U.shape[0]} rows")
    W, s, _ = np.linalg.svd(U if L is None else L.T @ U, full_matrices=False)
    r = int(np.sum(s > rtol * s[0])) if s[0] > 0 else 0
    if modes is not None:
        r = min(r, int(modes))
    if r == 0:
        raise ValueError("the snapshots are all zero: no POD mode")
    basis = W[:, :r] if L is None else sla.solve_triangular(L.T, W[:, :r], lower=False)
    return basis, s
