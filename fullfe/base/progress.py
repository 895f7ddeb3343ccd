"""Progress of long work: a bar with an ETA on a terminal, plain log lines elsewhere.

Long work (the sweep, training, cross-validation, benchmarks, the report's figures) reports
through one :class:`Progress`: on a terminal a ``tqdm`` bar on stderr, with the messages
printed above it; when stderr is not a terminal (a log file, CI), one log line per item with
the count, the elapsed time and the ETA. Messages go through :mod:`logging` either way.
"""

from __future__ import annotations

import logging
import sys
import time

log = logging.getLogger("pennate")


class Progress:
    """``with Progress(n, "FE sweep") as bar: ... bar.advance("NL5_A0.3 done")``."""

    def __init__(self, total: int, desc: str, logger: logging.Logger | None = None,
                 unit: str = "it", bar: bool | None = None):
        self.total, self.desc, self.unit = int(total), desc, unit
        self.log = logger or log
        self.done, self.t0 = 0, time.perf_counter()
        use_bar = sys.stderr.isatty() if bar is None else bar
        self._bar = None
        if use_bar and self.total > 0:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=desc, unit=unit, file=sys.stderr,
                             leave=False, dynamic_ncols=True)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def eta(self) -> float:
        """Seconds left at the mean pace so far (inf before the first item)."""
        if not self.done:
            return float("inf")
        return self.elapsed() / self.done * (self.total - self.done)

    def advance(self, message: str = "", n: int = 1) -> None:
        """Count ``n`` items done and report ``message`` (above the bar, or as a log line)."""
        self.done += n
        if self._bar is not None:
            if message:
                self._bar.write(f"{self.desc}: {message}", file=sys.stderr)
            self._bar.update(n)
            return
        eta = self.eta()
        left = f", ETA {eta:.0f} s" if self.done < self.total and eta < float("inf") else ""
        self.log.info(f"{self.desc} [{self.done}/{self.total}] {message}".rstrip()
                      + f"  ({self.elapsed():.0f} s elapsed{left})")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
