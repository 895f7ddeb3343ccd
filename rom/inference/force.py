r"""The force history from what can be measured: RoI strains or pressure, through the reduced
model.

The activation is a clamped B-spline of degree 3 with ``k`` coefficients :math:`\theta \in
[0, 1]^k` (non-negative and summing to one at every instant, the basis keeps
:math:`a(t) \in [0, 1]`); the first is 0, :math:`a(0) = 0`: a history starts from rest, as
the full model's do. It is fitted by regularised, weighted least squares,

.. math::
    \min_{\theta\in[0,1]^k}\ \tfrac12\sum_{i,c}\Big(\frac{m_c(t_i;\theta) - y_{ic}}
    {\sigma_c}\Big)^2 + \tfrac\lambda2\,\|D_2\theta\|^2,

:math:`m_c` the reduced model's output :math:`c` interpolated linearly to the measurement
times, :math:`\sigma_c` the noise of the column, :math:`D_2` the second differences (a
P-spline penalty: it fixes what the data leave undetermined, e.g. the coefficients before
the onset, and barely moves the rest). The optimiser is scipy's ``least_squares`` with
rectangular trust regions (``dogbox``: a few variables in a box; on four FE histories it
needed 5-7 Jacobians where the trust-region reflective method needed 6-13, for the same
minimum), with the Jacobian from JAX: forward mode through the reduced solve,
differentiated implicitly at each converged Newton step (:mod:`rom.reduced.differentiable`).

The 95 % band of the force combines three errors, each a 95 % half-width, in quadrature:

- the noise's: a Gauss-Newton (Laplace) approximation at the estimate, :math:`\mathrm{Cov}\,
  \theta = (J^TJ + \lambda D_2^TD_2)^{-1}` with :math:`J` the whitened Jacobian, mapped to
  the force by its Jacobian :math:`G`: :math:`1.96\sqrt{\mathrm{diag}(G\,\mathrm{Cov}\,
  G^T)}` (it ignores the bounds: a coefficient held at 0 has a one-sided posterior);
- the reduced model's: the fitted history's upper bound of the force error
  (:mod:`rom.estimate.trust`, a fraction of the peak force) times its peak force, at every instant
  (a model without an error model has none: its fits are untrusted);
- the activation basis's (:meth:`ForceInference.basis_error`): a two-level estimate, as the
  reduced model's own indicator. The basis with ``k`` coefficients lies inside the one with
  ``2k - 3`` (the knot spans halved); one Gauss-Newton step in the finer basis from the
  estimate is what the finer basis would still change, and its force change is the estimate
  of what the coarse one cannot represent.

Without a given noise level
(``auto``) the fit is weighted by :data:`~rom.inference.measurements.NOMINAL_NOISE` and each kind's
standard deviation is then estimated from its residuals (refitting once when strains and
pressure are mixed, so that their weights are right).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from functools import cached_property

import jax.numpy as jnp
import numpy as np
from scipy.interpolate import BSpline
from scipy.optimize import least_squares

from rom.estimate.indicator import vector
from rom.inference.measurements import NOMINAL_NOISE, Measurements, kind, sigmas
from rom.reduced.differentiable import OUTPUTS
from rom.reduced.model import ReducedModel, ReducedSolution, roi_weights

log = logging.getLogger(__name__)

Z95 = 1.959963984540054
"""The two-sided 95 % quantile of the standard normal."""


@dataclass(frozen=True)
class InferSettings:
    """``coefficients``: the activation's B-spline coefficients; ``smoothing``: the penalty
    weight :math:`\\lambda` (whitened units); ``max_evaluations``: of the reduced solve."""

    coefficients: int = 12
    smoothing: float = 1.0
    max_evaluations: int = 60

    def __post_init__(self):
        if not (isinstance(self.coefficients, int) and 4 <= self.coefficients <= 40):
            raise ValueError(f"coefficients must be an integer in [4, 40], got "
                             f"{self.coefficients!r}")
        if not (np.isfinite(self.smoothing) and self.smoothing >= 0):
            raise ValueError(f"smoothing must be a finite number >= 0, got {self.smoothing!r}")


def activation_basis(times: np.ndarray, k: int, degree: int = 3) -> np.ndarray:
    """(nt, k): the clamped B-spline basis of degree ``degree`` with uniform knots on
    ``times``' span, at ``times``."""
    t0, t1 = float(times[0]), float(times[-1])
    inner = np.linspace(t0, t1, k - degree + 1)
    knots = np.concatenate([[t0] * degree, inner, [t1] * degree])
    return BSpline.design_matrix(np.clip(times, t0, t1), knots, degree).toarray()


