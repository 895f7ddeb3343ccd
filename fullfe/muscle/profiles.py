"""Activation profiles a(t) of the muscle fibres (Taneja et al., Table 4).

The paper drives its isometric contractions with fifteen activation profiles of the normalised
time t̄ = t/T (T: the duration of the contraction, 1 s by default):

- linear, ``a(t̄) = A0 t̄``;
- non-linear, ``a(t̄) = A0 (1 - exp(-k t̄))`` with k = 5 and k = 10;

each with A0 in {0.1, 0.3, 0.5, 0.7, 1.0}. They are named ``L_A0.1`` ... ``L_A1.0``,
``NL5_A0.1`` ... ``NL5_A1.0``, ``NL10_A0.1`` ... ``NL10_A1.0`` (:data:`PROFILE_NAMES`).

Besides these, :func:`get_profile` accepts a user profile: a spec string of Table 4's
families (``linear:A0=0.6``, ``nonlinear:k=7,A0=0.6``) or of the what-if families of
:mod:`fullfe.muscle.families` (``power:A0=0.8,n=3``, ``step:A0=0.6,onset=0.3,rise=0.05``,
``rhr:...``, ``risefall:...``, ``pulses:...``, ``random:seed=7``), or a CSV file of ``t,a``
rows (times in seconds, header optional), interpolated linearly in time. User text is parsed
by hand: nothing is ever evaluated or unpickled.

Outside [0, T] a profile holds its end values: a(t) = a(0) for t < 0 and a(t) = a(T) for t > T.
"""

from __future__ import annotations

import csv
import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fullfe.base.io import MAX_CSV_ROWS, check_csv_size, safe_name
from fullfe.muscle.families import FAMILIES, check_params, shape, spec_name

__all__ = ["PROFILE_NAMES", "TABLE4_A0", "TABLE4_FAMILIES", "Profile", "get_profile",
           "parse_profiles", "table4_family", "table4_name"]

TABLE4_A0: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 1.0)
"""The activation levels A0 of Table 4."""
TABLE4_FAMILIES: dict[str, float | None] = {"linear": None, "NL5": 5.0, "NL10": 10.0}
"""The three families of Table 4, by label, with their rate constant k (None: linear)."""
_FAMILIES = ("linear", "nonlinear", "csv", *FAMILIES)
_SPEC_KEYS = {"linear": ("A0",), "nonlinear": ("k", "A0")}
# Tolerance, relative to T, on a CSV's coverage of [0, T].
_COVER_RTOL = 1e-9


def table4_name(family: str, A0: float) -> str:
    """The Table-4 name of a family label (``'linear'``, ``'NL5'``, ``'NL10'``) and level:
    ``L_A0.1`` ... ``NL10_A1.0``."""
    if family not in TABLE4_FAMILIES:
        raise ValueError(f"family must be one of {', '.join(TABLE4_FAMILIES)}, got {family!r}")
    return f"{'L' if family == 'linear' else family}_A{float(A0):.1f}"


def table4_family(name: str) -> str:
    """The family label of a profile name (``'linear'``, ``'NL5'``, ``'NL10'``), or
    ``'other'`` for a name that is not of Table 4's form."""
    head = name.split("_A")[0]
    return {"L": "linear", "NL5": "NL5", "NL10": "NL10"}.get(head, "other")


_TABLE4: dict[str, tuple[str, float, float | None]] = {
    table4_name(label, A0): ("linear" if k is None else "nonlinear", A0, k)
    for label, k in TABLE4_FAMILIES.items() for A0 in TABLE4_A0}

PROFILE_NAMES: tuple[str, ...] = tuple(_TABLE4)
"""The fifteen profiles of Table 4, in order: linear, NL5, NL10; A0 increasing."""


def _check_duration(duration: float) -> float:
    try:
        d = float(duration)
    except (TypeError, ValueError):
        raise ValueError(f"duration must be a finite number > 0 (seconds), got {duration!r}") \
            from None
    if not (math.isfinite(d) and d > 0.0):
        raise ValueError(f"duration must be a finite number > 0 (seconds), got {duration!r}")
    return d


