"""Full-model snapshots for training and testing the reduced model."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fullfe.io import read_columns, read_json
from fullfe.model import MuscleModel
from fullfe.profiles import get_profile
from fullfe.run import TIMESERIES_COLUMNS, run_profile

TRAINING_PROFILES = ("L_A0.1", "L_A1.0", "NL5_A0.5", "NL10_A0.1", "NL10_A1.0", "NL10_A0.5")
"""Default training set: both ends of A0, the three families (MODEL.md's coarse study)."""

HELD_OUT_PROFILE = "NL10_A0.3"


@dataclass
class Snapshots:
    """One full-model history: ``u`` (nt, n_nodes, 2) and the outputs by column name."""

    name: str
    times: np.ndarray
    activation: np.ndarray
    u: np.ndarray
    series: dict = field(default_factory=dict)  # 'force', '<RoI>_<quantity>' -> (nt,)
    wall_s: float = float("nan")

    @property
    def force(self) -> np.ndarray:
        return self.series["force"]


def fe_snapshots(fom: MuscleModel, profile) -> Snapshots:
    """Run the full model on ``profile`` (a name, spec or :class:`Profile`)."""
    T = float(fom.cfg["time"]["duration"])
    prof = get_profile(profile, duration=T) if isinstance(profile, str) else profile
    rec: dict = {}
    summary = run_profile(fom, prof, recorder=rec)
    rows = np.asarray(rec["recorder"].rows, dtype=float)
    series = {c: rows[:, i] for i, c in enumerate(TIMESERIES_COLUMNS) if c not in ("t",)}
    return Snapshots(prof.name, rows[:, 0], rows[:, 1], rec["solution"].u, series,
                     summary["wall_s"])


def load_snapshots(folder: str | Path) -> Snapshots:
    """A full-model run written by ``run_profile(..., out=DIR)``: ``DIR/fe/<profile>``
    (``snapshots.npz`` at full precision; the RoI series from ``timeseries.csv``)."""
    folder = Path(folder)
    if not (folder / "snapshots.npz").is_file():
        raise ValueError(f"'{folder}' holds no snapshots.npz (run the full model with out=...)")
    with np.load(folder / "snapshots.npz", allow_pickle=False) as f:
        times, activation, u, force = f["times"], f["activation"], f["u"], f["force"]
    series = {c: v for c, v in read_columns(folder / "timeseries.csv").items() if c != "t"}
    series["force"] = force
    wall = (read_json(folder / "meta.json") or {}).get("wall_s", np.nan)
    return Snapshots(folder.name, times, activation, u, series, float(wall))


def snapshot_matrix(snaps: list[Snapshots], free: np.ndarray, normalize: bool = False):
    """Free-dof displacements of every history as columns (n_free, sum of nt).

    ``normalize``: scale every non-zero column to unit norm, so that small contractions
    weigh as much in the POD as large ones (on the 212-element model, 20 modes: RoI pressure
    error 9.5% -> 2.6% on ``NL10_A0.3``, force 1.1% -> 1.0%).
    """
    U = np.concatenate([s.u.reshape(s.u.shape[0], -1)[:, free].T for s in snaps], axis=1)
    if normalize:
        n = np.linalg.norm(U, axis=0)
        U = U[:, n > 0] / n[n > 0]
    return U
