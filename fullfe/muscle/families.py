r"""Activation histories beyond Table 4: the what-if families, by name and parameters.

Every family is a shape :math:`a(\bar t)` of the normalised time :math:`\bar t = t/T` in
[0, 1], with values in [0, 1] and a bounded rate of change. Times (onsets, rises, holds) are
fractions of T, so a history means the same for any duration. Edges are the C¹ smoothstep
:math:`S(x) = 3x^2 - 2x^3` on [0, 1] (clipped outside), so no history jumps.

==============  =================================  ==========================================
family          parameters (defaults)              history
==============  =================================  ==========================================
``power``       A0, n (2)                          :math:`A_0\bar t^n`: late, fast ramps for n > 1
``step``        A0, onset (0.2), rise (0.1)        :math:`A_0 S((\bar t - onset)/rise)`
``rhr``         A0, ramp (0.3), hold (0.3),        ramp up, hold, release down to 0
                release (0.2)
``risefall``    A0, peak (0.5)                     up to A0 at ``peak``, back to 0 at 1
``pulses``      A0, n (3), duty (0.5), edge (0.05) n pulses, ``duty`` of their period wide,
                                                   rising and falling over ``edge``
``sine``        A0, f (3)                          :math:`A_0(1 - \cos 2\pi f\bar t)/2`: ``f``
                                                   cycles over T (oscillating)
``random``      seed                               see :func:`random_knots`
==============  =================================  ==========================================

A0 is in [0.02, 1] (the low levels included); a parameter out of its range is an error that
names it and the range. ``random:seed=N`` is reproducible by name: knots at random times with
random levels, joined by smoothsteps, the rate bounded by :data:`RANDOM_MAX_RATE`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Param:
    """A family parameter: its default (None: required) and its allowed closed range."""

    default: float | None
    lo: float
    hi: float


A0_RANGE = Param(None, 0.02, 1.0)
FAMILIES: dict[str, dict[str, Param]] = {
    "power": {"A0": A0_RANGE, "n": Param(2.0, 0.2, 8.0)},
    "step": {"A0": A0_RANGE, "onset": Param(0.2, 0.0, 0.95), "rise": Param(0.1, 0.03, 1.0)},
    "rhr": {"A0": A0_RANGE, "ramp": Param(0.3, 0.03, 1.0), "hold": Param(0.3, 0.0, 1.0),
            "release": Param(0.2, 0.03, 1.0)},
    "risefall": {"A0": A0_RANGE, "peak": Param(0.5, 0.05, 0.95)},
    "pulses": {"A0": A0_RANGE, "n": Param(3.0, 1.0, 8.0), "duty": Param(0.5, 0.2, 0.8),
               "edge": Param(0.05, 0.03, 0.2)},
    "sine": {"A0": A0_RANGE, "f": Param(3.0, 0.5, 20.0)},
    "random": {"seed": Param(None, 0.0, 2.0**31 - 1)},
}
"""Family -> parameter -> :class:`Param` (what specs, CLIs and sliders may set)."""

RANDOM_MAX_RATE = 10.0
"""Largest |da/dt̄| of a random history (per unit normalised time; Table 4's largest is
A0 k = 10, NL10_A1.0 at t = 0)."""


def smoothstep(x):
    """:math:`3x^2 - 2x^3` of ``x`` clipped to [0, 1]: C¹, from 0 to 1, slope 1.5 at most."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def check_params(family: str, given: dict[str, float], where: str) -> dict[str, float]:
    """The full parameters of ``family``: ``given`` checked against the ranges, defaults
    filled; errors name the bad key or value and what is allowed."""
    spec = FAMILIES[family]
    unknown = sorted(set(given) - set(spec))
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r}; allowed for {family}: "
                         f"{', '.join(spec)}")
    out = {}
    for key, p in spec.items():
        value = given.get(key, p.default)
        if value is None:
            raise ValueError(f"{where}: missing {key}; expected " + usage(family))
        if not (math.isfinite(value) and p.lo <= value <= p.hi):
            raise ValueError(f"{where}: {key} = {value!r} is outside the allowed range "
                             f"[{p.lo:g}, {p.hi:g}]")
        out[key] = float(value)
    if family == "rhr" and out["ramp"] + out["hold"] + out["release"] > 1.0 + 1e-12:
        raise ValueError(f"{where}: ramp + hold + release = "
                         f"{out['ramp'] + out['hold'] + out['release']:g} must be <= 1 "
                         f"(fractions of the contraction)")
    if family in ("pulses", "random") and not float(out.get("n", 1.0)).is_integer():
        raise ValueError(f"{where}: n = {out['n']!r} must be a whole number of pulses")
    if family == "random" and not out["seed"].is_integer():
        raise ValueError(f"{where}: seed = {out['seed']!r} must be a whole number")
    return out


