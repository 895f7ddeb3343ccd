"""One contraction of the muscle model: solve, sample the outputs, write the files.

Layout of ``<out>/fe/<profile>/``: ``timeseries.csv`` (t, activation, force, then
``<RoI>_<q>``), ``lines.csv`` (long format), ``snapshots.npz`` (displacements and element
fields, for the reduced model), ``fields.pvd`` + ``fields/*.vtu`` (ParaView) and ``meta.json``
(configuration hash, package version, solver statistics). The folder is assembled under a
temporary name and renamed when complete, so an interrupted run leaves nothing half-written.
``lines.csv``, ``snapshots.npz`` and the VTU series are optional (``outputs``): a study that
only scores the claims needs the time series and the lines.

A contraction with a length history (:mod:`fullfe.muscle.lengths`) is written to
``<out>/fe/<profile>+<length>/`` with the same files plus ``length.csv``: t, dL, the
complex's length and velocity, and the fibre stretch rate at each RoI. An isometric one's
results are those of before (its ``meta.json``'s configuration now lists ``[length]``).
"""

from __future__ import annotations

import logging
import os
import shutil
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from fullfe import __version__
from fullfe.base.io import (
    exchange,
    fsync_path,
    fsync_tree,
    read_json,
    umask,
    write_columns,
    write_json,
    write_npz,
    write_pvd,
    write_vtu,
)
from fullfe.base.layout import profile_folder
from fullfe.base.staging import staging_folder
from fullfe.fem.assembly import quad_geometry
from fullfe.fem.quasistatic import QuasiStatic, solve_quasistatic
from fullfe.muscle.history import QUANTITIES, ROI_NAMES, History, roi_column
from fullfe.muscle.lengths import LengthHistory, reference_length
from fullfe.muscle.model import MuscleModel
from fullfe.muscle.outputs import build_sampler, element_means, point_quantities
from fullfe.muscle.profiles import Profile

LINE_COLUMNS = ("t", "line", "distance", *QUANTITIES)
FIELD_NAMES = ("p", "p_hyd", "evol", "e1", "e3", "gmax", "stretch")
OPTIONAL_OUTPUTS = ("lines", "snapshots", "vtu")
"""Files a run may leave out: ``lines.csv``, ``snapshots.npz``, the VTU series (``fields.pvd``
+ ``fields/``). ``timeseries.csv`` and ``meta.json`` are always written."""


def check_outputs(outputs=None) -> tuple[str, ...]:
    """The optional outputs to write, in :data:`OPTIONAL_OUTPUTS` order (None: all of them);
    an unknown name is a :class:`ValueError`."""
    if outputs is None:
        return OPTIONAL_OUTPUTS
    wanted = set(outputs)
    bad = sorted(wanted - set(OPTIONAL_OUTPUTS))
    if bad:
        raise ValueError(f"unknown output(s) {bad}: choose from {', '.join(OPTIONAL_OUTPUTS)} "
                         f"(timeseries.csv and meta.json are always written)")
    return tuple(o for o in OPTIONAL_OUTPUTS if o in wanted)


