r"""The initial guess of a reduced step: extrapolation of the reduced coordinates from the
points before it.

Every candidate interpolates the last :math:`k + 1` accepted points exactly, in a basis of
:math:`k` functions of the increments from the latest point, :math:`\delta t` and
:math:`\delta a` (the activation's), and evaluates that interpolant at the new step:

- ``t1`` … ``t4``: polynomials in time of degree 1 to 4 (``t2`` is the full model's
  second-order extrapolation);
- ``act2``: :math:`\delta q = A\,\delta a + B\,\delta t`, which follows the activation when it
  turns or holds;
- ``a3``: that, with :math:`\delta a^2`; ``a4``: with :math:`\delta a^2` and :math:`\delta t^2`;
- ``t0``: the latest point itself (degree 0).

A candidate is a set of weights :math:`w` (one per past point) with the guess
:math:`x_0 + \sum_j w_j (x_j - x_0)`, so that the grip's :math:`\Delta L` is extrapolated with
the same weights as :math:`q` (what the guess of :math:`q` assumes of it). It is valid where
there are enough points and its interpolation is well posed: finite weights, :math:`\sum|w_j|
\le` :data:`LIMIT` (an ill-conditioned fit amplifies the points' own errors; the activation's
fits are singular where :math:`a` is linear in :math:`t` or constant).

Which candidate, by ``NewtonControl.predictor``:

- ``'activation'``: ``act2`` where valid, else ``t2``, else ``t1``;
- ``'time'``: ``t2``, else ``t1``;
- ``'adaptive'``: the valid candidate that predicted the last step best (each valid
  candidate's error at the accepted solution of the step before is kept, :attr:`Past.record`);
  while none has a record, as ``'activation'``. Except at an edge of the activation: where
  that candidate, or the linear extrapolation in time, extrapolates the activation itself
  (the same weights on the past activations) off the new one by more than :data:`KINK` of
  the step's activation increment, the step starts from the polynomial in time that
  extrapolates the activation best, the higher degree on a tie (the full model's rule,
  :meth:`fullfe.fem.quasistatic.QuasiStatic._guess_rate`), the latest point among them. At
  the end of a release (the activation falling to zero, then held there) the record's
  candidate follows the release's motion past its end, and Newton from it diverged (counted
  in ``rom/ROM.md``, Speed).

With no valid candidate (the start, the step after it) the guess is the latest point.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

CANDIDATES = ("t1", "t2", "act2", "t3", "a3", "t4", "a4", "t0")
"""The extrapolations (module docstring), in the order of :func:`features`."""

POINTS = np.array([2, 3, 3, 4, 4, 5, 5, 1])
"""The accepted points each candidate interpolates, the latest included."""

DEPTH = 4
"""Points kept before the latest one: as many as the highest-order candidate needs."""

KINK = 0.5
"""An edge of the activation: a candidate's extrapolation of the activation misses the new one
by more than this fraction of the step's activation increment (module docstring)."""

TIMES = tuple(sorted((i for i, c in enumerate(CANDIDATES) if c.startswith("t")),
                     key=lambda i: -int(CANDIDATES[i][1:])))
"""The polynomials in time, highest degree first (the order of the edge's tie-break)."""

LIMIT = 1e3
"""The largest :math:`\\sum_j|w_j|` of a valid candidate."""

PREDICTORS = ("activation", "time", "adaptive")

_PREFERENCE = {"activation": ("act2", "t2", "t1"), "time": ("t2", "t1")}


class Past(NamedTuple):
    """The accepted points before the latest one, most recent first, and each candidate's
    error at the last accepted step (inf: it was not valid there)."""

    q: jax.Array  # (DEPTH, r)
    a: jax.Array  # (DEPTH,)
    t: jax.Array  # (DEPTH,)
    L: jax.Array  # (DEPTH,) the grip's ΔL (zeros in an isometric solve)
    n: jax.Array  # () int: accepted points so far, the latest included (0: at rest)
    record: jax.Array  # (len(CANDIDATES),)

    @staticmethod
    def empty(r: int, dtype) -> Past:
        z = jnp.zeros(DEPTH, dtype)
        return Past(jnp.zeros((DEPTH, r), dtype), z, z, z, jnp.array(0),
                    jnp.full(len(CANDIDATES), jnp.inf, dtype))

    def pushed(self, q0, a0, t0, L0, record) -> Past:
        """With the previous latest point ``(q0, a0, t0, L0)`` added in front (the new point
        becomes the latest), and the record of the step that made it."""
        def push(h, x):
            return jnp.concatenate([jnp.asarray(x, h.dtype)[None], h[:-1]])
        return Past(push(self.q, q0), push(self.a, a0), push(self.t, t0), push(self.L, L0),
                    jnp.minimum(self.n + 1, DEPTH + 1), record)