def interpolation_matrix(t_model: np.ndarray, t_data: np.ndarray) -> np.ndarray:
    """(n_data, nt): linear interpolation from the model's grid to the data's times."""
    eye = np.eye(t_model.size)
    return np.stack([np.interp(t_data, t_model, eye[j]) for j in range(t_model.size)], axis=1)


def _penalty_ratio(coarse: np.ndarray, fine: np.ndarray) -> float:
    """The factor that makes the finer basis's penalty of an activation equal the coarse
    one's (1 where the activation has no curvature)."""
    c, f = float(np.sum(coarse ** 2)), float(np.sum(fine ** 2))
    return c / f if f > 0 and c > 0 else 1.0


def second_differences(k: int) -> np.ndarray:
    """(k - 2, k): :math:`D_2`."""
    return np.diff(np.eye(k), n=2, axis=0)


@dataclass(frozen=True, eq=False)
class Inference:
    """An estimate: on the model's grid the activation, force and its band; the coefficients
    and their standard deviations; at the data's times the fitted values; the noise used
    (``sigma_source``: ``'given'`` or ``'estimated'``); the reduced solution of the fitted
    history (with its trust estimate) and the optimiser's record."""

    data: Measurements
    times: np.ndarray
    activation: np.ndarray
    force: np.ndarray
    force_lo: np.ndarray
    force_hi: np.ndarray
    theta: np.ndarray
    theta_sd: np.ndarray
    fitted: np.ndarray
    sigma: np.ndarray
    sigma_source: str
    solution: ReducedSolution
    optimiser: dict
    wall_s: float
    band_parts: dict | None = None  # the band's half-widths (nt,): noise, reduced model, basis

    @property
    def residuals(self) -> np.ndarray:
        """(n_data, c): fitted minus measured."""
        return self.fitted - self.data.values

    @property
    def chi2_per_dof(self) -> float:
        """The whitened residuals' mean square per degree of freedom (samples less free
        coefficients): about 1 when the fit explains the data down to the noise."""
        n = self.residuals.size
        return float(np.sum((self.residuals / self.sigma) ** 2) / max(n - self.theta.size, 1))

    @property
    def consistent(self) -> bool | None:
        """With a given noise level: whether the residuals are within it (the chi-squared per
        degree of freedom within 3 of its standard deviations of 1); False means that the
        activation basis or the model does not represent the data, and the band is too
        narrow. None when the noise was estimated (the residuals define it)."""
        if self.sigma_source != "given":
            return None
        dof = max(self.residuals.size - self.theta.size, 1)
        return bool(self.chi2_per_dof <= 1.0 + 3.0 * np.sqrt(2.0 / dof))

    @property
    def trusted(self) -> bool:
        """The fitted history's reduced answer is trusted (:mod:`rom.estimate.trust`)."""
        est = self.solution.estimate
        return self.solution.all_converged and est is not None and est.trusted


