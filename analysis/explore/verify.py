"""Verify with the FE: the full model on one history, in a background process.

JAX is not fork-safe, so the process is started with the ``spawn`` method. It reports its
progress in a small JSON file (``progress.json``: state, step, steps, error), written
atomically after each step, and leaves the FE history as ``timeseries.csv`` in the same
folder (with a length history, its ``length.csv`` too); the app polls the file. One job at
a time: starting another stops the last.
"""

from __future__ import annotations

import logging
import multiprocessing
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from fullfe.base.io import numeric_columns, read_csv, read_json, write_json
from fullfe.muscle.history import History
from fullfe.muscle.lengths import LengthHistory
from fullfe.muscle.profiles import Profile

log = logging.getLogger(__name__)


def _worker(cfg: dict, profile: Profile, folder: str, length: LengthHistory | None = None
            ) -> None:
    """The background process: build the model, run the profile (under ``length``: None,
    isometric), write the history."""
    from fullfe import enable_compilation_cache
    from fullfe.base.io import write_columns
    from fullfe.muscle.model import build_model
    from fullfe.runs.run import run_profile

    status = Path(folder) / "progress.json"
    try:
        enable_compilation_cache()
        model = build_model(cfg)
        n = int(model.times().size - 1)
        write_json(status, {"state": "running", "step": 0, "steps": n})
        rec: dict = {}
        run_profile(model, profile, recorder=rec, length=length, progress=lambda k, n: write_json(
            status, {"state": "running", "step": int(k), "steps": int(n)}))
        if length is not None and not length.isometric:
            write_columns(Path(folder) / "length.csv", *rec["recorder"].length_columns())
        rec["history"].to_csv(Path(folder) / "timeseries.csv")
        write_json(status, {"state": "done", "step": n, "steps": n})
    except Exception as err:  # reported to the page, not raised into nowhere
        write_json(status, {"state": "failed", "error": f"{type(err).__name__}: {err}"})


@dataclass
class VerifyJob:
    """A running (or finished) FE verification of the history ``key``."""

    key: str
    profile: Profile
    folder: Path
    process: multiprocessing.process.BaseProcess
    started: float = field(default_factory=time.perf_counter)
    length: LengthHistory | None = None  # None: isometric

    def status(self) -> dict:
        """``{"state": "starting" | "running" | "done" | "failed", "step", "steps",
        "error"}``; a process that died without a word is ``failed``."""
        st = read_json(self.folder / "progress.json") or {"state": "starting"}
        if st["state"] in ("starting", "running") and not self.process.is_alive():
            st = read_json(self.folder / "progress.json") or {}
            if st.get("state") not in ("done", "failed"):
                st = {"state": "failed",
                      "error": f"the FE process ended with exit code {self.process.exitcode}"}
        return st

    def history(self) -> History:
        """The FE's history (once ``done``)."""
        return History.from_csv(self.folder / "timeseries.csv")

    def length_columns(self) -> dict[str, list[float]] | None:
        """``length.csv``'s columns (t, dL, mtc_length, ...) once ``done``; None when the
        contraction is isometric."""
        path = self.folder / "length.csv"
        if self.length is None or self.length.isometric or not path.is_file():
            return None
        header, rows = read_csv(path)
        return {c: v.tolist() for c, v in numeric_columns(path, header, rows, header).items()}

    def stop(self) -> None:
        """End the process (if running) and remove its folder."""
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(5)
        shutil.rmtree(self.folder, ignore_errors=True)


def start_verify(cfg: dict, profile: Profile, key: str,
                 length: LengthHistory | None = None) -> VerifyJob:
    """Start the FE on ``profile`` (under ``length``; None: isometric) with configuration
    ``cfg`` in a spawned process."""
    folder = Path(tempfile.mkdtemp(prefix="pennate-verify-"))
    ctx = multiprocessing.get_context("spawn")
    proc = ctx.Process(target=_worker, args=(cfg, profile, str(folder), length), daemon=True,
                       name=f"pennate-verify-{profile.name}")
    proc.start()
    log.info(f"explore: FE of {profile.name} started (pid {proc.pid})")
    return VerifyJob(key, profile, folder, proc, length=length)
