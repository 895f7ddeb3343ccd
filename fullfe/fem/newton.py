"""Newton-Raphson with the consistent tangent, an absolute floor and a relative test.

Convergence of iteration k: ``|r_k| <= atol + rtol * scale`` where ``scale`` is the size of the
internal forces (the norm of the full internal force vector, reactions included, or of the
external load). With K = 1e5 N/cm^2 the residual cannot fall below round-off (about 1e-10 N),
so a relative test alone can never be met near zero load; the absolute floor handles that.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fullfe.fem.assembly import InvertedElementError

DIVERGENCE = 1e4  # give up (and cut back) when |r| exceeds this multiple of its smallest value


@dataclass(frozen=True)
class NewtonOptions:
    atol: float = 1e-9  # N
    rtol: float = 1e-9
    max_iter: int = 25
    line_search: bool = False  # backtrack when a full step inverts or the residual grows 10x
    max_cutbacks: int = 8

    def __post_init__(self):
        for name in ("atol", "rtol"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"NewtonOptions.{name} must be finite and >= 0, got {v!r}")
        if self.atol == 0 and self.rtol == 0:
            raise ValueError("NewtonOptions: atol and rtol cannot both be 0")
        if self.max_iter < 1 or self.max_cutbacks < 0:
            raise ValueError(f"need max_iter >= 1 and max_cutbacks >= 0, got {self.max_iter}, "
                             f"{self.max_cutbacks}")


@dataclass
class NewtonResult:
    u: np.ndarray
    iterations: int
    residuals: list[float] = field(default_factory=list)
    converged: bool = True
    reason: str = ""
    f_int: np.ndarray | None = None  # internal force (ndof,) at u: reactions on constrained dofs


def newton(evaluate, u0: np.ndarray, u1: np.ndarray, free: np.ndarray, f_ext: np.ndarray,
           opts: NewtonOptions, solve=None, residual=None,
           quadratic: float | None = None) -> NewtonResult:
    """Solve ``f_int(u) = f_ext`` on the free dofs, with the constrained dofs moving from their
    values in ``u0`` (the last converged state) to those in ``u1``.

    ``evaluate(u) -> (f_int (ndof,), K_ff, K_fd)``; it may raise :class:`InvertedElementError`.
    The first iteration is the consistent predictor, linearised at ``u0``: it moves the
    constrained dofs and the free ones together (``K_ff du_f = -r_f - K_fd du_d``).
    Returns a :class:`NewtonResult` (``converged=False`` with a reason rather than raising).
    ``solve(K, b)`` is the linear solver, :func:`solve_tangent` by default. With
    ``residual(u) -> f_int`` (no tangent), an iterate that quadratic convergence predicts to
    be the last is first checked with the residual alone, saving its tangent. ``quadratic``,
    the constant :math:`r_1/r_0^2` of a similar solve (the last time step), makes that
    prediction for the first correction too, where this solve has one residual only.
    """
    solve = solve or solve_tangent
    u = u0.copy()
    hist: list[float] = []
    du_d = (u1 - u0)[~free]
    try:
        f, K, K_fd = evaluate(u)
    except InvertedElementError as err:
        return NewtonResult(u, 0, hist, False, f"initial state: {err}")
    if np.any(du_d):
        r = f[free] - f_ext[free] + K_fd @ du_d
        du = solve(K, -r)
        u[~free] = u1[~free]
        u[free] += du
        try:
            f, K, K_fd = evaluate(u)
        except InvertedElementError as err:
            return NewtonResult(u, 1, hist, False, f"predictor: {err}")
    for it in range(opts.max_iter + 1):
        r = f[free] - f_ext[free]
        rn = float(np.linalg.norm(r))
        hist.append(rn)
        scale = max(float(np.linalg.norm(f)), float(np.linalg.norm(f_ext)))
        if not (np.isfinite(rn) and np.isfinite(scale)):
            return NewtonResult(u, it, hist, False, f"non-finite residual at iteration {it}")
        if rn <= opts.atol + opts.rtol * scale:
            return NewtonResult(u, it, hist, f_int=f)
        if it >= 2 and rn > DIVERGENCE * min(hist):
            return NewtonResult(u, it, hist, False, f"diverging (|r| = {rn:.3e} N at iteration "
                                f"{it}, {rn / min(hist):.1e} x its smallest value)")
        if it == opts.max_iter:
            break
        du = solve(K, -r)
        if not np.all(np.isfinite(du)):
            return NewtonResult(u, it, hist, False, "singular tangent")
        if residual is not None and _likely_last(hist, opts.atol + opts.rtol * scale, quadratic):
            done = _check_only(residual, u, du, free, f_ext, opts)
            if done is not None:
                return NewtonResult(done[0], it + 1, hist + [done[2]], f_int=done[1])
        u, f, K, err = _step(evaluate, u, du, free, f_ext, rn, opts.line_search)
        K_fd = None
        if err:
            return NewtonResult(u, it + 1, hist, False, err)
    return NewtonResult(u, opts.max_iter, hist, False, f"no convergence in {opts.max_iter} "
                        f"iterations (|r| = {hist[-1]:.3e} N)")


class TangentSolver:
    r"""Sparse LU of the free-dof tangent, exploiting its symmetry and its fixed pattern.

    The tangent is symmetric (the formulation is variational) and its pattern is that of the
    mesh, so a fill-reducing ordering of :math:`K + K^T` (SuperLU's ``MMD_AT_PLUS_A``) is
    computed at the first factorisation of a pattern and reused; the factorisation runs in
    SuperLU's symmetric mode, pivoting on the diagonal. Near an instability the tangent may be
    indefinite, and LU without row pivoting may then fail or lose accuracy: whenever the
    factorisation fails, the solution is not finite or its backward error exceeds
    :data:`BACKWARD_ERROR`, the solve falls back to :func:`scipy.sparse.linalg.spsolve`
    (partial pivoting). On the 4,000-dof benchmark tangent this is 2-3x faster than spsolve.
    """

    BACKWARD_ERROR = 1e-10

    def __init__(self):
        self._indptr = self._indices = self._perm = None

    def _ordering(self, K):
        """The symmetric permutation, cached for the pattern of ``K``, with the map of ``K``'s
        entries into the permuted CSC matrix (``K.data[_take]``)."""
        same = (self._perm is not None and K.shape == (self._indptr.size - 1,) * 2
                and np.array_equal(K.indptr, self._indptr)
                and np.array_equal(K.indices, self._indices))
        if same:
            return
        lu = spla.splu(K.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options=dict(SymmetricMode=True))
        self._indptr, self._indices = K.indptr.copy(), K.indices.copy()
        self._perm = np.argsort(lu.perm_c)
        where = sp.csr_matrix((np.arange(1, K.nnz + 1, dtype=float), K.indices, K.indptr),
                              shape=K.shape)
        P = where[self._perm][:, self._perm].tocsc()
        self._take = P.data.astype(np.int64) - 1
        self._csc = (P.indices, P.indptr)

    def __call__(self, K, b: np.ndarray) -> np.ndarray:
        """Solve ``K x = b`` for a square CSR ``K`` (with sorted indices)."""
        try:
            self._ordering(K)
            # every solve, the first of a pattern included, factorises the explicitly permuted
            # matrix: the first LU (SuperLU's own ordering) rounds differently, and a result
            # must not depend on which profile a process happened to solve first
            Kp = sp.csc_matrix((K.data[self._take], *self._csc), shape=K.shape)
            lu = spla.splu(Kp, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
            x = np.empty_like(b)
            x[self._perm] = lu.solve(b[self._perm])
        except RuntimeError:  # exactly singular pivot
            return spla.spsolve(K, b)
        if self._accurate(K, x, b):
            return x
        return spla.spsolve(K, b)

    def _accurate(self, K, x, b) -> bool:
        r"""Finite, with :math:`\|b - Kx\|_\infty \le \epsilon\,(\|K\|_\infty\|x\|_\infty
        + \|b\|_\infty)`."""
        if not np.all(np.isfinite(x)):
            return False
        K_norm = float(np.max(abs(K).sum(axis=1))) if K.nnz else 0.0
        scale = K_norm * np.max(np.abs(x), initial=0.0) + np.max(np.abs(b), initial=0.0)
        return np.max(np.abs(b - K @ x), initial=0.0) <= self.BACKWARD_ERROR * scale


solve_tangent = TangentSolver()
"""The default linear solver of :func:`newton`: ``solve_tangent(K, b) -> x``."""


def _likely_last(hist: list[float], tol: float, quadratic: float | None = None) -> bool:
    """Quadratic convergence, r_{k+1} ~ C r_k^2 with C = r_k / r_{k-1}^2, predicts the next
    residual < tol/10; at the first correction, with the ``quadratic`` C of a similar solve,
    < tol (on NL10_A1.0 the looser test saved 51 of 239 tangents for 52 more residuals, each
    less than half a tangent's cost)."""
    if len(hist) == 1:
        return quadratic is not None and quadratic * hist[0] ** 2 < tol
    return hist[-2] > 0 and hist[-1] ** 3 / hist[-2] ** 2 < 0.1 * tol


def _check_only(residual, u, du, free, f_ext, opts):
    """``(u + du, f_int, |r|)`` if the full step converges (residual only), else None."""
    trial = u.copy()
    trial[free] += du
    try:
        f = residual(trial)
    except InvertedElementError:
        return None
    rn = float(np.linalg.norm(f[free] - f_ext[free]))
    scale = max(float(np.linalg.norm(f)), float(np.linalg.norm(f_ext)))
    return (trial, f, rn) if rn <= opts.atol + opts.rtol * scale else None


def _step(evaluate, u, du, free, f_ext, rn, line_search):
    """Full Newton step; with ``line_search``, halve it (up to 6 times) while the trial state
    inverts an element or multiplies the residual by more than 10."""
    alpha, last = 1.0, ""
    for _ in range(7 if line_search else 1):
        trial = u.copy()
        trial[free] += alpha * du
        try:
            f, K, _ = evaluate(trial)
        except InvertedElementError as err:
            last = str(err)
            alpha *= 0.5
            continue
        if not line_search or np.linalg.norm(f[free] - f_ext[free]) < 10 * rn or alpha < 0.02:
            return trial, f, K, ""
        alpha *= 0.5
        last = "residual grew in every line-search trial"
    return u, None, None, last or "line search failed"