def _check_level(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise ValueError(f"{what} must be finite and in [0, 1], got {value!r}")
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{what} must be in [0, 1], got {value!r}")
    return value


@dataclass(frozen=True)
class Profile:
    """An activation profile a(t), 0 <= a <= 1, over a contraction of length ``duration``.

    Build one with :func:`get_profile`; the constructor validates its fields but does not
    canonicalise the name.

    Parameters
    ----------
    name : str
        Filesystem-safe name (used as an output directory name).
    family : str
        ``'linear'`` (a = A0 t̄), ``'nonlinear'`` (a = A0 (1 - exp(-k t̄))), ``'csv'``
        (linear interpolation of ``times``, ``values``) or a family of
        :mod:`fullfe.muscle.families` (its shape with ``params``).
    A0 : float
        Peak level in [0, 1]; for a CSV or a what-if profile its largest value.
    k : float or None
        Rate constant of the non-linear family (> 0); None for the other families.
    duration : float
        T in seconds (finite, > 0); t̄ = t/T.
    times, values : tuple of float
        The CSV samples (times in seconds, strictly increasing, covering [0, T]; values in
        [0, 1]). Empty for the closed-form families.
    params : tuple of (str, float)
        The parameters of a what-if family (checked by :func:`fullfe.muscle.families.check_params`);
        empty otherwise.
    """

    name: str
    family: str
    A0: float
    k: float | None = None
    duration: float = 1.0
    times: tuple[float, ...] = field(default=(), repr=False)
    values: tuple[float, ...] = field(default=(), repr=False)
    params: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        if self.family not in _FAMILIES:
            raise ValueError(f"family must be one of {', '.join(_FAMILIES)}, got {self.family!r}")
        object.__setattr__(self, "duration", _check_duration(self.duration))
        _check_level(float(self.A0), "A0")
        if self.family == "nonlinear":
            if self.k is None or not (math.isfinite(self.k) and self.k > 0.0):
                raise ValueError(f"k must be a finite number > 0, got {self.k!r}")
        elif self.k is not None:
            raise ValueError(f"k applies to the nonlinear family only, got k={self.k!r} "
                             f"for family {self.family!r}")
        if self.family == "csv":
            t, a = _check_samples(self.times, self.values, self.duration, source=self.name)
            peak = float(a.max())
            if peak != float(self.A0):
                raise ValueError(f"A0 of a csv profile must be its largest value, {peak!r}, "
                                 f"got {self.A0!r}")
            object.__setattr__(self, "_t", t)
            object.__setattr__(self, "_a", a)
        elif self.times or self.values:
            raise ValueError(f"times/values apply to the csv family only, not {self.family!r}")
        if self.family in FAMILIES:
            object.__setattr__(self, "_p", check_params(self.family, dict(self.params),
                                                        self.name))
        elif self.params:
            raise ValueError(f"params apply to the what-if families only, not {self.family!r}")

    def __call__(self, t: ArrayLike) -> float | NDArray[np.float64]:
        """Activation a(t) at times ``t`` in seconds.

        Parameters
        ----------
        t : float or array_like
            Time(s) in seconds. Values outside [0, T] are clamped to [0, T].

        Returns
        -------
        float or ndarray
            A float for a scalar ``t``, else an array of the shape of ``t``.

        Raises
        ------
        ValueError
            If any time is not finite.
        """
        tt = np.asarray(t, dtype=np.float64)
        bad = ~np.isfinite(tt)
        if bad.any():
            raise ValueError(f"times must be finite seconds, got {float(tt[bad].flat[0])!r}")
        T = self.duration
        ts = np.clip(tt, 0.0, T)
        if self.family == "linear":
            a = self.A0 * (ts / T)
        elif self.family == "nonlinear":
            a = -self.A0 * np.expm1(-self.k * (ts / T))
        elif self.family == "csv":
            a = np.interp(ts, self._t, self._a)
        else:
            a = shape(self.family, self._p, ts / T)
        if tt.ndim == 0:
            return float(a)
        return np.asarray(a, dtype=np.float64)

    def max_rate(self) -> float:
        """Largest rate of activation da/dt̄ over t̄ in [0, 1], in normalised time.

        Returns
        -------
        float
            ``A0`` for the linear family, ``A0 k`` (at t̄ = 0) for the non-linear one; for a CSV
            profile the largest absolute slope of the interpolant over the segments that meet
            (0, T), in 1/s, times T; for a what-if family the largest slope on a fine grid.
            Absolute, so a fast fall also counts as a fast rate.
        """
        if self.family == "linear":
            return float(self.A0)
        if self.family == "nonlinear":
            return float(self.A0 * self.k)
        if self.family in FAMILIES:
            s = np.linspace(0.0, 1.0, 4001)
            return float(np.max(np.abs(np.diff(shape(self.family, self._p, s)) / np.diff(s))))
        t, a = self._t, self._a
        slope = np.abs(np.diff(a) / np.diff(t))
        inside = (t[1:] > 0.0) & (t[:-1] < self.duration)
        return float(slope[inside].max() * self.duration) if inside.any() else 0.0


def _check_samples(times, values, duration: float, source: str):
    t = np.asarray(times, dtype=np.float64)
    a = np.asarray(values, dtype=np.float64)
    if t.ndim != 1 or t.shape != a.shape or t.size < 2:
        raise ValueError(f"{source}: need at least two (t, a) samples of equal length, "
                         f"got {t.size} times and {a.size} values")
    for name, arr, allowed in (("time", t, "finite seconds"), ("activation", a, "[0, 1]")):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"{source}: {name} {float(arr[i])!r} in sample {i + 1} is not "
                             f"finite; allowed: {allowed}")
    bad = np.flatnonzero((a < 0.0) | (a > 1.0))
    if bad.size:
        ai, ti = float(a[bad[0]]), float(t[bad[0]])
        raise ValueError(f"{source}: activation {ai!r} at t = {ti!r} s is outside the allowed "
                         f"range [0, 1]")
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    if bad.size:
        t0, t1 = float(t[bad[0]]), float(t[bad[0] + 1])
        raise ValueError(f"{source}: times must be strictly increasing, got t = {t1!r} s "
                         f"after t = {t0!r} s")
    tol = _COVER_RTOL * duration
    if t[0] > tol or t[-1] < duration - tol:
        t0, t1 = float(t[0]), float(t[-1])
        raise ValueError(f"{source}: times span [{t0!r}, {t1!r}] s, which does not cover "
                         f"the contraction [0, {duration!r}] s")
    t.setflags(write=False)
    a.setflags(write=False)
    return t, a


