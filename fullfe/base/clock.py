"""Wall time by phase: where a long job's time goes (``pennate reproduce`` prints it and
writes ``report/timings.csv``).

A phase is a name; :func:`phase` adds the wall time of its block to the name's total in
this process. Phases do not nest: a caller times the leaves (the greedy's screenings, its FE
runs, its fits), and what no phase covers shows up as the job's remainder.
"""

from __future__ import annotations

import time
from contextlib import contextmanager

_TOTALS: dict[str, float] = {}


@contextmanager
def phase(name: str):
    """Add this block's wall time to ``name``'s total."""
    t0 = time.perf_counter()
    try:
        yield
    finally:
        _TOTALS[name] = _TOTALS.get(name, 0.0) + time.perf_counter() - t0


def reset() -> None:
    """Forget every phase (a new job in this process)."""
    _TOTALS.clear()


def table(total_s: float) -> list[tuple[str, float, float]]:
    """``(phase, seconds, share of total_s)`` of every phase, then the remainder."""
    rows = [(name, s, s / total_s) for name, s in _TOTALS.items()]
    rest = total_s - sum(_TOTALS.values())
    return rows + [("everything else", rest, rest / total_s)]