def features(da, dt):
    """The candidates' basis functions (..., len(CANDIDATES), 4) at increments ``da``, ``dt``
    (zeros past a candidate's own number)."""
    z = jnp.zeros_like(dt)
    rows = [(dt, z, z, z), (dt, dt ** 2, z, z), (da, dt, z, z), (dt, dt ** 2, dt ** 3, z),
            (da, dt, da ** 2, z), (dt, dt ** 2, dt ** 3, dt ** 4), (da, dt, da ** 2, dt ** 2),
            (z, z, z, z)]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def weights(past: Past, a0, t0, a, t):
    """Each candidate's weights (len(CANDIDATES), DEPTH) on the past points' increments from
    the latest point ``(a0, t0)``, for the new step at ``(a, t)``, and whether it is valid.
    The increments are scaled by the last step's length and the largest activation increment
    (a well-scaled fit; the guess does not depend on it)."""
    k = POINTS - 1  # unknowns (= past points used) per candidate
    real = jnp.arange(DEPTH) < past.n - 1  # past points that were accepted
    ts = jnp.where(past.n >= 2, t0 - past.t[0], 1.0)
    ts = jnp.where(ts > 0, ts, 1.0)
    as_ = jnp.max(jnp.where(real, jnp.abs(past.a - a0), 0.0))
    as_ = jnp.where(as_ > 0, as_, 1.0)
    X = features((past.a - a0) / as_, (past.t - t0) / ts)  # (DEPTH, NC, 4): past point j
    X = jnp.swapaxes(X, 0, 1)  # (NC, DEPTH, 4): rows past points, columns basis functions
    now = features((a - a0) / as_, (t - t0) / ts)  # (NC, 4)
    rows = jnp.arange(DEPTH)[None, :, None] < k[:, None, None]
    cols = jnp.arange(4)[None, None, :] < k[:, None, None]
    eye = jnp.eye(DEPTH, 4, dtype=X.dtype)[None]
    X = jnp.where(rows & cols, X, eye)  # an identity block past each candidate's size
    # the interpolant through the points, at the new step: w = X^-T phi(now)
    w = jnp.linalg.solve(jnp.swapaxes(X, 1, 2), now[..., None])[..., 0]
    w = jnp.where(jnp.arange(DEPTH)[None] < k[:, None], w, 0.0)
    good = jnp.all(jnp.isfinite(w), axis=1) & (jnp.sum(jnp.abs(w), axis=1) <= LIMIT)
    return jnp.where(good[:, None], w, 0.0), good & (past.n >= POINTS)


def extrapolate(W, x0, past_x):
    """Every candidate's guess (len(CANDIDATES), ...) of a quantity whose latest value is
    ``x0`` and whose past values are ``past_x`` (DEPTH, ...)."""
    return x0 + jnp.tensordot(W, past_x - x0, axes=1)


def _first_valid(valid, order):
    out = jnp.array(-1)
    for i in reversed(order):
        out = jnp.where(valid[i], i, out)
    return out


def choose(valid, record, predictor: str, miss=None, da=None):
    """The candidate's index, or -1 (the latest point: no valid candidate). ``miss``: each
    candidate's error in extrapolating the activation to the new step, ``da``: the step's
    activation increment; with both, ``'adaptive'`` follows the activation's edges (module
    docstring)."""
    order = [CANDIDATES.index(c) for c in _PREFERENCE.get(predictor, _PREFERENCE["activation"])]
    fallback = _first_valid(valid, order)
    if predictor != "adaptive":
        return fallback
    score = jnp.where(valid, record, jnp.inf)
    best = jnp.where(jnp.isfinite(jnp.min(score)), jnp.argmin(score), fallback)
    if miss is None:
        return best
    tol = KINK * jnp.abs(da) + 1e-9  # an absolute floor: the activation's round-off
    t1 = CANDIDATES.index("t1")
    edge = (valid[t1] & (miss[t1] > tol)) | ((best >= 0) & (miss[jnp.maximum(best, 0)] > tol))
    times = jnp.asarray(TIMES)
    m = jnp.where(valid[times], miss[times], jnp.inf)
    least = _first_valid(m <= jnp.min(m) * (1 + 1e-9) + 1e-15, range(len(TIMES)))
    return jnp.where(edge & (least >= 0), times[jnp.maximum(least, 0)], best)


def pick(P, i, x0):
    """The guess of candidate ``i`` of the candidates' guesses ``P``, or ``x0`` at -1."""
    return jnp.where(i >= 0, P[jnp.maximum(i, 0)], x0)


def record(P, valid, x):
    """Each valid candidate's error (inf where not valid) of its guesses ``P`` at the
    accepted solution ``x``."""
    err = jnp.linalg.norm((P - x).reshape(P.shape[0], -1), axis=1)
    return jnp.where(valid, err, jnp.inf)