class Recorder:
    """Collects the outputs at each converged time (the solver's callback).

    During the solve it only keeps each step's Gauss-point fields; the outputs (RoIs, lines,
    element means) are computed once, over all steps at a time, when first asked for: one
    vectorised pass instead of a hundred small ones, with the same values to the last bit
    (the same element-wise arithmetic and reductions)."""

    def __init__(self, model: MuscleModel, profile: Profile,
                 length: LengthHistory | None = None):
        self.model, self.profile, self.length = model, profile, length
        self.groups = model.problem.groups()
        self.belly = next(i for i, g in enumerate(self.groups) if "belly" in g.name)
        self.sampler = build_sampler(model.mesh, model.geometry, self.groups[self.belly].elements,
                                     model.sites)
        self.wdet = quad_geometry(model.mesh)[1]  # (n_elem, q) quadrature weights
        self.N = model.geometry.fibre_direction()
        self.bottom = model.force_dofs()
        self.top = 2 * model.problem.boundary_nodes("top") + 1
        self.top_node = int(model.problem.boundary_nodes("top")[0])
        self.times, self.u, self.info, self._raw = [], [], [], []
        self._sampled: tuple[int, dict] | None = None
        self.equilibrium, self.force = 0.0, None

    def __call__(self, k, t, u, states, fields, info, reactions=None):
        self.times.append(t)
        self.u.append(np.asarray(u).reshape(-1, 2))
        self._raw.append([tuple(np.asarray(x) for x in f) for f in fields])
        self.info.append(info)

    def _outputs(self) -> dict:
        """RoI series, line values and element fields of every step so far (cached)."""
        if self._sampled is not None and self._sampled[0] == len(self.times):
            return self._sampled[1]
        per_group = [point_quantities(*(np.stack([step[g][i] for step in self._raw])
                                        for i in range(3)), self.N)
                     for g in range(len(self.groups))]  # (nt, n_elem_g, q) each
        rois = self.sampler.rois(per_group[self.belly])
        means = [element_means(qp, self.wdet[g.elements])
                 for g, qp in zip(self.groups, per_group, strict=True)]
        shape = (len(self.times), self.model.mesh.t.shape[1])
        elem = {q: np.full(shape, np.nan) for q in FIELD_NAMES}
        for i, g in enumerate(self.groups):
            for q in FIELD_NAMES:
                if q != "stretch" or i == self.belly:  # fibre stretch: belly only
                    elem[q][:, g.elements] = means[i][q]
        out = {"roi": {roi_column(r, q): rois[r][q] for r in ROI_NAMES for q in QUANTITIES},
               "lines": self.sampler.lines(means[self.belly]), "fields": elem}
        self._sampled = (len(self.times), out)
        return out

    @property
    def roi(self) -> dict[str, np.ndarray]:
        """``'<RoI>_<q>'`` -> (nt,) series."""
        return self._outputs()["roi"]

    @property
    def fields(self) -> dict[str, np.ndarray]:
        """Per-element fields ``q`` -> (nt, n_elem) (NaN where undefined)."""
        return self._outputs()["fields"]

    def line_columns(self) -> list[np.ndarray]:
        """The columns of ``lines.csv`` (:data:`LINE_COLUMNS`), rows by time, line, point."""
        lines, dist = self._outputs()["lines"], self.sampler.line_distance
        names = list(lines)
        per_step = sum(dist[n].size for n in names)
        nt = len(self.times)
        label = np.concatenate([np.full(dist[n].size, n, dtype=object) for n in names])
        return [np.repeat(np.asarray(self.times, dtype=float), per_step),
                np.tile(label, nt), np.tile(np.concatenate([dist[n] for n in names]), nt),
                *(np.concatenate([lines[n][q] for n in names], axis=1).ravel()
                  for q in QUANTITIES)]

    @property
    def line_rows(self) -> list[list]:
        """The rows of ``lines.csv``: ``t, line, distance, <q>...`` by time, line, point."""
        lines, dist = self._outputs()["lines"], self.sampler.line_distance
        return [[t, name, d] + [vals[q][k, i] for q in QUANTITIES]
                for k, t in enumerate(self.times) for name, vals in lines.items()
                for i, d in enumerate(dist[name])]

    def set_forces(self, reactions: np.ndarray) -> np.ndarray:
        """Force = vertical reaction at the bottom support, positive when the muscle pulls."""
        force = -reactions[:, self.bottom].sum(axis=1)
        top = reactions[:, self.top].sum(axis=1)
        self.equilibrium = float(np.max(np.abs(top - force)))
        self.force = force
        return force

    def length_columns(self) -> tuple[list[str], list[np.ndarray]]:
        """``length.csv``'s header and columns (:func:`length_columns`), the grip's ΔL as
        solved."""
        dL = np.array([u[self.top_node, 1] for u in self.u])
        return length_columns(self.times, dL, reference_length(self.model.geometry), self.roi)

    def history(self) -> History:
        """The recorded outputs (after :meth:`set_forces`)."""
        t = np.asarray(self.times)
        return History(t, self.profile(t), self.force, self.roi)


def profile_hash(history: Profile | LengthHistory) -> str:
    """A hash of everything that defines an activation profile or a length history (a CSV's
    samples included)."""
    import hashlib
    import json

    blob = json.dumps(asdict(history), sort_keys=True, default=float).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def length_columns(times, dL, L0: float, roi) -> tuple[list[str], list[np.ndarray]]:
    """``length.csv``'s header and columns: t, dL (cm, the grip's displacement), the
    complex's length L (cm, ``L0 + dL``) and velocity (cm/s), and each RoI's fibre stretch
    rate (1/s) from ``roi``'s stretch columns: the velocity and the rates are backward
    differences, as the fibre law sees its rate (0 at the first instant)."""
    t, dL = np.asarray(times, dtype=float), np.asarray(dL, dtype=float)
    header = ["t", "dL", "mtc_length", "mtc_velocity"]
    cols = [t, dL, L0 + dL, np.concatenate([[0.0], np.diff(dL) / np.diff(t)])]
    for r in ROI_NAMES:
        lam = np.asarray(roi[roi_column(r, "stretch")])
        header.append(f"{r}_stretch_rate")
        cols.append(np.concatenate([[0.0], np.diff(lam) / np.diff(t)]))
    return header, cols


def run_name(profile: Profile, length: LengthHistory | None = None) -> str:
    """The folder name of a contraction: the profile's, with ``+<length>`` when it is not
    isometric."""
    return profile.name if length is None or length.isometric else f"{profile.name}+{length.name}"


