"""Load the outputs of a run (full FE or reduced model) into plain numpy structures.

Layout read (written by ``pennate fe``): ``<out>/<source>/<profile>/timeseries.csv`` (a
:class:`~fullfe.muscle.history.History`), ``lines.csv`` (long format ``t, line, distance, <q>...``)
and ``meta.json``. A reduced-model prediction writes the same ``timeseries.csv``; its
``lines.csv`` and ``meta.json`` are optional. Every missing or corrupt file is a
:class:`ValueError` that names the file.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from fullfe.base.io import numeric_columns, read_csv
from fullfe.muscle.history import LINE_NAMES, QUANTITIES, History
from fullfe.muscle.profiles import PROFILE_NAMES, table4_family

SOURCES = ("fe", "rom")


@dataclass(frozen=True)
class Lines:
    """Values along the four lines at every output time.

    ``distance[line]`` (n_points,) in cm (reference configuration, from the x = 0 end);
    ``values[(line, q)]`` (n_times, n_points).
    """

    t: np.ndarray
    distance: dict[str, np.ndarray]
    values: dict[tuple[str, str], np.ndarray]

    def nearest_index(self, time: float) -> int:
        """Index of the output time nearest ``time``."""
        return int(np.argmin(np.abs(self.t - time)))

    def at(self, line: str, q: str, time: float) -> tuple[np.ndarray, np.ndarray, float]:
        """(distance, values, actual time) of ``q`` along ``line`` at the time nearest ``time``."""
        k = self.nearest_index(time)
        return self.distance[line], self.values[(line, q)][k], float(self.t[k])


@dataclass(frozen=True, eq=False)
class Result:
    """One profile's outputs: its :class:`~fullfe.muscle.history.History`, its metadata and (loaded
    on first use) the lines."""

    name: str
    source: str
    history: History
    meta: dict = field(default_factory=dict)
    lines_loader: Callable[[], Lines] | None = field(default=None, repr=False)

    @property
    def t(self) -> np.ndarray:
        return self.history.times

    @property
    def activation(self) -> np.ndarray:
        return self.history.activation

    @property
    def force(self) -> np.ndarray:
        return self.history.force

    @cached_property
    def lines(self) -> Lines:
        """The line distributions (read from ``lines.csv`` the first time they are asked for)."""
        if self.lines_loader is None:
            raise ValueError(f"{self.source} result {self.name!r} has no line data")
        return self.lines_loader()

    @property
    def family(self) -> str:
        """``'linear'``, ``'NL5'``, ``'NL10'`` (or ``'other'``), from the profile name."""
        return table4_family(self.name)

    @property
    def A0(self) -> float:
        """Peak activation: from ``meta.json`` if present, else the largest activation."""
        prof = self.meta.get("profile", {})
        if isinstance(prof, dict) and isinstance(prof.get("A0"), int | float):
            return float(prof["A0"])
        return float(np.max(self.activation))

    def series(self, q: str, roi: str | None = None) -> np.ndarray:
        """``force`` / ``activation`` (roi ignored) or the RoI series of ``q``."""
        return self.history.series(q, roi)


def read_lines(path: Path) -> Lines:
    """A long-format ``lines.csv`` as :class:`Lines`."""
    path = Path(path)
    header, rows = read_csv(path)
    if "line" not in header:
        raise ValueError(f"'{path}' lacks column line")
    li = header.index("line")
    names = np.array([r[li] if li < len(r) else "" for r in rows])
    cols = numeric_columns(path, header, rows, ["t", "distance", *QUANTITIES])
    times = np.unique(cols["t"])
    distance, values = {}, {}
    for line in LINE_NAMES:
        sel = names == line
        if not sel.any():
            raise ValueError(f"'{path}' has no rows for line {line}")
        n_pts = int(sel.sum()) // times.size
        if n_pts * times.size != int(sel.sum()):
            raise ValueError(f"'{path}': line {line} does not have the same points at every time")
        order = np.lexsort((cols["distance"][sel], cols["t"][sel]))
        distance[line] = cols["distance"][sel][order][:n_pts]
        for q in QUANTITIES:
            values[(line, q)] = cols[q][sel][order].reshape(times.size, n_pts)
    return Lines(times, distance, values)


def _read_meta(path: Path, required: bool) -> dict:
    if not path.is_file():
        if required:
            raise ValueError(f"missing output file '{path}' (an interrupted run?)")
        return {}
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"'{path}' is not valid JSON: {err}") from err
    if not isinstance(meta, dict):
        raise ValueError(f"'{path}' must hold a JSON object")
    return meta


def load_result(folder: Path, source: str = "fe", name: str | None = None) -> Result:
    """The :class:`Result` in ``folder`` (one profile's output folder).

    For ``source='fe'`` ``meta.json`` is required; for ``'rom'`` only ``timeseries.csv`` is.
    """
    if source not in SOURCES:
        raise ValueError(f"source must be one of {', '.join(SOURCES)}, got {source!r}")
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"result folder '{folder}' does not exist")
    meta = _read_meta(folder / "meta.json", required=source == "fe")
    history = History.from_csv(folder / "timeseries.csv")
    lines_path = folder / "lines.csv"
    loader = (lambda: read_lines(lines_path)) if lines_path.is_file() else None
    if name is None:
        prof = meta.get("profile", {})
        name = prof.get("name", folder.name) if isinstance(prof, dict) else folder.name
    return Result(str(name), source, history, meta, loader)


def load_folder(base: Path, source: str) -> dict[str, Result]:
    """Every profile folder with a ``timeseries.csv`` under ``base`` (none: {}), Table-4
    profiles first in their order, then the others by name. A contraction with a length
    history (``<profile>+<length>/``, ``meta.json`` with a ``length``) is not an isometric
    result of its profile and is left out: it would take the isometric one's name."""
    base = Path(base)
    if not base.is_dir():
        return {}
    folders = [p for p in base.iterdir()
               if p.is_dir() and not p.name.startswith(".") and (p / "timeseries.csv").is_file()]
    rank = {n: i for i, n in enumerate(PROFILE_NAMES)}
    folders.sort(key=lambda p: (rank.get(p.name, math.inf), p.name))
    results = (load_result(p, source) for p in folders)
    return {r.name: r for r in results if "length" not in r.meta}


def load_all(out: Path, source: str = "fe") -> dict[str, Result]:
    """Every profile under ``<out>/<source>/`` (:func:`load_folder`); an error when there is
    none."""
    base = Path(out) / source
    if not base.is_dir():
        raise ValueError(f"no '{source}' results: folder '{base}' does not exist")
    results = load_folder(base, source)
    if not results:
        raise ValueError(f"no profile folders with a timeseries.csv under '{base}'")
    return results