def _fmt(x: float) -> str:
    """A short, filesystem-safe text for a number in a profile name."""
    if x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x)


def _parse_number(key: str, text: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"in profile spec {spec!r}: value {text!r} of {key} is not a number") \
            from None
    if not math.isfinite(value):
        raise ValueError(f"in profile spec {spec!r}: value {text!r} of {key} is not finite")
    return value


def _parse_params(spec: str, params: str) -> dict[str, float]:
    found: dict[str, float] = {}
    for token in params.split(","):
        if not token.strip():
            continue
        key, eq, text = (part.strip() for part in token.partition("="))
        if not eq or not key:
            raise ValueError(f"in profile spec {spec!r}: bad parameter {token.strip()!r}; "
                             f"expected key=<number>")
        if key in found:
            raise ValueError(f"in profile spec {spec!r}: key {key!r} given twice")
        found[key] = _parse_number(key, text, spec)
    return found


def _parse_spec(spec: str, duration: float) -> Profile:
    family_text, _, params = spec.partition(":")
    family = family_text.strip().lower()
    if family not in _SPEC_KEYS and family not in FAMILIES:
        raise ValueError(f"in profile spec {spec!r}: unknown family {family_text.strip()!r}; "
                         f"allowed: {', '.join([*_SPEC_KEYS, *FAMILIES])}")
    found = _parse_params(spec, params)
    if family in FAMILIES:
        p = check_params(family, found, f"in profile spec {spec!r}")
        peak = float(np.max(shape(family, p, np.linspace(0.0, 1.0, 4001))))
        return Profile(name=spec_name(family, p), family=family, A0=min(peak, 1.0),
                       duration=duration, params=tuple(p.items()))
    allowed = _SPEC_KEYS[family]
    usage = f"{family}:" + ",".join(f"{key}=<number>" for key in allowed)
    unknown = [key for key in found if key not in allowed]
    if unknown:
        raise ValueError(f"in profile spec {spec!r}: unknown key {unknown[0]!r}; allowed for "
                         f"{family}: {', '.join(allowed)}")
    missing = [key for key in allowed if key not in found]
    if missing:
        raise ValueError(f"in profile spec {spec!r}: missing {', '.join(missing)}; "
                         f"expected {usage}")
    A0 = found["A0"]
    if not 0.0 <= A0 <= 1.0:
        raise ValueError(f"in profile spec {spec!r}: A0 = {A0!r} is outside the allowed range "
                         f"[0, 1]")
    k = found.get("k")
    if k is not None and k <= 0.0:
        raise ValueError(f"in profile spec {spec!r}: k = {k!r} must be > 0")
    label = "linear" if family == "linear" else f"NL{_fmt(k)}"
    if label in TABLE4_FAMILIES and A0 in TABLE4_A0:
        name = table4_name(label, A0)
    elif family == "linear":
        name = f"linear_A{A0!r}"
    else:
        name = f"nonlinear_k{_fmt(k)}_A{A0!r}"
    return Profile(name=name, family=family, A0=A0, k=k, duration=duration)


