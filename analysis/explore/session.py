"""The explorer's server-side state: the reduced model, kept warm, and its answers.

One :class:`Session` per app. It loads the reduced model once, solves under a lock (the
model's compiled solve is shared by the server's threads), keeps the last solutions by the
hash of their profile, and computes a solution's element fields (for the belly map) only
when they are first asked for. A contraction with a length history has no reduced answer:
the FE's (:mod:`analysis.explore.verify`), once it ran, is kept by the hash of both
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
from fullfe.muscle.lengths import LengthHistory
from fullfe.muscle.profiles import Profile
from fullfe.runs.run import profile_hash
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

    def __init__(self, rom: ReducedModel, meta: dict | None = None, cache_size: int = 64):
        self.rom, self.meta = rom, dict(meta or {})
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
        return cls(rom, read_meta(rom_file(path) if path.is_dir() else path))

    @staticmethod
    def key(profile: Profile) -> str:
        """The cache key of a profile (a hash of everything that defines it)."""
        return profile_hash(profile)

    def solve(self, profile: Profile) -> Entry:
        """The (cached) reduced solution of ``profile``."""
        key = self.key(profile)
        with self.lock:
            if key in self.cache:
                self.cache.move_to_end(key)
                return self.cache[key]
            t0 = time.perf_counter()
            sol = self.rom.solve(profile)
            entry = Entry(key, profile, sol, envelope_warnings(profile, self.meta, self.rom.times),
                          time.perf_counter() - t0)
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
                u = self.rom.reductor.reconstruct(sol.q)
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
