"""One time history of the muscle model's outputs, and its column schema (defined once).

Every producer of a history (the FE runner, the reduced model) returns a :class:`History`,
and every consumer (the results loader, the error measures, the report, the CLI) reads one.
Its columns, in file order (``timeseries.csv``), are :data:`COLUMNS`: ``t``, ``activation``,
``force`` and ``<RoI>_<q>`` for each RoI of :data:`ROI_NAMES` and quantity of
:data:`QUANTITIES` (definitions: ``fullfe/MODEL.md``, "Outputs").
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROI_NAMES: tuple[str, ...] = ("A", "B", "C", "D", "E")
"""The regions of interest (their positions: ``[roi]`` in the configuration)."""
QUANTITIES: tuple[str, ...] = ("p", "p_hyd", "e1", "e3", "gmax", "evol", "stretch")
"""Pressure, hydrostatic pressure, principal strains, max shear, volumetric strain, stretch."""
LINE_NAMES: tuple[str, ...] = ("L1", "L2", "L_long", "L_short")
"""The lines of the distributions (their ends: ``[lines]`` in the configuration)."""


def roi_column(roi: str, q: str) -> str:
    """The column name of quantity ``q`` at RoI ``roi``: ``'<roi>_<q>'``."""
    return f"{roi}_{q}"


ROI_COLUMNS: tuple[str, ...] = tuple(roi_column(r, q) for r in ROI_NAMES for q in QUANTITIES)
COLUMNS: tuple[str, ...] = ("t", "activation", "force", *ROI_COLUMNS)


@dataclass(frozen=True, eq=False)
class History(Mapping):
    """Force and RoI outputs of one activation history on its time grid.

    A read-only mapping of column name (:data:`COLUMNS`) to an (nt,) array, so that
    ``h["force"]``, ``h["D_p"]`` and ``h["t"]`` all work, plus the attributes ``times``,
    ``activation``, ``force`` and ``roi`` (``'<RoI>_<q>'`` -> array).

    Values may be non-finite where a reduced solve did not converge; the times must be
    finite and strictly increasing.
    """

    times: np.ndarray
    activation: np.ndarray
    force: np.ndarray
    roi: Mapping[str, np.ndarray]

    def __post_init__(self):
        t = _vector(self.times, "times")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ValueError("History: times must be finite and strictly increasing")
        object.__setattr__(self, "times", t)
        for name in ("activation", "force"):
            object.__setattr__(self, name, _vector(getattr(self, name), name, t.size))
        missing = [c for c in ROI_COLUMNS if c not in self.roi]
        extra = [c for c in self.roi if c not in ROI_COLUMNS]
        if missing or extra:
            raise ValueError(f"History: RoI columns missing {missing[:5]} / unknown {extra[:5]}; "
                             f"expected {ROI_COLUMNS[0]} ... {ROI_COLUMNS[-1]}")
        object.__setattr__(self, "roi", {c: _vector(self.roi[c], c, t.size)
                                         for c in ROI_COLUMNS})

    def __getitem__(self, column: str) -> np.ndarray:
        if column == "t":
            return self.times
        if column in ("activation", "force"):
            return getattr(self, column)
        try:
            return self.roi[column]
        except KeyError:
            raise KeyError(f"no column {column!r}; columns: t, activation, force, "
                           f"<RoI>_<q> with RoI in {ROI_NAMES} and q in {QUANTITIES}") from None

    def __iter__(self) -> Iterator[str]:
        return iter(COLUMNS)

    def __len__(self) -> int:
        return len(COLUMNS)

    def series(self, q: str, roi: str | None = None) -> np.ndarray:
        """``force`` / ``activation`` (``roi`` ignored), or quantity ``q`` at ``roi``."""
        if q in ("force", "activation"):
            return getattr(self, q)
        if roi is None:
            raise ValueError(f"quantity {q!r} needs a RoI (one of {', '.join(ROI_NAMES)})")
        return self[roi_column(roi, q)]

    @classmethod
    def from_columns(cls, columns: Mapping[str, np.ndarray]) -> History:
        """From a mapping with (at least) every column of :data:`COLUMNS`."""
        missing = [c for c in COLUMNS if c not in columns]
        if missing:
            raise ValueError(f"lacks column(s) {', '.join(missing[:8])}"
                             + (" ..." if len(missing) > 8 else ""))
        return cls(columns["t"], columns["activation"], columns["force"],
                   {c: columns[c] for c in ROI_COLUMNS})

    @classmethod
    def from_csv(cls, path: str | Path) -> History:
        """Read a ``timeseries.csv`` (what :meth:`to_csv` writes); a clear error naming the
        file for a missing, unreadable or malformed one."""
        from fullfe.base.io import numeric_columns, read_csv

        header, rows = read_csv(path)
        try:
            return cls.from_columns(numeric_columns(path, header, rows, COLUMNS))
        except ValueError as err:
            raise ValueError(f"'{path}': {err}") from None

    def to_csv(self, path: str | Path) -> Path:
        """Write the columns of :data:`COLUMNS` as CSV, atomically."""
        from fullfe.base.io import write_csv

        data = np.column_stack([self[c] for c in COLUMNS])
        write_csv(Path(path), COLUMNS, data.tolist())
        return Path(path)

    def to_pandas(self):
        """A ``pandas.DataFrame`` of the columns (needs pandas, which is optional)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("History.to_pandas needs pandas: pip install pandas") from None
        return pd.DataFrame({c: self[c] for c in COLUMNS})


def _vector(x, name: str, n: int | None = None) -> np.ndarray:
    v = np.array(x, dtype=float)  # a copy: a History does not share its arrays
    if v.ndim != 1 or (n is not None and v.size != n):
        raise ValueError(f"History: {name} must be 1-D with {n or 'nt'} values, got shape "
                         f"{v.shape}")
    v.setflags(write=False)
    return v
