"""Full-model snapshots for training and testing the reduced model."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fullfe.base.io import numeric_columns, read_csv, read_json
from fullfe.muscle.history import History
from fullfe.muscle.model import MuscleModel
from fullfe.muscle.profiles import get_profile
from fullfe.runs.run import run_profile


@dataclass
class Snapshots:
    """One full-model history: displacements ``u`` (nt, n_nodes, 2) and its outputs."""

    name: str
    u: np.ndarray
    history: History
    wall_s: float = float("nan")
    length: np.ndarray | None = None  # the grip's ΔL (cm) at the times; None: isometric

    @property
    def times(self) -> np.ndarray:
        return self.history.times

    @property
    def activation(self) -> np.ndarray:
        return self.history.activation


def fe_snapshots(fom: MuscleModel, profile) -> Snapshots:
    """Run the full model on ``profile`` (a name, spec or :class:`Profile`)."""
    T = float(fom.cfg["time"]["duration"])
    prof = get_profile(profile, duration=T) if isinstance(profile, str) else profile
    rec: dict = {}
    summary = run_profile(fom, prof, recorder=rec)
    return Snapshots(prof.name, rec["solution"].u, rec["history"], summary["wall_s"])


def grip(fom: MuscleModel, u: np.ndarray) -> np.ndarray:
    """The grip's ΔL (cm) of displacements ``u`` (nt, n_nodes, 2): the top edge's u_y."""
    return np.asarray(u)[:, fom.problem.boundary_nodes("top")[0], 1]


def load_snapshots(folder: str | Path) -> Snapshots:
    """A full-model run written by ``run_profile(..., out=DIR)``: ``DIR/fe/<profile>``
    (``snapshots.npz`` at full precision; the RoI series from ``timeseries.csv``)."""
    folder = Path(folder)
    if not (folder / "snapshots.npz").is_file():
        raise ValueError(f"'{folder}' holds no snapshots.npz (run the full model with out=...)")
    with np.load(folder / "snapshots.npz", allow_pickle=False) as f:
        times, activation, u, force = f["times"], f["activation"], f["u"], f["force"]
    csv = History.from_csv(folder / "timeseries.csv")
    history = History(times, activation, force, csv.roi)
    meta = read_json(folder / "meta.json") or {}
    length = None
    if (folder / "length.csv").is_file():  # a contraction under a length history
        path = folder / "length.csv"
        length = numeric_columns(path, *read_csv(path), ["dL"])["dL"]
    return Snapshots(folder.name, u, history, float(meta.get("wall_s", np.nan)), length)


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
