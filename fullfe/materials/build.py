"""Materials from the configuration, with the constants checked."""

from __future__ import annotations

import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from fullfe.base.config import require
from fullfe.materials.laws import FibreParams, Muscle, Tendon

MATERIALS = ("muscle", "tendon")


def _number(table: dict[str, Any], key: str, where: str, positive=False, finite=True) -> float:
    value = require(table, key, where)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"'{where}.{key}' must be a number, got {value!r}")
    if finite and not math.isfinite(value):
        raise ValueError(f"'{where}.{key}' must be finite, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"'{where}.{key}' must be > 0, got {value!r}")
    return float(value)


def tendon_from_config(cfg: dict[str, Any]) -> Tendon:
    """The tendon/aponeurosis law of ``cfg['tendon']`` (Eq. 1)."""
    t = require(cfg, "tendon", "config")
    c = [_number(t, k, "tendon") for k in ("c10", "c20", "c30")]
    if c[0] <= 0:
        raise ValueError(f"'tendon.c10' (shear modulus / 2) must be > 0, got {c[0]!r}")
    return Tendon(c=jnp.asarray(c), bulk=_number(t, "bulk", "tendon", positive=True))


def fibre_direction(pennation_deg: float) -> np.ndarray:
    """Reference fibre direction N = (sin theta, cos theta, 0) for pennation angle theta."""
    th = math.radians(pennation_deg)
    return np.array([math.sin(th), math.cos(th), 0.0])


def _switch(table: dict[str, Any], key: str, where: str, default: bool = True) -> float:
    """A true/false switch as 1.0/0.0; anything but a TOML boolean is an error."""
    v = table.get(key, default)
    if not isinstance(v, bool):
        raise ValueError(f"'{where}.{key}' must be true or false, got {v!r}")
    return 1.0 if v else 0.0


def _fibre(cfg: dict[str, Any], N) -> FibreParams:
    f = require(cfg, "fibre", "config")
    rng = require(f, "fl_range", "fibre")
    if (not isinstance(rng, list | tuple) or len(rng) != 2
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in rng)):
        raise ValueError(f"'fibre.fl_range' must be two numbers [lo, hi], got {rng!r}")
    lo, hi = rng
    if not 0 <= lo < hi:
        raise ValueError(f"'fibre.fl_range' must be 0 <= lo < hi, got {[lo, hi]!r}")
    rate_min = _number(f, "rate_min", "fibre")
    if rate_min >= 0:
        raise ValueError(f"'fibre.rate_min' (max shortening rate) must be < 0, got {rate_min!r}")
    if _number(f, "sigma_max", "fibre") < 0:
        raise ValueError(f"'fibre.sigma_max' must be >= 0, got {f['sigma_max']!r}")
    pos = {k: _number(f, k, "fibre", positive=True) for k in ("lambda_opt", "k_c", "k_e", "d")}
    return FibreParams(
        sigma_max=float(f["sigma_max"]),
        gamma1=_number(f, "gamma1", "fibre"),
        gamma2=_number(f, "gamma2", "fibre"),
        rate_min=rate_min,
        fl_lo=float(lo),
        fl_hi=float(hi),
        velocity=_switch(f, "velocity_dependence", "fibre"),
        N=jnp.asarray(N, dtype=float),
        **pos,
    )


def muscle_from_config(cfg: dict[str, Any], N=None) -> Muscle:
    """The muscle law of ``cfg['matrix']``, ``cfg['fibre']``, ``cfg['prony']``.

    ``N`` defaults to the fibre direction of ``cfg['geometry']['pennation_deg']``.
    """
    m = require(cfg, "matrix", "config")
    names = ("c10", "c01", "c20", "c11", "c02", "c30", "c21", "c12", "c03")
    c = [_number(m, k, "matrix") for k in names]
    if c[0] + c[1] <= 0:
        raise ValueError(f"matrix initial shear modulus 2(c10+c01) must be > 0, got {c[:2]!r}")
    if N is None:
        geo = require(cfg, "geometry", "config")
        N = fibre_direction(_number(geo, "pennation_deg", "geometry"))
    N = np.asarray(N, dtype=float)
    if N.shape != (3,) or not np.isclose(np.linalg.norm(N), 1.0):
        raise ValueError(f"fibre direction N must be a unit 3-vector, got {N!r}")
    p = require(cfg, "prony", "config")
    g = np.asarray(require(p, "g", "prony"), dtype=float)
    tau = np.asarray(require(p, "tau", "prony"), dtype=float)
    if g.shape != tau.shape or g.ndim != 1:
        raise ValueError(f"'prony.g' and 'prony.tau' must be lists of one length: {g!r}, {tau!r}")
    if np.any(g < 0) or not np.all(np.isfinite(g)):
        raise ValueError(f"'prony.g' must be finite and >= 0, got {g.tolist()!r}")
    if np.any(tau <= 0) or not np.all(np.isfinite(tau)):
        raise ValueError(f"'prony.tau' must be finite and > 0 s, got {tau.tolist()!r}")
    return Muscle(
        c=jnp.asarray(c),
        k0=_number(m, "k0", "matrix"),
        k1=_number(m, "k1", "matrix"),
        bulk=_number(m, "bulk", "matrix", positive=True),
        exp_in_compression=_switch(m, "fibre_exp_in_compression", "matrix"),
        fibre=_fibre(cfg, N),
        g=jnp.asarray(g),
        tau=jnp.asarray(tau),
    )


def material(name: str, cfg: dict[str, Any], **kw):
    """A material by name: ``'muscle'`` or ``'tendon'``."""
    if name == "muscle":
        return muscle_from_config(cfg, **kw)
    if name == "tendon":
        return tendon_from_config(cfg)
    raise ValueError(f"unknown material '{name}'; allowed: {', '.join(MATERIALS)}")