def is_complete(folder: Path, config_hash: str, profile: Profile | None = None,
                outputs=None, length: LengthHistory | None = None) -> bool:
    """Whether ``folder`` holds a finished run of this configuration (and of this profile:
    a CSV edited under the same name is run again) with at least the optional ``outputs``
    (None: do not check; a folder from before ``outputs`` were recorded has all of them)."""
    meta = read_json(Path(folder) / "meta.json")
    if not (meta and meta.get("config_hash") == config_hash and meta.get("complete", False)):
        return False
    if outputs is not None and not set(check_outputs(outputs)) <= set(
            meta.get("outputs", OPTIONAL_OUTPUTS)):
        return False
    if length is not None and not length.isometric \
            and meta.get("length_hash") != profile_hash(length):
        return False
    return profile is None or meta.get("profile_hash") == profile_hash(profile)


def run_profile(model: MuscleModel, profile: Profile, out: Path | None = None,
                progress=None, recorder: dict | None = None, outputs=None,
                length: LengthHistory | None = None) -> dict:
    """Run ``profile`` on ``model`` (with the top end moved through ``length``; None:
    isometric); write ``out/fe/<run_name>/`` (:func:`run_name`) if ``out`` is given, with the
    optional files ``outputs`` (:data:`OPTIONAL_OUTPUTS`; None: all).

    Returns the run's summary (what ``meta.json`` holds); a dict passed as ``recorder``
    receives the in-memory outputs (``recorder``: the :class:`Recorder`, ``history``: the
    :class:`~fullfe.muscle.history.History`, ``solution``). Raises :class:`StepFailure` when the
    solver exhausts its cut-backs.
    """
    outputs = check_outputs(outputs)
    times = model.times()
    T = float(model.cfg["time"]["duration"])
    if abs(profile.duration - T) > 1e-12 * T:
        raise ValueError(f"profile '{profile.name}' is defined over {profile.duration} s but the "
                         f"model runs over {T} s: get it with get_profile(spec, duration={T})")
    moving = length is not None and not length.isometric
    stepper = QuasiStatic
    if moving and length.isotonic:
        problem, stepper = model.isotonic_stepper(length)
    else:
        problem = model.problem_for(length)  # checks the length history
    rec = Recorder(model, profile, length if moving else None)

    def callback(k, t, u, states, fields, info):
        rec(k, t, u, states, fields, info)
        if progress is not None:
            progress(k, times.size - 1)

    t0 = time.perf_counter()
    sol = solve_quasistatic(problem, times, activation=profile, options=model.options,
                            callback=callback, stepper=stepper)
    wall = time.perf_counter() - t0
    force = rec.set_forces(sol.reactions)
    summary = _summary(model, profile, times, force, rec, wall)
    if moving:
        summary["length"] = {k: v for k, v in asdict(length).items()
                             if k not in ("times", "values")}
        summary["length_hash"] = profile_hash(length)
        if np.any(force < 0.0):  # the model carries compression; a real tendon goes slack
            t_c = float(times[np.argmax(force < 0.0)])
            summary["compression_from_t"] = t_c
            logging.getLogger(__name__).warning(
                f"{run_name(profile, length)}: the complex is in compression (force "
                f"< 0) from t = {t_c:.3g} s; a real tendon would go slack there, which this "
                f"model leaves out (fullfe/MODEL.md)")
    if recorder is not None:
        recorder.update(recorder=rec, history=rec.history(), solution=sol)
    if out is not None:
        summary["outputs"] = list(outputs)
        write_profile(profile_folder(out, run_name(profile, length)), model, rec, times,
                      summary, outputs)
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


def write_profile(folder: Path, model, rec: Recorder, times, summary: dict,
                  outputs=None) -> None:
    """Write the files of one profile (``outputs``: the optional ones, None: all) into a
    staging folder (:func:`fullfe.base.staging.staging_folder`), then rename it into place."""
    folder = Path(folder)
    stage = staging_folder(folder)
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True, mode=0o777 & ~umask())
    try:
        _write_files(stage, model, rec, times, summary, check_outputs(outputs))
        fsync_tree(stage)  # complete on the disk before it is complete by name
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    if folder.exists():  # the old result stays in place until the new one is
        exchange(stage, folder)
        fsync_path(folder.parent)
        shutil.rmtree(stage, ignore_errors=True)
    else:
        os.rename(stage, folder)
        fsync_path(folder.parent)


def _write_files(stage: Path, model, rec: Recorder, times, summary: dict,
                 outputs: tuple[str, ...]) -> None:
    history = rec.history()
    history.to_csv(stage / "timeseries.csv")
    if rec.length is not None:
        write_columns(stage / "length.csv", *rec.length_columns())
    if "lines" in outputs:
        write_columns(stage / "lines.csv", LINE_COLUMNS, rec.line_columns())
    fields = rec.fields
    if "snapshots" in outputs:
        write_npz(stage / "snapshots.npz", times=times, activation=history.activation,
                  force=history.force, u=np.stack(rec.u), **fields)
    if "vtu" in outputs:
        entries = []
        for k, t in enumerate(times):
            name = f"fields/step_{k:04d}.vtu"
            write_vtu(model.mesh, stage / name, rec.u[k], {q: fields[q][k] for q in FIELD_NAMES})
            entries.append((float(t), name))
        write_pvd(stage / "fields.pvd", entries)
    write_json(stage / "meta.json", summary)  # last: its presence marks a complete folder