def usage(family: str) -> str:
    """``family:key=<number>,...`` (optional keys with their defaults)."""
    keys = [f"{k}=<number>" if p.default is None else f"[{k}={p.default:g}]"
            for k, p in FAMILIES[family].items()]
    return f"{family}:" + ",".join(keys)


def shape(family: str, p: dict[str, float], s: np.ndarray) -> np.ndarray:
    """The activation of ``family`` with parameters ``p`` at normalised times ``s``."""
    if family == "power":
        return p["A0"] * np.clip(s, 0.0, 1.0) ** p["n"]
    if family == "step":
        return p["A0"] * smoothstep((s - p["onset"]) / p["rise"])
    if family == "rhr":
        up = smoothstep(s / p["ramp"])
        down = smoothstep((s - p["ramp"] - p["hold"]) / p["release"])
        return p["A0"] * up * (1.0 - down)
    if family == "risefall":
        up = smoothstep(s / p["peak"])
        return p["A0"] * up * (1.0 - smoothstep((s - p["peak"]) / (1.0 - p["peak"])))
    if family == "pulses":
        period = 1.0 / p["n"]
        x = np.mod(np.clip(s, 0.0, 1.0), period)  # time into the pulse's period
        width = p["duty"] * period
        edge = min(p["edge"], 0.5 * width)  # rise and fall within the pulse
        return p["A0"] * smoothstep(x / edge) * (1.0 - smoothstep((x - width + edge) / edge))
    if family == "sine":
        return p["A0"] * 0.5 * (1.0 - np.cos(2.0 * np.pi * p["f"] * np.clip(s, 0.0, 1.0)))
    if family == "random":
        t, a = random_knots(int(p["seed"]))
        return knots_shape(t, a, s)
    raise ValueError(f"unknown family {family!r}")


def random_knots(seed: int) -> tuple[np.ndarray, np.ndarray]:
    r"""The knots of ``random:seed=N``: 3 to 7 interior knots plus the ends, at random
    times, with levels drawn from a family-like mix (each knot holds, rises or falls), the
    first at 0. The peak level is drawn in [0.02, 1] (log-uniform, so low levels are common
    as high ones); consecutive knots are spaced at least :math:`1.5\,|\Delta a| /`
    :data:`RANDOM_MAX_RATE` apart, the smoothstep's largest slope being 1.5/spacing."""
    rng = np.random.default_rng(seed)
    peak = float(np.exp(rng.uniform(np.log(0.02), 0.0)))
    n = int(rng.integers(3, 8))
    levels = [0.0]
    for _ in range(n):
        move = rng.choice(["hold", "up", "down", "any"], p=[0.2, 0.35, 0.25, 0.2])
        last = levels[-1]
        new = {"hold": last, "up": rng.uniform(last, peak), "down": rng.uniform(0.0, last),
               "any": rng.uniform(0.0, peak)}[move]
        levels.append(float(new))
    levels = np.array(levels)
    need = 1.5 * np.abs(np.diff(levels)) / RANDOM_MAX_RATE  # the shortest gap of each move
    if need.sum() > 0.8:  # too much to move within T at the bounded rate: scale the levels
        levels *= 0.8 / need.sum()
        need *= 0.8 / need.sum()
    gaps = need + (1.0 - need.sum()) * rng.dirichlet(np.ones(n))
    return np.concatenate([[0.0], np.cumsum(gaps)]), levels


def knots_shape(t: np.ndarray, a: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Levels ``a`` at knots ``t`` joined by smoothsteps, evaluated at ``s``."""
    s = np.clip(s, 0.0, 1.0)
    i = np.clip(np.searchsorted(t, s, side="right") - 1, 0, t.size - 2)
    x = (s - t[i]) / (t[i + 1] - t[i])
    return a[i] + (a[i + 1] - a[i]) * smoothstep(x)


def spec_name(family: str, p: dict[str, float]) -> str:
    """A filesystem-safe name of a family history, e.g. ``step_A0.6_onset0.2_rise0.1``."""
    def fmt(x: float) -> str:
        return str(int(x)) if float(x).is_integer() else f"{x:g}"

    if family == "random":
        return f"random_{int(p['seed'])}"
    return family + "_" + "_".join(f"{'A' if k == 'A0' else k}{fmt(v)}" for k, v in p.items())
