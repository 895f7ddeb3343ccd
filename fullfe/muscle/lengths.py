r"""Length histories: the muscle-tendon complex shortening and lengthening, the second input
next to the activation.

The top tendon end moves as a grip (``fullfe/MODEL.md``, *non-isometric contractions*): every
node of its edge by the same :math:`u_y = \Delta L(t)`, :math:`u_x = 0`; the bottom end stays
fixed. :math:`\Delta L` is in cm, positive when the complex lengthens, and
:math:`\Delta L(0) = 0`. Times are fractions of the contraction's duration T, as in the
activation families (:mod:`fullfe.muscle.families`); velocities are in cm/s.

==============  ==================================  =========================================
spec            parameters (defaults)               history
==============  ==================================  =========================================
``isometric``                                       :math:`\Delta L = 0` (the paper's case)
``ramp``        v, onset (0.5)                      constant velocity ``v`` from ``onset``
                                                    to the end (v < 0 shortening)
``ramphold``    dL, onset (0.2), ramp (0.3)         to ``dL`` at constant velocity over
                                                    ``ramp``, then held
``sine``        amp, f (1)                          :math:`amp\,\sin 2\pi f\bar t`: ``f``
                                                    cycles over T (a work loop)
``isotonic``    load (N)                            afterloaded: on its stop (ΔL = 0) until
                                                    the force reaches ``load``, then moving
                                                    so that it stays there
                                                    (:mod:`fullfe.muscle.isotonic`)
a ``.csv``      columns ``t,dL`` (a header row)     linear interpolation; dL(0) = 0
==============  ==================================  =========================================

An isotonic history's ΔL is found by the solve (:mod:`fullfe.muscle.isotonic`), not given.
How far the complex may be moved is a [choice] of the configuration (``[length]
max_change``, a fraction of its reference length); :func:`check_length` holds a history to it.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fullfe.base.io import numeric_columns, read_csv, safe_name
from fullfe.muscle.families import Param

LENGTH_FAMILIES: dict[str, dict[str, Param]] = {
    "isometric": {},
    "ramp": {"v": Param(None, -50.0, 50.0), "onset": Param(0.5, 0.0, 0.95)},
    "ramphold": {"dL": Param(None, -5.0, 5.0), "onset": Param(0.2, 0.0, 0.95),
                 "ramp": Param(0.3, 0.02, 1.0)},
    "sine": {"amp": Param(None, -5.0, 5.0), "f": Param(1.0, 0.25, 20.0)},
    "isotonic": {"load": Param(None, 1e-3, 100.0)},
}
"""Family -> parameter -> :class:`~fullfe.muscle.families.Param` (v in cm/s, dL and amp in
cm, onset and ramp fractions of T, f cycles over T)."""


def _number(text: str) -> str:
    x = float(text)
    return str(int(x)) if x.is_integer() else repr(x)


@dataclass(frozen=True)
class LengthHistory:
    """:math:`\\Delta L(t)` (cm) of the top tendon end over a contraction of ``duration``
    seconds. Build one with :func:`get_length`."""

    name: str
    family: str
    params: tuple[tuple[str, float], ...] = ()
    duration: float = 1.0
    times: tuple[float, ...] = field(default=(), repr=False)
    values: tuple[float, ...] = field(default=(), repr=False)

    @property
    def isometric(self) -> bool:
        return self.family == "isometric"

    @property
    def isotonic(self) -> bool:
        """Its ΔL is found by the solve (a load), not given."""
        return self.family == "isotonic"

    def _given(self, t, what: str):
        """``(t, t/T clamped to [0, 1], the parameters, T)``; an isotonic history's ``what``
        is found by the solve, so asking for it is an error."""
        if self.isotonic:
            raise ValueError(f"'{self.name}': an isotonic contraction's {what} is found by the "
                             f"solve (length.csv), not given")
        tt = np.asarray(t, dtype=float)
        return tt, np.clip(tt, 0.0, self.duration) / self.duration, dict(self.params), \
            self.duration

    def __call__(self, t):
        """:math:`\\Delta L` (cm) at times ``t`` (s), clamped to [0, T]."""
        tt, s, p, T = self._given(t, "length")
        if self.family == "isometric":
            out = np.zeros_like(s)
        elif self.family == "ramp":
            out = p["v"] * T * np.maximum(s - p["onset"], 0.0)
        elif self.family == "ramphold":
            out = p["dL"] * np.clip((s - p["onset"]) / p["ramp"], 0.0, 1.0)
        elif self.family == "sine":
            out = p["amp"] * np.sin(2.0 * np.pi * p["f"] * s)
        else:  # csv
            out = np.interp(np.clip(tt, 0.0, T), self.times, self.values)
        return float(out) if tt.ndim == 0 else out

    def velocity(self, t):
        """:math:`d\\Delta L/dt` (cm/s) at ``t``: exact for the families (the right-hand
        derivative at a corner), the segment's slope for a CSV."""
        tt, s, p, T = self._given(t, "velocity")
        if self.family == "isometric":
            out = np.zeros_like(s)
        elif self.family == "ramp":
            out = np.where(s >= p["onset"], p["v"], 0.0)
        elif self.family == "ramphold":
            inside = (s >= p["onset"]) & (s < p["onset"] + p["ramp"])
            out = np.where(inside, p["dL"] / (p["ramp"] * T), 0.0)
        elif self.family == "sine":
            out = p["amp"] * 2.0 * np.pi * p["f"] / T * np.cos(2.0 * np.pi * p["f"] * s)
        else:
            t_ = np.asarray(self.times)
            slope = np.diff(self.values) / np.diff(t_)
            k = np.clip(np.searchsorted(t_, np.clip(tt, 0.0, T), side="right") - 1, 0,
                        slope.size - 1)
            out = slope[k]
        return float(out) if tt.ndim == 0 else out

    def extremes(self) -> tuple[float, float]:
        """The smallest and largest :math:`\\Delta L` (cm) over the contraction."""
        t = np.linspace(0.0, self.duration, 4001)
        if self.times:
            t = np.union1d(t, self.times)
        x = self(t)
        return float(np.min(x)), float(np.max(x))

    @property
    def spec(self) -> str:
        """The spec this history was made from (a CSV's: its name)."""
        if self.family in ("isometric", "csv"):
            return self.name
        return f"{self.family}:" + ",".join(f"{k}={v!r}" for k, v in self.params)