class ForceInference:
    """Fits activation histories to measurements of given columns through ``model``."""

    def __init__(self, model: ReducedModel, settings: InferSettings | None = None):
        self.model, self.settings = model, settings or InferSettings()
        # the first coefficient is a(0) = 0: every history starts from rest, as the full
        # model's do (the reduced model's start is the rest state's equilibrium)
        k = self.settings.coefficients
        self.B = activation_basis(model.times, k)[:, 1:]
        self.D = second_differences(k)[:, 1:]
        self._W, self._N = jnp.asarray(roi_weights(model)), jnp.asarray(model.N)
        self._solved: dict[bytes, ReducedSolution] = {}
        self._series: dict[bytes, np.ndarray] = {}  # the last Jacobian, by its coefficients

    def solve(self, theta: np.ndarray) -> ReducedSolution:
        """The robust reduced solve of coefficients ``theta`` (the last few kept)."""
        key = np.asarray(theta, dtype=float).tobytes()
        if key not in self._solved:
            if len(self._solved) > 8:
                self._solved.clear()
            a = np.clip(self.B @ theta, 0.0, 1.0)  # round-off of the partition of unity
            self._solved[key] = self.model.solve_exported(a)
        return self._solved[key]

    def _series_jacobian(self, B, theta, Q, columns) -> np.ndarray:
        """(nt, 1 + c, k): the model's
        :meth:`~rom.reduced.model.ReducedModel.series_jacobian`, its force and ``columns``, at
        basis ``B``, coefficients ``theta`` and converged coordinates ``Q``."""
        key = (np.asarray(B, dtype=float).tobytes(), np.asarray(theta, dtype=float).tobytes())
        if key not in self._series:  # the optimiser's last Jacobian is the estimate's
            self._series.clear()
            self._series[key] = self.model.series_jacobian(B, theta, Q, self._W, self._N)
        return self._series[key][:, [OUTPUTS.index(c) for c in ("force", *columns)], :]

    def jacobian(self, theta: np.ndarray, columns) -> np.ndarray:
        """(nt, 1 + c, k): the derivative of the force and of ``columns`` on the model's grid
        with respect to ``theta`` (implicit differentiation, :mod:`rom.reduced.differentiable`)."""
        sol = self.solve(theta)
        if not sol.all_converged:
            raise ValueError("the reduced model did not converge for this activation")
        return self._series_jacobian(self.B, theta, sol.q, columns)

    def fit(self, data: Measurements, noise: dict[str, float] | None = None,
            theta0: np.ndarray | None = None) -> Inference:
        """The estimate from ``data`` with noise levels ``noise`` (by kind or column; None:
        estimated from the residuals)."""
        t0 = time.perf_counter()
        data.within(float(self.model.times[-1] - self.model.times[0]))
        P = interpolation_matrix(self.model.times, data.times)
        sd = sigmas(data.columns, noise if noise else NOMINAL_NOISE)
        theta = np.full(self.B.shape[1], 0.3) if theta0 is None else theta0
        theta, record = self._least_squares(data, P, sd, theta)
        source = "given"
        if not noise:
            source, kinds = "estimated", {kind(c) for c in data.columns}
            sd = self._estimated_sd(data, P, theta)
            if len(kinds) > 1:  # the weights between kinds were nominal: refit with these
                theta, record = self._least_squares(data, P, sd, theta)
                sd = self._estimated_sd(data, P, theta)
        return self._estimate(data, P, sd, source, theta, record, time.perf_counter() - t0)

    def _model_values(self, theta, data: Measurements, P) -> np.ndarray | None:
        sol = self.solve(theta)
        if not sol.all_converged:
            return None
        h = sol.history
        return P @ np.column_stack([h[c] for c in data.columns])

    def _least_squares(self, data: Measurements, P, sd, theta0):
        lam = np.sqrt(self.settings.smoothing)
        big = [1.0]

        def fun(theta):
            m = self._model_values(theta, data, P)
            if m is None:  # a trial the reduced model cannot solve: reject it
                return np.full(data.values.size + self.D.shape[0], 1e3 * big[0])
            r = np.concatenate([((m - data.values) / sd).ravel(), lam * self.D @ theta])
            big[0] = max(big[0], float(np.max(np.abs(r))))
            return r

        def jac(theta):
            J = np.einsum("dn,nck->dck", P, self.jacobian(theta, data.columns)[:, 1:, :])
            return np.vstack([(J / sd[None, :, None]).reshape(-1, theta.size), lam * self.D])

        res = least_squares(fun, np.clip(theta0, 0, 1), jac=jac, bounds=(0.0, 1.0),
                            method="dogbox", x_scale=1.0, xtol=1e-6, ftol=1e-6, gtol=1e-8,
                            max_nfev=self.settings.max_evaluations)
        record = {"status": int(res.status), "message": str(res.message),
                  "evaluations": int(res.nfev), "jacobians": int(res.njev or 0),
                  "cost": float(res.cost), "active_bounds": int(np.sum(res.active_mask != 0))}
        log.debug(f"least squares: {record}")
        return res.x, record

    def model_error(self, sol: ReducedSolution) -> float:
        """The reduced model's force error at the fitted history (N): its error model's upper
        bound (the calibrated regression's, finite also where the history lies outside what
        it was trained on: such a fit is untrusted) times the peak force; 0 without an error
        model (its fits are untrusted)."""
        em, est = getattr(self.model.reductor, "error_model", None), sol.estimate
        if em is None or est is None or not est.indicators:
            return 0.0
        return em.predict(vector(est.indicators))[1]["force"] * float(np.max(np.abs(
            sol.history.force)))

    @cached_property
    def fine_basis(self):
        """``(kf, Bf)``: the finer activation basis of :meth:`basis_error` (``2k - 3``
        coefficients: the knot spans halved; its first, a(0) = 0, left out as in ``B``)."""
        kf = 2 * self.settings.coefficients - 3
        return kf, activation_basis(self.model.times, kf)[:, 1:]

    @cached_property
    def _fine_map(self):
        """``(B⁺B_f, U, UᵀB_f)`` of :meth:`fine_jacobian` (they depend on the bases alone)."""
        Bf = self.fine_basis[1]
        BpBf = np.linalg.pinv(self.B) @ Bf
        u, sv, _ = np.linalg.svd(Bf - self.B @ BpBf, full_matrices=False)
        U = u[:, sv > 1e-10 * np.linalg.norm(Bf, 2)]  # none where the grid cannot tell them
        return BpBf, U, U.T @ Bf

    def along(self, theta, directions, columns) -> np.ndarray:
        """(nt, 1 + c, m): the derivative of the force and ``columns`` at the activation of
        ``theta`` along activation ``directions`` (nt, m), by this basis's own program (the
        one :meth:`jacobian` compiles): ``k - 2`` directions at a time, the activation
        itself in the last slot at coefficient 1 (a zero-padded slot where fewer are left)."""
        nt, m = directions.shape
        per = self.B.shape[1] - 1
        a, q = self.B @ theta, self.solve(theta).q
        x = np.concatenate([np.zeros(per), [1.0]])
        out = []
        for i in range(0, m, per):
            d = directions[:, i:i + per]
            B = np.column_stack([d, np.zeros((nt, per - d.shape[1])), a])
            out.append(self._series_jacobian(B, x, q, columns)[:, :, :d.shape[1]])
        return np.concatenate(out, axis=2)

    def fine_jacobian(self, theta, columns, J=None) -> np.ndarray:
        r"""(nt, 1 + c, kf - 1): :meth:`jacobian` in the :attr:`fine_basis` at the activation
        of ``theta``, from ``J`` (this basis's Jacobian there; computed when not given) and
        the directions this basis lacks. On the grid the coarse basis's activations lie among
        the fine one's; with :math:`J_a` the derivative in the activation samples,
        :math:`J = J_a B`, and :math:`U` an orthonormal basis of the part of :math:`B_f`'s
        columns outside :math:`B`'s (:math:`(I - BB^+)B_f`), :math:`J_f = J_a B_f = J B^+B_f
        + (J_a U)\,U^TB_f`: only the columns of :math:`U` (:math:`k - 3` of them where the
        grid resolves both bases) are differentiated (:meth:`along`: forward mode costs about
        one pass per direction), and by the coarse basis's program, so that a fit compiles
        one."""
        J = self.jacobian(theta, columns) if J is None else J
        BpBf, U, UtBf = self._fine_map
        J_f = J @ BpBf
        if U.shape[1]:
            J_f = J_f + self.along(theta, U, columns) @ UtBf
        return J_f

    def basis_error(self, data: Measurements, P, sd, theta, J=None) -> np.ndarray:
        """(nt,): the force change that one Gauss-Newton step in the finer activation basis
        (:attr:`fine_basis`, containing this one) makes from the estimate ``theta``, with
        the penalty scaled so that it weighs the estimate's own activation alike. ``J``: the
        estimate's own Jacobian (:meth:`jacobian` of ``data.columns``), when at hand."""
        kf, Bf = self.fine_basis
        theta_f = np.linalg.lstsq(Bf, self.B @ theta, rcond=None)[0]  # exact
        sol = self.solve(theta)
        if not sol.all_converged:
            return np.full(self.model.times.size, np.inf)
        J = self.fine_jacobian(theta, data.columns, J)
        Jw = (np.einsum("dn,nck->dck", P, J[:, 1:, :]) / sd[None, :, None]).reshape(-1,
                                                                                   theta_f.size)
        h = sol.history
        r = ((P @ np.column_stack([h[c] for c in data.columns]) - data.values) / sd).ravel()
        Df = second_differences(kf)[:, 1:]
        lam = self.settings.smoothing * _penalty_ratio(self.D @ theta, Df @ theta_f)
        step = -np.linalg.lstsq(np.vstack([Jw, np.sqrt(lam) * Df]),
                                np.concatenate([r, np.sqrt(lam) * Df @ theta_f]),
                                rcond=None)[0]
        return np.abs(J[:, 0, :] @ step)

    def _estimated_sd(self, data: Measurements, P, theta) -> np.ndarray:
        """Per kind the residuals' standard deviation, with the fit's degrees of freedom
        shared out by sample count (a floor of 1e-6 of the kind's nominal level)."""
        r = self._model_values(theta, data, P) - data.values
        kinds = np.array([kind(c) for c in data.columns])
        n, k = r.size, self.B.shape[1]
        sd = np.empty(len(data.columns))
        for g in set(kinds):
            cols = kinds == g
            m = r[:, cols].size
            dof = max(m - k * m / n, 1.0)
            sd[cols] = max(np.sqrt(np.sum(r[:, cols] ** 2) / dof), 1e-6 * NOMINAL_NOISE[g])
        return sd

    def _estimate(self, data, P, sd, source, theta, record, wall) -> Inference:
        sol = self.solve(theta)
        J = self.jacobian(theta, data.columns)  # (nt, 1 + c, k)
        Jw = (np.einsum("dn,nck->dck", P, J[:, 1:, :]) / sd[None, :, None]).reshape(-1,
                                                                                   theta.size)
        H = Jw.T @ Jw + self.settings.smoothing * self.D.T @ self.D
        cov = np.linalg.pinv(H, hermitian=True)
        G = J[:, 0, :]
        noise = Z95 * np.sqrt(np.maximum(np.einsum("nk,kl,nl->n", G, cov, G), 0.0))
        h = sol.history
        rom = self.model_error(sol)
        basis = self.basis_error(data, P, sd, theta, J)
        half = np.sqrt(noise ** 2 + rom ** 2 + basis ** 2)
        fitted = P @ np.column_stack([h[c] for c in data.columns])
        return Inference(data, self.model.times, h.activation, h.force, h.force - half,
                         h.force + half, theta, np.sqrt(np.maximum(np.diag(cov), 0.0)), fitted,
                         sd, source, sol, record, wall,
                         {"noise": noise, "reduced model": np.broadcast_to(rom, noise.shape),
                          "activation basis": basis})
