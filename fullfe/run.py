"""One isometric contraction of the muscle model: solve, sample the outputs, write the files.

Layout of ``<out>/fe/<profile>/``: ``timeseries.csv`` (t, activation, force, then
``<RoI>_<q>``), ``lines.csv`` (long format), ``snapshots.npz`` (displacements and element
fields, for the reduced model), ``fields.pvd`` + ``fields/*.vtu`` (ParaView) and ``meta.json``
(configuration hash, package version, solver statistics). The folder is assembled under a
temporary name and renamed when complete, so an interrupted run leaves nothing half-written.
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from . import __version__
from .assembly import quad_geometry
from .history import QUANTITIES, ROI_COLUMNS, ROI_NAMES, History, roi_column
from .io import read_json, write_csv, write_json, write_npz, write_pvd, write_vtu
from .model import MuscleModel
from .outputs import build_sampler, element_means, point_quantities
from .profiles import Profile
from .quasistatic import solve_quasistatic

LINE_COLUMNS = ("t", "line", "distance", *QUANTITIES)
FIELD_NAMES = ("p", "p_hyd", "evol", "e1", "e3", "gmax", "stretch")


class Recorder:
    """Collects the outputs at each converged time (the solver's callback)."""

    def __init__(self, model: MuscleModel, profile: Profile):
        self.model, self.profile = model, profile
        self.groups = model.problem.groups()
        self.belly = next(i for i, g in enumerate(self.groups) if "belly" in g.name)
        self.sampler = build_sampler(model.mesh, model.geometry, self.groups[self.belly].elements,
                                     model.sites)
        self.wdet = quad_geometry(model.mesh)[1]  # (n_elem, q) quadrature weights
        self.N = model.geometry.fibre_direction()
        self.bottom = model.force_dofs()
        self.top = 2 * model.problem.boundary_nodes("top") + 1
        self.times, self.roi = [], {c: [] for c in ROI_COLUMNS}
        self.line_rows, self.u, self.fields, self.info = [], [], [], []
        self.equilibrium, self.force = 0.0, None

    def __call__(self, k, t, u, states, fields, info, reactions=None):
        per_group = [point_quantities(Fb, S, S_vol, self.N) for Fb, S, S_vol in fields]
        belly = per_group[self.belly]
        rois = self.sampler.rois(belly)
        self.times.append(t)
        for r in ROI_NAMES:
            for q in QUANTITIES:
                self.roi[roi_column(r, q)].append(float(rois[r][q]))
        means = [element_means(qp, self.wdet[g.elements]) for g, qp in zip(self.groups, per_group,
                                                                    strict=True)]
        lines = self.sampler.lines(means[self.belly])
        for name, vals in lines.items():
            for i, d in enumerate(self.sampler.line_distance[name]):
                self.line_rows.append([t, name, d] + [vals[q][i] for q in QUANTITIES])
        n_elem = self.model.mesh.t.shape[1]
        elem = {q: np.full(n_elem, np.nan) for q in FIELD_NAMES}
        for i, g in enumerate(self.groups):
            for q in FIELD_NAMES:
                if q != "stretch" or i == self.belly:  # fibre stretch: belly only
                    elem[q][g.elements] = means[i][q]
        self.u.append(np.asarray(u).reshape(-1, 2))
        self.fields.append(elem)
        self.info.append(info)

    def set_forces(self, reactions: np.ndarray) -> np.ndarray:
        """Force = vertical reaction at the bottom support, positive when the muscle pulls."""
        force = -reactions[:, self.bottom].sum(axis=1)
        top = reactions[:, self.top].sum(axis=1)
        self.equilibrium = float(np.max(np.abs(top - force)))
        self.force = force
        return force

    def history(self) -> History:
        """The recorded outputs (after :meth:`set_forces`)."""
        t = np.asarray(self.times)
        return History(t, self.profile(t), self.force, self.roi)


def profile_hash(profile: Profile) -> str:
    """A hash of everything that defines a profile (a CSV's samples included)."""
    import hashlib
    import json

    blob = json.dumps(asdict(profile), sort_keys=True, default=float).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def is_complete(folder: Path, config_hash: str, profile: Profile | None = None) -> bool:
    """Whether ``folder`` holds a finished run of this configuration (and of this profile:
    a CSV edited under the same name is run again)."""
    meta = read_json(Path(folder) / "meta.json")
    if not (meta and meta.get("config_hash") == config_hash and meta.get("complete", False)):
        return False
    return profile is None or meta.get("profile_hash") == profile_hash(profile)


def run_profile(model: MuscleModel, profile: Profile, out: Path | None = None,
                progress=None, recorder: dict | None = None) -> dict:
    """Run ``profile`` on ``model``; write ``out/fe/<profile.name>/`` if ``out`` is given.

    Returns the run's summary (what ``meta.json`` holds); a dict passed as ``recorder``
    receives the in-memory outputs (``recorder``: the :class:`Recorder`, ``history``: the
    :class:`~fullfe.history.History`, ``solution``). Raises :class:`StepFailure` when the
    solver exhausts its cut-backs.
    """
    times = model.times()
    T = float(model.cfg["time"]["duration"])
    if abs(profile.duration - T) > 1e-12 * T:
        raise ValueError(f"profile '{profile.name}' is defined over {profile.duration} s but the "
                         f"model runs over {T} s: get it with get_profile(spec, duration={T})")
    rec = Recorder(model, profile)

    def callback(k, t, u, states, fields, info):
        rec(k, t, u, states, fields, info)
        if progress is not None:
            progress(k, times.size - 1)

    t0 = time.perf_counter()
    sol = solve_quasistatic(model.problem, times, activation=profile, options=model.options,
                            callback=callback)
    wall = time.perf_counter() - t0
    force = rec.set_forces(sol.reactions)
    summary = _summary(model, profile, times, force, rec, wall)
    if recorder is not None:
        recorder.update(recorder=rec, history=rec.history(), solution=sol)
    if out is not None:
        write_profile(Path(out) / "fe" / profile.name, model, rec, times, summary)
    return summary


def _summary(model, profile, times, force, rec, wall) -> dict:
    peak = float(np.max(force))
    t95 = float(times[np.argmax(force >= 0.95 * peak)]) if peak > 0 else float("nan")
    info = rec.info
    return {
        "profile": {k: v for k, v in asdict(profile).items() if k not in ("times", "values")},
        "config_hash": model.hash, "version": __version__, "complete": True,
        "profile_hash": profile_hash(profile),
        "config": model.cfg,
        "steps": int(times.size - 1), "n_elements": int(model.mesh.t.shape[1]),
        "peak_force": peak, "force_t1": float(force[-1]), "t95": t95,
        "newton_iterations": int(sum(i.iterations for i in info)),
        "substeps": int(sum(i.substeps for i in info)),
        "max_substeps_per_step": int(max(i.substeps for i in info)),
        "equilibrium_imbalance_N": rec.equilibrium, "wall_s": wall,
    }


def write_profile(folder: Path, model, rec: Recorder, times, summary: dict) -> None:
    """Write every file of one profile into a staging folder, then rename it into place."""
    folder = Path(folder)
    stage = folder.parent / f".tmp-{folder.name}-{os.getpid()}"
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True)
    try:
        _write_files(stage, model, rec, times, summary)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    if folder.exists():
        shutil.rmtree(folder)
    os.rename(stage, folder)


def _write_files(stage: Path, model, rec: Recorder, times, summary: dict) -> None:
    history = rec.history()
    history.to_csv(stage / "timeseries.csv")
    write_csv(stage / "lines.csv", LINE_COLUMNS, rec.line_rows)
    fields = {q: np.stack([f[q] for f in rec.fields]) for q in FIELD_NAMES}
    write_npz(stage / "snapshots.npz", times=times, activation=history.activation,
              force=history.force, u=np.stack(rec.u), **fields)
    entries = []
    for k, t in enumerate(times):
        name = f"fields/step_{k:04d}.vtu"
        write_vtu(model.mesh, stage / name, rec.u[k], {q: fields[q][k] for q in FIELD_NAMES})
        entries.append((float(t), name))
    write_pvd(stage / "fields.pvd", entries)
    write_json(stage / "meta.json", summary)  # last: its presence marks a complete folder