ISOMETRIC = LengthHistory("isometric", "isometric")
"""The paper's contraction: the top end fixed."""


def _params(family: str, text: str, spec: str) -> dict[str, float]:
    allowed = LENGTH_FAMILIES[family]
    given: dict[str, float] = {}
    for token in filter(None, (t.strip() for t in text.split(","))):
        key, eq, value = (x.strip() for x in token.partition("="))
        if not eq or key not in allowed:
            raise ValueError(f"in length spec {spec!r}: unknown or malformed {token!r}; "
                             f"allowed for {family}: {', '.join(allowed) or 'no parameters'}")
        if key in given:
            raise ValueError(f"in length spec {spec!r}: {key} given twice")
        try:
            given[key] = float(value)
        except ValueError:
            raise ValueError(f"in length spec {spec!r}: {key} = {value!r} is not a number") \
                from None
    out = {}
    for key, p in allowed.items():
        v = given.get(key, p.default)
        if v is None:
            raise ValueError(f"in length spec {spec!r}: missing {key}")
        if not (math.isfinite(v) and p.lo <= v <= p.hi):
            raise ValueError(f"in length spec {spec!r}: {key} = {v!r} is outside the allowed "
                             f"range [{p.lo:g}, {p.hi:g}]")
        out[key] = v
    if family == "ramphold" and out["onset"] + out["ramp"] > 1.0 + 1e-12:
        raise ValueError(f"in length spec {spec!r}: onset + ramp = "
                         f"{out['onset'] + out['ramp']:g} must be <= 1 (fractions of T)")
    return out


def _from_csv(path: Path, duration: float) -> LengthHistory:
    if not path.is_file():
        raise ValueError(f"length CSV file '{path}' does not exist")
    header, rows = read_csv(path)
    cols = numeric_columns(path, header, rows, ("t", "dL"))
    t, dL = cols["t"], cols["dL"]
    bad = ~(np.isfinite(t) & np.isfinite(dL))
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"{path}: data row {k + 1} is not finite (t = {t[k]!r}, "
                         f"dL = {dL[k]!r})")
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError(f"{path}: times must be at least two, strictly increasing")
    if abs(t[0]) > 1e-12 * duration or t[-1] < duration * (1 - 1e-12):
        raise ValueError(f"{path}: the times must cover [0, {duration:g}] s, got "
                         f"[{t[0]:g}, {t[-1]:g}]")
    if dL[0] != 0.0:
        raise ValueError(f"{path}: dL at t = 0 must be 0 (the reference length), got {dL[0]!r}")
    digest = hashlib.sha256(np.stack([t, dL]).tobytes()).hexdigest()[:8]
    return LengthHistory(f"{safe_name(path.stem, 'length')}_{digest}", "csv", (), duration,
                         tuple(map(float, t)), tuple(map(float, dL)))