def _rows(path: Path, text: str):
    """``(line number, row)`` of an activation CSV; a parser error (a field over the csv
    module's limit, a stray quote) as the one-line error naming its line."""
    reader = csv.reader(text.splitlines())
    try:
        for row in reader:
            yield reader.line_num, row
    except csv.Error as err:
        raise ValueError(f"{path}, line {reader.line_num}: {err}") from None


def _read_csv(path: Path, duration: float) -> Profile:
    try:
        check_csv_size(path)
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"cannot read activation CSV {str(path)!r}: {err}") from None
    times: list[float] = []
    values: list[float] = []
    first = True
    for lineno, row in _rows(path, text):
        if len(times) >= MAX_CSV_ROWS:
            check_csv_size(path, len(times) + 1)
        cells = [cell.strip() for cell in row]
        if not any(cells):
            continue
        if len(cells) != 2:
            raise ValueError(f"{path}, line {lineno}: expected two columns t,a, got "
                             f"{len(cells)}: {','.join(cells)!r}")
        parsed = []
        for cell in cells:
            try:
                parsed.append(float(cell))
            except ValueError:
                parsed.append(None)
        if first and all(p is None for p in parsed):  # header row, e.g. "t,a"
            first = False
            continue
        first = False
        for cell, p in zip(cells, parsed, strict=True):
            if p is None:
                raise ValueError(f"{path}, line {lineno}: {cell!r} is not a number; "
                                 f"expected rows of t (s), a in [0, 1]")
        times.append(parsed[0])
        values.append(parsed[1])
    _check_samples(times, values, duration, source=str(path))
    name = safe_name(path.stem, "csv")
    return Profile(name=name, family="csv", A0=max(values), k=None, duration=duration,
                   times=tuple(times), values=tuple(values))


RESOLUTION = 0.02
"""A history that strays more than this (activation units) from the linear interpolation of
its values on a time grid, between the grid's points, has detail that grid does not resolve:
the models see the activation at the grid's times only."""


def unresolved(profile: Profile, times) -> float:
    """The largest distance between ``profile`` and the linear interpolation of its values at
    ``times``, over 16 points per step and a CSV profile's own samples."""
    times = np.asarray(times, dtype=float)
    t = np.linspace(times[:-1], times[1:], 16, endpoint=False, axis=1).ravel()
    own = np.asarray(profile.times, dtype=float)
    t = np.concatenate([t, own[(own >= times[0]) & (own <= times[-1])]])
    return float(np.max(np.abs(profile(t) - np.interp(t, times, profile(times))), initial=0.0))


def resolution_warning(profile: Profile, times) -> str | None:
    """A warning naming ``--steps`` when the grid ``times`` does not resolve ``profile``
    (:func:`unresolved` above :data:`RESOLUTION`), with the fewest steps (up to 64 times as
    many) that would; None when it does."""
    times = np.asarray(times, dtype=float)
    off, steps = unresolved(profile, times), times.size - 1
    if off <= RESOLUTION:
        return None
    need = next((k * steps for k in (2, 4, 8, 16, 32, 64) if unresolved(
        profile, np.linspace(times[0], times[-1], k * steps + 1)) <= RESOLUTION), None)
    hint = f"--steps {need} resolves it" if need else "--steps 64 times as many does not"
    return (f"activation history '{profile.name}' has more detail than the {steps}-step time "
            f"grid resolves: between the grid's times it strays up to {off:.3g} from their "
            f"linear interpolation, and the model sees the grid's values only; {hint}")


