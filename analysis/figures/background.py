"""The paper's figures drawn in a background process while the main job goes on.

They need the FE results alone, so ``pennate reproduce`` starts them as soon as its FE sweep
is done and collects them after the reduced model: the training's one- and two-thread phases
(NNLS, screenings, the loop of a solve) leave a core idle for part of the time, and a figure
takes that core instead of a place in the queue at the end. The process runs at the lowest
priority (``nice`` :data:`NICENESS`), so it takes idle time and not the training's; it is
stopped (``SIGSTOP``) while the FE and the reduced model are timed against each other, so
that the speed-up the report prints is measured on a quiet machine. It ends with the job:
when the job closes it, fails, or is killed (it watches its parent). Figures are written
atomically: a process ended mid-figure leaves the older file or none.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import threading
import time
import traceback
from pathlib import Path

NICENESS = 19
"""How far below the main job the figure process runs (19: the lowest priority)."""

WATCH_S = 0.2
"""How often the process looks whether the main job is still there."""

GRACE_S = 10.0
"""How long :meth:`BackgroundFigures.close` waits for the process to unwind before it kills it."""


def _run(source: str, cfg: dict, outdir: str, numbers, conn) -> None:
    """In the background process: the paper's figures ``numbers`` (None: all) of the FE
    results under ``source``."""
    signal.signal(signal.SIGTERM, _stop)  # unwinds: a figure being written is removed
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main job's: it ends this one
    threading.Thread(target=_watch, args=(os.getppid(),), daemon=True).start()
    try:
        from analysis.figures.paper import NUMBERS, all_figures
        from analysis.findings.results import load_all
        from fullfe.muscle.model import build_model

        paths = all_figures(load_all(Path(source), "fe"), build_model(cfg), Path(outdir),
                            numbers=NUMBERS if numbers is None else numbers, bar=False)
        conn.send(("ok", [str(p) for p in paths]))
    except Exception:  # noqa: BLE001 - every failure goes back to the main job
        conn.send(("error", traceback.format_exc()))
    finally:
        conn.close()


def _stop(*_) -> None:
    raise SystemExit(1)


def _watch(parent: int) -> None:
    """End this process as ``SIGTERM`` does once the main job is gone (killed, it closed
    nothing): a resumed job does not share its folder with an orphan still drawing."""
    while os.getppid() == parent:
        time.sleep(WATCH_S)
    os.kill(os.getpid(), signal.SIGTERM)


class BackgroundFigures:
    """``paper = BackgroundFigures(out, cfg, dest)``; later ``paper.result()`` (the paths,
    waiting for them), and ``paper.close()`` in a ``finally`` (ends a process still
    drawing: a job that failed or was interrupted does not wait for its figures)."""

    def __init__(self, source: Path, cfg: dict, outdir: Path, numbers=None):
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_run, name="pennate-figures", daemon=True,
                                 args=(str(source), cfg, str(outdir), numbers, child))
        self._proc.start()
        child.close()
        with contextlib.suppress(OSError, AttributeError):  # lowest priority from its start
            os.setpriority(os.PRIO_PROCESS, self._proc.pid, NICENESS)  # (where there is one)

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    def result(self) -> list[Path]:
        """The figures' paths, once the process is done; its error, raised here, if it failed."""
        try:
            status, value = self._conn.recv()
        except EOFError:  # died without a word: killed, or out of memory
            self._proc.join()
            raise RuntimeError(f"the figure process ended with exit code "
                               f"{self._proc.exitcode} before its figures were done") from None
        self._proc.join()
        if status != "ok":
            raise RuntimeError(f"drawing the paper's figures failed:\n{value}")
        return [Path(p) for p in value]

    @contextlib.contextmanager
    def paused(self):
        """The process stopped while the block runs (where the platform can stop one)."""
        stop = getattr(signal, "SIGSTOP", None)
        alive = stop is not None and self._proc.is_alive()
        if alive:
            os.kill(self._proc.pid, stop)
        try:
            yield
        finally:
            if alive:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(self._proc.pid, signal.SIGCONT)

    def close(self) -> None:
        """End the process if it is still drawing (``SIGTERM``, which removes a figure
        being written; ``SIGKILL`` after :data:`GRACE_S`); release the pipe."""
        if self._proc.is_alive():
            with contextlib.suppress(ProcessLookupError, AttributeError):
                os.kill(self._proc.pid, signal.SIGCONT)  # a stopped one cannot unwind
            self._proc.terminate()
            self._proc.join(GRACE_S)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join()
        self._conn.close()
