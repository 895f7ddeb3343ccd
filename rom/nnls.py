r"""Sparse non-negative least squares, greedy: the weights of a hyper-reduction.

:math:`x \ge 0` with few non-zeros and :math:`\|Gx - t\| \le \mathrm{rtol}\,\|t\|`:
Lawson-Hanson's active-set NNLS that adds one column at a time and stops at the tolerance
(Chapman et al. 2017). The caller hands the normal equations, the Gram :math:`G^TG`,
:math:`G^Tt` and :math:`t^Tt`, which it may accumulate over blocks of rows without ever
holding the tall :math:`G`.

The normal equations square the conditioning: solved on them, the active set cycles (a
column is added and dropped again) long before the tolerance. So the Gram is first
factorised, :math:`G^TG = V\Lambda V^T`, and the fit is made on the short, well-conditioned
:math:`M = \Lambda^{1/2}V^T` (its rows are the empirical cubature's orthogonal basis of the
integrand snapshots, Hernández et al. 2017), with least squares by QR at each step:
:math:`\|Mx - b\|^2 + (t^Tt - b^Tb) = \|Gx - t\|^2` for :math:`b = \Lambda^{-1/2}V^TG^Tt`.
"""

from __future__ import annotations

import numpy as np

EIG_FLOOR = 1e-15
"""Eigenvalues of the Gram below this fraction of the largest are dropped: below the round-off
of the float32 training data, they carry no information."""


def greedy_nnls(gram: np.ndarray, c: np.ndarray, bb: float, rtol: float,
                max_nonzero: int | None = None) -> tuple[np.ndarray, float]:
    """Greedy NNLS on ``gram`` = GᵀG, ``c`` = Gᵀt, ``bb`` = tᵀt. Returns ``(x,
    relative_residual)``, the residual :math:`\\|Gx - t\\|/\\|t\\|`."""
    M, b, outside = _factor(gram, c, bb)
    n = gram.shape[0]
    max_nonzero = n if max_nonzero is None else int(max_nonzero)
    x, active = np.zeros(n), np.zeros(n, dtype=bool)
    stalled = np.zeros(n, dtype=bool)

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
        x = _inner(M, b, x, active)
        stalled[j] = not active[j]  # refused at once: do not try it again before another
        if active[j]:
            stalled[:] = False
    return x, float(np.sqrt(res2(x)[0] / bb))


def _factor(gram, c, bb):
    """``(M, b, outside)``: :math:`M^TM` = ``gram``, :math:`M^Tb` = ``c`` on the kept
    eigenvectors, and ``outside`` = :math:`t^Tt - b^Tb`, the part of the target no
    combination of columns reaches."""
    lam, V = np.linalg.eigh(gram)
    keep = lam > EIG_FLOOR * max(lam.max(), 0.0)
    lam, V = lam[keep], V[:, keep]
    s = np.sqrt(lam)
    M = (V * s).T
    b = (V.T @ c) / s
    return M, b, max(bb - float(b @ b), 0.0)


def _inner(M, b, x, active):
    """Least squares on the active columns (QR), stepping back (and dropping columns) until
    the solution is positive (the inner loop of Lawson-Hanson); updates ``active`` in place."""
    while True:
        idx = np.flatnonzero(active)
        z = np.zeros_like(x)
        z[idx] = np.linalg.lstsq(M[:, idx], b, rcond=None)[0]
        if np.all(z[idx] > 0):
            return z
        neg = idx[z[idx] <= 0]
        alpha = np.min(x[neg] / (x[neg] - z[neg]))
        x = x + alpha * (z - x)
        active &= x > 1e-14 * max(1.0, x.max())
        x[~active] = 0.0
        if not active.any():
            return x
