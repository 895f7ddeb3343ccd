r"""Sparse non-negative least squares, greedy: the weights of a hyper-reduction.

:math:`x \ge 0` with few non-zeros and :math:`\|Gx - t\| \le \mathrm{rtol}\,\|t\|`:
Lawson-Hanson's active-set NNLS that adds one column at a time and stops at the tolerance
(Chapman et al. 2017). The caller hands the normal equations, the Gram :math:`G^TG`,
:math:`G^Tt` and :math:`t^Tt`, which it may accumulate over blocks of rows without ever
holding the tall :math:`G`.

The normal equations square the conditioning: solved on them, the active set cycles (a
column is added and dropped again) long before the tolerance. So the Gram is first
factorised, :math:`G^TG = M^TM` with :math:`M` short (as many rows as the Gram's numerical
rank), by Cholesky with complete pivoting (LAPACK ``pstrf``), and the fit is made on the
well-conditioned :math:`M` with least squares by a QR updated column by column:
:math:`\|Mx - b\|^2 + (t^Tt - b^Tb) = \|Gx - t\|^2` for :math:`M^Tb = G^Tt`. Any
:math:`M` with :math:`M^TM = G^TG` gives the same active-set iterates (the QR's :math:`R`
of a set of columns is fixed by their Gram); an eigendecomposition would give the empirical
cubature's orthogonal basis of the integrand snapshots (Hernández et al. 2017) at ten times
the cost (a fold's 3,072-point Gram: 2.8 s against 0.2 s).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import qr_delete, solve_triangular
from scipy.linalg.lapack import dpstrf

RANK_FLOOR = 1e-15
"""The pivoted Cholesky stops where the largest remaining pivot of the Gram is below this
fraction of its largest diagonal: below the round-off of the float32 training data, what
is left carries no information."""


def greedy_nnls(gram: np.ndarray, c: np.ndarray, bb: float, rtol: float,
                max_nonzero: int | None = None) -> tuple[np.ndarray, float]:
    """Greedy NNLS on ``gram`` = GᵀG (only its upper triangle is read), ``c`` = Gᵀt, ``bb`` =
    tᵀt. Returns ``(x, relative_residual)``, the residual :math:`\\|Gx - t\\|/\\|t\\|`."""
    M, b, outside = _factor(gram, c, bb)
    n = gram.shape[0]
    max_nonzero = n if max_nonzero is None else int(max_nonzero)
    x, active = np.zeros(n), np.zeros(n, dtype=bool)
    stalled = np.zeros(n, dtype=bool)
    qr = _ActiveQR(M, b)

    def res2(x):
        r = b - M @ x
        return float(r @ r) + outside, r

    for _ in range(3 * n):  # each pass adds a column; drops are rare
        r2, r = res2(x)
        if r2 <= rtol**2 * bb or active.sum() >= max_nonzero:
            break
        grad = M.T @ r
        grad[active | stalled] = -np.inf
        j = int(np.argmax(grad))
        if grad[j] <= 0:
            break
        active[j] = True
        x = _inner(x, active, qr)
        stalled[j] = not active[j]  # refused at once: do not try it again before another
        if active[j]:
            stalled[:] = False
    return x, float(np.sqrt(res2(x)[0] / bb))


def _factor(gram, c, bb):
    """``(M, b, outside)``: :math:`M^TM` = ``gram`` (its upper triangle; to the rank floor),
    :math:`M^Tb` = ``c``, and ``outside`` = :math:`t^Tt - b^Tb`, the part of the target no
    combination of columns reaches."""
    n = gram.shape[0]
    if n == 0:
        return np.zeros((0, 0)), np.zeros(0), float(bb)
    scale = float(np.max(np.diagonal(gram), initial=0.0))
    if scale <= 0.0:
        return np.zeros((0, n)), np.zeros(0), float(bb)
    U, piv, rank, info = dpstrf(gram, tol=RANK_FLOOR * scale, lower=0)
    if info < 0:
        raise ValueError(f"pivoted Cholesky of the cubature Gram failed (LAPACK info {info})")
    piv = piv[:n] - 1
    R = np.triu(U[:rank])  # (rank, n): G[piv][:, piv] = R^T R to the floor
    M = np.empty_like(R)
    M[:, piv] = R
    b = solve_triangular(R[:, :rank], c[piv[:rank]], trans="T", lower=False)
    return M, b, max(float(bb) - float(b @ b), 0.0)


def _inner(x, active, qr: _ActiveQR):
    """Least squares on the active columns, stepping back (and dropping columns) until
    the solution is positive (the inner loop of Lawson-Hanson); updates ``active`` in place."""
    while True:
        idx = np.flatnonzero(active)
        z = np.zeros_like(x)
        z[idx] = qr.solve(idx)
        if np.all(z[idx] > 0):
            return z
        neg = idx[z[idx] <= 0]
        alpha = np.min(x[neg] / (x[neg] - z[neg]))
        x = x + alpha * (z - x)
        active &= x > 1e-14 * max(1.0, x.max())
        x[~active] = 0.0
        if not active.any():
            return x


class _ActiveQR:
    """The thin QR of the active columns of ``M``, updated as the greedy adds one column
    (classical Gram-Schmidt, reorthogonalised once: O(m k) per column instead of a new
    factorisation, O(m k^2)), and downdated by Givens rotations when columns are dropped;
    least squares by SVD where the active columns are (numerically) dependent, or more than
    ``M`` has rows (the Gram's rank: then the QR's R is not square)."""

    DEPENDENT = 1e-10

    def __init__(self, M, b):
        self.M, self.b = M, b
        self._set(np.zeros(0, dtype=int))

    def _set(self, idx):
        self.idx = idx
        if idx.size:
            self.Q, self.R = np.linalg.qr(self.M[:, idx])
        else:
            self.Q, self.R = np.zeros((self.M.shape[0], 0)), np.zeros((0, 0))
        self.qb = self.Q.T @ self.b

    def _append(self, j):
        v = self.M[:, j].copy()
        h = self.Q.T @ v
        v -= self.Q @ h
        h2 = self.Q.T @ v  # the second pass: orthogonal to round-off
        v -= self.Q @ h2
        h += h2
        rho = np.linalg.norm(v)
        k = self.idx.size
        R = np.zeros((k + 1, k + 1))
        R[:k, :k], R[:k, k], R[k, k] = self.R, h, rho
        q = v / rho if rho > 0 else v
        self.Q, self.R = np.column_stack([self.Q, q]), R
        self.qb = np.append(self.qb, q @ self.b)
        self.idx = np.append(self.idx, j)

    def _drop(self, k):
        if k == self.idx.size - 1:  # the last column: the QR of the others is a part of it
            self.Q, self.R, self.qb = self.Q[:, :k], self.R[:k, :k], self.qb[:k]
        else:  # Givens rotations from column k on
            self.Q, self.R = qr_delete(self.Q, self.R, k, 1, which="col")
            self.qb = self.Q.T @ self.b
        self.idx = np.delete(self.idx, k)

    def _square(self) -> bool:
        """Whether R is square: not where the active columns outnumber M's rows (a wide
        QR), nor after a drop from one."""
        return self.R.shape[0] == self.R.shape[1]

    def solve(self, idx) -> np.ndarray:
        """The least-squares coefficients of ``b`` on the columns ``idx`` (in that order)."""
        want, have = set(idx), set(self.idx.tolist())
        new = [j for j in idx if j not in have]
        if len(new) > 1 or not self._square():  # a QR to update only while R is square
            self._set(np.asarray(idx))
        else:
            for k in reversed([k for k, j in enumerate(self.idx) if j not in want]):
                self._drop(k)
            if new:
                self._append(new[0])
        d = np.abs(np.diag(self.R))
        if not self._square() or (d.size and d.min() <= self.DEPENDENT * d.max()):
            return np.linalg.lstsq(self.M[:, idx], self.b, rcond=None)[0]
        z = solve_triangular(self.R, self.qb)
        pos = {j: i for i, j in enumerate(self.idx.tolist())}
        return z[[pos[j] for j in idx]]