def get_profile(spec: str, duration: float = 1.0) -> Profile:
    """The activation profile that ``spec`` names.

    Parameters
    ----------
    spec : str
        One of :data:`PROFILE_NAMES` (e.g. ``'NL5_A0.3'``); a spec string
        ``'linear:A0=<a0>'`` or ``'nonlinear:k=<k>,A0=<a0>'`` (keys in any order); or the path
        of an existing ``.csv`` file of ``t,a`` rows (t in seconds, header optional).
    duration : float, optional
        Duration T of the contraction in seconds (finite, > 0). Default 1.

    Returns
    -------
    Profile
        A spec string whose parameters are those of a Table-4 profile gets that profile's name
        (``'nonlinear:k=10,A0=0.5'`` -> ``'NL10_A0.5'``); other specs are named like
        ``'linear_A0.6'`` or ``'nonlinear_k7_A0.6'``; a CSV profile is named after its file
        stem (characters other than letters, digits, ``._-`` replaced by ``_``).

    Raises
    ------
    ValueError
        For a bad duration, an unknown name, a malformed spec, a missing or unreadable CSV
        file, or values outside the allowed ranges; the message names the offending value.
    """
    duration = _check_duration(duration)
    if not isinstance(spec, str):
        raise ValueError(f"profile must be a string, got {spec!r}")
    text = spec.strip()
    if text in _TABLE4:
        family, A0, k = _TABLE4[text]
        return Profile(name=text, family=family, A0=A0, k=k, duration=duration)
    if text.lower().endswith(".csv"):
        path = Path(text)
        if not path.is_file():
            raise ValueError(f"activation CSV file {text!r} does not exist")
        return _read_csv(path, duration)
    if ":" in text:
        return _parse_spec(text, duration)
    hint = difflib.get_close_matches(text, PROFILE_NAMES, n=1)
    raise ValueError(f"unknown activation profile {text!r}"
                     + (f" (did you mean {hint[0]!r}?)" if hint else "")
                     + "; allowed: a Table-4 name (L_A0.1 ... NL10_A1.0), 'linear:A0=<a0>', "
                     "'nonlinear:k=<k>,A0=<a0>', a what-if family ("
                     + ", ".join(f"'{f}:...'" for f in FAMILIES)
                     + ") or the path of a .csv file")


def _split_entries(arg: str) -> list[str]:
    entries: list[str] = []
    for raw in arg.split(","):
        token = raw.strip()
        if not token:
            raise ValueError(f"empty entry in profile list {arg!r}")
        continuation = "=" in token and ":" not in token and not token.lower().endswith(".csv")
        if continuation:
            if not entries or ":" not in entries[-1] or entries[-1].lower().endswith(".csv"):
                raise ValueError(f"in profile list {arg!r}: parameter {token!r} does not follow "
                                 f"a spec such as 'nonlinear:k=7,A0=0.6'")
            entries[-1] = f"{entries[-1]},{token}"
        else:
            entries.append(token)
    return entries


def parse_profiles(arg: str, duration: float = 1.0) -> list[Profile]:
    """The profiles of the CLI option ``--profiles all|NAME,...|SPEC``.

    Parameters
    ----------
    arg : str
        Comma-separated entries, each ``all`` (the fifteen Table-4 profiles) or anything
        :func:`get_profile` accepts. A token with ``=`` but no ``:`` continues the spec before
        it, so ``'L_A0.1,nonlinear:k=7,A0=0.6'`` is two entries. CSV paths cannot contain
        commas.
    duration : float, optional
        Duration T of the contraction in seconds (finite, > 0). Default 1.

    Returns
    -------
    list of Profile
        In order of first appearance, duplicates removed.

    Raises
    ------
    ValueError
        For an empty list or entry, a bad entry (see :func:`get_profile`), or two different
        profiles with the same name (they would share an output directory).
    """
    duration = _check_duration(duration)
    if not isinstance(arg, str) or not arg.strip():
        raise ValueError(f"profile list must be a non-empty string, got {arg!r}")
    profiles: list[Profile] = []
    by_name: dict[str, Profile] = {}
    for entry in _split_entries(arg):
        if entry.lower() == "all":
            found = [get_profile(name, duration) for name in PROFILE_NAMES]
        else:
            found = [get_profile(entry, duration)]
        for profile in found:
            seen = by_name.get(profile.name)
            if seen is None:
                by_name[profile.name] = profile
                profiles.append(profile)
            elif seen != profile:
                raise ValueError(f"in profile list {arg!r}: two different profiles are named "
                                 f"{profile.name!r}")
    return profiles
