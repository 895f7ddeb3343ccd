"""Measured RoI series (what ``pennate infer`` reads) and their noise.

A data file is CSV with a column ``t`` (s) and any of the ``<RoI>_<q>`` columns of
:data:`~fullfe.muscle.history.ROI_COLUMNS` (e.g. ``D_e1,E_e1`` for MRI strains, ``A_p`` for a
pressure catheter), on any time grid inside the model's [0, T]. Each value is checked before
anything runs: an unknown column, a NaN, a time outside [0, T] or a grid with fewer than
:data:`MIN_SAMPLES` samples is a clear error naming it.

The noise is a standard deviation per kind of quantity (:data:`KINDS`: ``strain`` for the
strains and the stretch, ``p`` for the pressures, N/cm²) or per column, written as a spec
``strain=0.002,p=0.1`` or ``D_e1=0.003``; ``auto`` estimates it from the fit's residuals.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fullfe.muscle.history import QUANTITIES, ROI_COLUMNS, History

MIN_SAMPLES = 5
"""Fewest samples of a data file: below it no smooth history is determined."""

KINDS = {"p": "p", "p_hyd": "p", "e1": "strain", "e3": "strain", "gmax": "strain",
         "evol": "strain", "stretch": "strain"}
"""The noise kind of each quantity of :data:`~fullfe.muscle.history.QUANTITIES`."""

NOMINAL_NOISE = {"strain": 0.002, "p": 0.1}
"""The standard deviations that weight the fit when the noise is estimated (``auto``): an MRI
strain's and a pressure catheter's (N/cm²) typical errors."""


def kind(column: str) -> str:
    """``'strain'`` or ``'p'``: the noise kind of a ``<RoI>_<q>`` column."""
    return KINDS[column.split("_", 1)[1]]


@dataclass(frozen=True)
class Measurements:
    """Measured series: ``times`` (n,) in [0, T], ``columns`` (c names of
    :data:`~fullfe.muscle.history.ROI_COLUMNS`) and ``values`` (n, c), all finite."""

    times: np.ndarray
    columns: tuple[str, ...]
    values: np.ndarray
    name: str = "data"

    def __post_init__(self):
        check(self.times, self.columns, self.values, where=self.name)

    @classmethod
    def from_csv(cls, path: str | Path, duration: float,
                 columns: tuple[str, ...] | None = None) -> Measurements:
        """Read and check a data file; ``columns``: only these (the file may hold more, e.g.
        a full ``timeseries.csv``), else every column but ``t``."""
        from fullfe.base.io import numeric_columns, read_csv, safe_name

        path = Path(path)
        header, rows = read_csv(path)
        if "t" not in header:
            raise ValueError(f"'{path}' has no column 't' (the measurement times, s)")
        names = tuple(columns) if columns else tuple(h for h in header if h != "t")
        if not columns:
            _known(names, str(path))
        data = numeric_columns(path, header, rows, ("t", *names))
        m = cls(data["t"], names, np.column_stack([data[c] for c in names]),
                safe_name(path.stem, "data"))
        m.within(duration)
        return m

    @classmethod
    def from_history(cls, h: History, columns, name: str = "data", every: int = 1,
                     noise: dict[str, float] | None = None,
                     rng: np.random.Generator | None = None) -> Measurements:
        """The ``columns`` of a history (every ``every``-th sample), with Gaussian noise of
        the standard deviations ``noise`` (by kind or column) added when given."""
        t = h.times[::every]
        y = np.column_stack([h[c][::every] for c in columns])
        if noise:
            sd = sigmas(columns, noise)
            y = y + (rng or np.random.default_rng(0)).normal(size=y.shape) * sd
        return cls(t, tuple(columns), y, name)

    def within(self, duration: float) -> None:
        """A clear error when a time lies outside the model's [0, ``duration``]."""
        bad = (self.times < -1e-12) | (self.times > duration * (1 + 1e-12))
        if np.any(bad):
            raise ValueError(f"{self.name}: time t = {self.times[bad][0]:g} s lies outside the "
                             f"model's [0, {duration:g}] s")


def _known(columns, where: str) -> None:
    unknown = [c for c in columns if c not in ROI_COLUMNS]
    if unknown:
        hint = (" ('force' and 'activation' are what is inferred: pick the measured columns "
                "with --columns)" if set(unknown) & {"force", "activation"} else "")
        raise ValueError(f"{where}: unknown column(s) {', '.join(map(repr, unknown))}; a "
                         f"measured column is <RoI>_<q> with RoI in A..E and q in "
                         f"{', '.join(QUANTITIES)}, e.g. D_e1{hint}")


def check(times, columns, values, where: str = "data") -> None:
    """Every rule of the module docstring but the time range (which needs the model)."""
    t, y = np.asarray(times, dtype=float), np.asarray(values, dtype=float)
    if not columns:
        raise ValueError(f"{where}: no measured column (give at least one <RoI>_<q>)")
    _known(columns, where)
    if len(set(columns)) != len(columns):
        raise ValueError(f"{where}: a column appears twice: {', '.join(columns)}")
    if t.ndim != 1 or y.shape != (t.size, len(columns)):
        raise ValueError(f"{where}: values must be ({t.size}, {len(columns)}), got {y.shape}")
    if t.size < MIN_SAMPLES:
        raise ValueError(f"{where}: {t.size} samples; at least {MIN_SAMPLES} are needed")
    bad = ~np.isfinite(y)
    if not np.all(np.isfinite(t)) or np.any(bad):
        i, j = np.argwhere(bad)[0] if np.any(bad) else (int(np.argmin(np.isfinite(t))), None)
        what = f"column {columns[j]!r}" if j is not None else "column 't'"
        raise ValueError(f"{where}: {what} has a missing or non-finite value at row {i + 1}")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise ValueError(f"{where}: times must increase strictly; row {k + 2} "
                         f"(t = {t[k + 1]:g}) does not")


def parse_noise(spec: str | None) -> dict[str, float] | None:
    """``'strain=0.002,p=0.1'`` (kinds or columns) -> dict; ``None``/``'auto'``: None (estimate
    from the residuals)."""
    if spec is None or spec.strip() == "auto":
        return None
    out = {}
    for item in spec.split(","):
        key, sep, val = item.partition("=")
        key = key.strip()
        if not sep or (key not in NOMINAL_NOISE and key not in ROI_COLUMNS):
            raise ValueError(f"noise item {item!r}: expected KIND=SD with KIND in "
                             f"{', '.join(NOMINAL_NOISE)} or a column such as D_e1, or 'auto'")
        try:
            sd = float(val)
        except ValueError:
            raise ValueError(f"noise item {item!r}: {val!r} is not a number") from None
        if not (np.isfinite(sd) and sd > 0):
            raise ValueError(f"noise item {item!r}: the standard deviation must be > 0")
        out[key] = sd
    return out


def sigmas(columns, noise: dict[str, float]) -> np.ndarray:
    """(c,) standard deviation of each column: its own entry, else its kind's; a clear error
    when neither is given."""
    out = []
    for c in columns:
        sd = noise.get(c, noise.get(kind(c)))
        if sd is None:
            raise ValueError(f"no noise level for column {c!r}: give {kind(c)}=SD or {c}=SD")
        out.append(sd)
    return np.asarray(out, dtype=float)