def split_contraction(spec: str) -> tuple[str, str | None]:
    """The activation and the length spec of a contraction spec ``'<activation>+<length>'``
    (as a run's folder is named: :func:`fullfe.runs.run.run_name`); without a ``+``, the
    activation and None (isometric)."""
    act, plus, length = str(spec).partition("+")
    if plus and not (act.strip() and length.strip()):
        raise ValueError(f"contraction '{spec}': expected '<activation>+<length>', e.g. "
                         f"'rhr:A0=0.6+ramp:v=0.5'")
    return act.strip(), (length.strip() if plus else None)


def contraction_length(spec: str, times) -> np.ndarray | None:
    """ΔL (cm) at ``times`` of a contraction spec ``'<activation>+<length>'``, its duration
    that of ``times`` (None: isometric, no ``+``)."""
    length = split_contraction(spec)[1]
    if length is None:
        return None
    times = np.asarray(times, dtype=float)
    return get_length(length, duration=float(times[-1] - times[0]))(times)


def get_length(spec: str | None, duration: float = 1.0) -> LengthHistory:
    """The length history that ``spec`` names: ``None`` or ``'isometric'``, a family spec
    (``'ramp:v=-2'``, ``'ramphold:dL=0.5'``, ``'sine:amp=0.3,f=2'``) or the path of a
    ``.csv`` of ``t,dL`` rows. A bad spec is an error that names the value and what is
    allowed."""
    if spec is None or spec.strip().lower() == "isometric":
        return LengthHistory("isometric", "isometric", (), duration)
    text = spec.strip()
    if text.lower().endswith(".csv"):
        return _from_csv(Path(text), duration)
    family, _, rest = text.partition(":")
    family = family.strip().lower()
    if family not in LENGTH_FAMILIES:
        raise ValueError(f"unknown length history {spec!r}; allowed: 'isometric', "
                         + ", ".join(f"'{f}:...'" for f in LENGTH_FAMILIES if f != "isometric")
                         + " or the path of a .csv file of t,dL rows")
    p = _params(family, rest, spec)
    name = family + "_" + "_".join(f"{k}{_number(str(v))}" for k, v in p.items())
    return LengthHistory(name, family, tuple(p.items()), duration)


def max_change(geometry, cfg: dict) -> float:
    """The largest |ΔL| (cm) a history may ask: ``[length] max_change`` of the reference
    length."""
    return float(cfg.get("length", {}).get("max_change", 0.1)) * reference_length(geometry)


def reference_length(geometry) -> float:
    """The complex's reference length (cm): from the bottom support to the top grip."""
    return float(geometry.h + geometry.aponeurosis_length + 2.0 * geometry.tendon_length)


def check_length(length: LengthHistory, geometry, cfg: dict) -> LengthHistory:
    """``length`` if its duration is the model's and it moves the complex by at most
    ``[length] max_change`` of its reference length, else a clear error."""
    T = float(cfg["time"]["duration"])
    if abs(length.duration - T) > 1e-12 * T:
        raise ValueError(f"length history '{length.name}' is defined over {length.duration} s "
                         f"but the model runs over {T} s")
    if length.isotonic:  # its length is found by the solve, which holds it to the limit
        return length
    frac = float(cfg.get("length", {}).get("max_change", 0.1))
    L0 = reference_length(geometry)
    lo, hi = length.extremes()
    if max(-lo, hi) > frac * L0 * (1 + 1e-12):
        raise ValueError(f"length history '{length.name}' moves the complex by "
                         f"{lo:+.3g} to {hi:+.3g} cm; allowed: within ±{frac * L0:.3g} cm "
                         f"({frac:g} of its reference length {L0:.3g} cm, [length] max_change)")
    return length
