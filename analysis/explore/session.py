"""The explorer's server-side state: the reduced model, kept warm, and its answers.

One :class:`Session` per app. It loads the reduced model once, solves under a lock (the
model's compiled solve is shared by the server's threads), keeps the last solutions by the
hash of their profile, and computes a solution's element fields (for the belly map) only
when they are first asked for. A contraction with a length history is answered by the
reduced model of length histories where there is one beside the main model
(``rom/lengths/rom.npz``, :mod:`rom.training.lengths`) and it trusts its answer; else by the
FE's (:mod:`analysis.explore.verify`), which, once it ran, is kept by the hash of both
histories (:class:`FEAnswer`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analysis.explore.verify import VerifyJob
from fullfe.base.layout import rom_file
from fullfe.muscle.history import History
from fullfe.muscle.lengths import LengthHistory, reference_length
from fullfe.muscle.profiles import Profile
from fullfe.runs.run import length_columns, profile_hash
from rom.query import envelope_warnings
from rom.reduced.fields import element_fields
from rom.reduced.model import ReducedModel, ReducedSolution
from rom.reduction.io import load_rom, read_meta

log = logging.getLogger(__name__)
MAP_QUANTITIES = ("p", "e1")


@dataclass(eq=False)
class Entry:
    """One profile's reduced solution, its envelope warnings and (once asked) its fields."""

    key: str
    profile: Profile
    solution: ReducedSolution
    warnings: list[str]
    solve_s: float  # the session's solve, activation sampling and checks included
    fields: dict[str, np.ndarray] | None = field(default=None, repr=False)
    u: np.ndarray | None = field(default=None, repr=False)
    length: LengthHistory | None = None  # the grip's history (None: isometric)
    model: ReducedModel | None = field(default=None, repr=False)  # None: the session's

    def length_columns(self, fom) -> dict[str, list[float]] | None:
        """``length.csv``'s columns of a reduced answer under a length history (None:
        isometric)."""
        if self.length is None:
            return None
        h = self.solution.history
        header, cols = length_columns(h.times, self.length(h.times),
                                      reference_length(fom.geometry), h)
        return dict(zip(header, (c.tolist() for c in cols), strict=True))


@dataclass(eq=False)
class FEAnswer:
    """The FE's answer to a contraction with a length history: its history and
    ``length.csv``'s columns."""

    key: str
    profile: Profile
    length: LengthHistory
    history: History
    length_columns: dict[str, list[float]]
    took_s: float  # the FE's wall time, start to answer


class Session:
    """The reduced model of an app, its cache of solutions and the FE verification job."""

    def __init__(self, rom: ReducedModel, meta: dict | None = None, cache_size: int = 64,
                 lengths: ReducedModel | None = None):
        self.rom, self.meta = rom, dict(meta or {})
        self.lengths = lengths  # the reduced model of length histories, if there is one
        self.fom = rom.reductor.fom
        self.duration = float(rom.times[-1] - rom.times[0])
        self.lock = threading.Lock()  # around solves: one compiled solve, many threads
        self.fields_lock = threading.Lock()  # a map does not hold up the next solve
        self.verify_lock = threading.Lock()  # one FE verification at a time
        self.cache: OrderedDict[str, Entry] = OrderedDict()
        self.cache_size = cache_size
        self.job: VerifyJob | None = None
        self.fe_answers: OrderedDict[str, FEAnswer] = OrderedDict()
        self.field_solves = 0  # how many times fields were computed (the cache's check)

    @classmethod
    def from_file(cls, path: str | Path) -> Session:
        """The session of a ROM file (or an output folder with ``rom/rom.npz``)."""
        path = Path(path)
        rom = load_rom(path)
        main = rom_file(path) if path.is_dir() else path
        beside = main.parent / "lengths" / main.name  # OUT/rom/lengths/rom.npz
        lengths = None
        if beside.is_file():
            lengths = load_rom(beside)
            log.info(f"explore: length histories are answered by {beside} where it trusts "
                     f"its answer")
        return cls(rom, read_meta(main), lengths=lengths)

    @staticmethod
    def key(profile: Profile) -> str:
        """The cache key of a profile (a hash of everything that defines it)."""
        return profile_hash(profile)

    def solve(self, profile: Profile) -> Entry:
        """The (cached) reduced solution of ``profile``."""
        return self._cached(self.key(profile), profile, self.rom, self.meta)

    def solve_length(self, profile: Profile, length: LengthHistory) -> Entry | None:
        """The (cached) answer of the reduced model of length histories to ``profile`` under
        ``length`` (None without that model)."""
        if self.lengths is None:
            return None
        return self._cached(self.length_key(profile, length), profile, self.lengths,
                            {"envelope": self.lengths.reductor.envelope}, length)

    def _cached(self, key: str, profile: Profile, model: ReducedModel, meta: dict,
                length: LengthHistory | None = None) -> Entry:
        """The cache's entry of ``key``, solved by ``model`` on first use (one solve at a
        time: the compiled solve is shared); the oldest entries beyond :attr:`cache_size`
        are dropped."""
        with self.lock:
            if key in self.cache:
                self.cache.move_to_end(key)
                return self.cache[key]
            t0 = time.perf_counter()
            sol = model.solve(profile) if length is None else model.solve(profile, length=length)
            entry = Entry(key, profile, sol, envelope_warnings(profile, meta, model.times),
                          time.perf_counter() - t0, length=length,
                          model=None if model is self.rom else model)
            self.cache[key] = entry
            while len(self.cache) > self.cache_size:
                self.cache.popitem(last=False)
        return entry

    def entry(self, key: str | None) -> Entry | None:
        """The cached entry of ``key``, if it is still cached."""
        return self.cache.get(key) if key else None

    @staticmethod
    def length_key(profile: Profile, length: LengthHistory) -> str:
        """The key of a contraction with a length history: both histories' hashes."""
        return f"{profile_hash(profile)}+{profile_hash(length)}"

    def fe_answer(self, key: str | None) -> FEAnswer | None:
        """The FE's answer of ``key`` (:meth:`length_key`), if it ran and is still kept."""
        return self.fe_answers.get(key) if key else None

    def keep_fe_answer(self, answer: FEAnswer) -> None:
        """Keep an FE answer (the last :attr:`cache_size` of them)."""
        self.fe_answers[answer.key] = answer
        while len(self.fe_answers) > self.cache_size:
            self.fe_answers.popitem(last=False)

    def history(self, key: str | None) -> History | None:
        """The history of ``key``: the reduced solution's, or the FE answer's."""
        entry, fe = self.entry(key), self.fe_answer(key)
        return entry.solution.history if entry else (fe.history if fe else None)

    def fields(self, entry: Entry) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Nodal displacements (nt, n_nodes, 2) and belly element fields ``p``, ``e1``
        (nt, n_elements) of ``entry``, computed on first use."""
        with self.fields_lock:
            if entry.fields is None:
                t0 = time.perf_counter()
                sol = entry.solution
                red = (entry.model or self.rom).reductor
                u = red.reconstruct(sol.q, None if entry.length is None else
                                    entry.length(sol.history.times))
                entry.fields = element_fields(self.fom, u, sol.history.activation,
                                              sol.history.times, MAP_QUANTITIES, "belly")
                entry.u = u
                self.field_solves += 1
                log.info(f"explore: belly fields of {entry.profile.name} in "
                         f"{1e3 * (time.perf_counter() - t0):.0f} ms")
        return entry.u, entry.fields

    def close(self) -> None:
        """Stop a running FE verification."""
        if self.job is not None:
            self.job.stop()
            self.job = None
