"""Fitting a reduced model to FE results: POD of the snapshots, then the hyper-reduction
(the Gauss-point empirical cubature, and the error indicator's own), with the training
envelope. The greedy (:mod:`rom.training.greedy`) calls it at each iteration; ``pennate rom
train`` runs the whole pipeline (:func:`rom.training.pipeline.train`)."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np

from fullfe.base.io import read_json
from fullfe.base.layout import profile_folder
from fullfe.muscle.model import MuscleModel
from rom.estimate.envelope import envelope as training_envelope
from rom.estimate.envelope import length_envelope
from rom.reduction.cubature import cubature_weights, training_forces
from rom.reduction.pod import pod
from rom.reduction.reductor import GalerkinReductor
from rom.reduction.settings import RomSettings
from rom.reduction.snapshots import Snapshots, load_snapshots, snapshot_matrix

log = logging.getLogger(__name__)

SINGULAR_REPORTED = (1, 5, 10, 20, 30, 40, 60)


def fit(fom: MuscleModel, snaps: list[Snapshots], settings: RomSettings, quiet: bool = False,
        cache: dict | None = None, indicator: bool = True, candidates: np.ndarray | None = None):
    """POD of the snapshots ``snaps`` and the empirical cubature: ``(reductor, meta)``.
    ``cache``: the training point forces of histories already seen (by name), reused.
    ``indicator=False`` leaves out the error indicator's second cubature (a model that is
    only scored, as a cross-validation fold). ``candidates`` (n_elements, 4): the points
    Newton's cubature picks from first (another fit's: a cross-validation fold starts from
    the full model's); where they cannot reach the tolerance, every point."""
    say = (lambda *_: None) if quiet else log.info
    free = ~fom.problem.constrained()
    extra = settings.indicator_modes
    both, sv = pod(snapshot_matrix(snaps, free, settings.normalize),
                   modes=None if settings.modes is None else settings.modes + extra,
                   rtol=settings.pod_rtol)
    r = both.shape[1] - extra if settings.modes is not None else max(1, both.shape[1] - extra)
    basis, extra_modes = both[:, :r], both[:, r:]
    decay = sv / sv[0]
    say(f"POD of {sum(s.u.shape[0] for s in snaps)} snapshots ({len(snaps)} profiles): "
        f"{basis.shape[1]} modes; singular values / first: "
        + ", ".join(f"{k}: {decay[k - 1]:.1e}" for k in SINGULAR_REPORTED if k <= decay.size))
    t0 = time.perf_counter()
    forces = training_forces(fom, snaps, settings.cubature_stride, cache)
    weights, info = cubature_weights(GalerkinReductor(fom, basis), forces,
                                     settings.cubature_rtol, candidates=candidates)
    if candidates is not None and info["residual"] > settings.cubature_rtol:
        say(f"the {int(np.count_nonzero(candidates))} candidate points reach a training "
            f"residual of {info['residual']:.2e} only: every point")
        weights, info = cubature_weights(GalerkinReductor(fom, basis), forces,
                                         settings.cubature_rtol)
    say(f"empirical cubature: {info['points']} of {weights.size} Gauss points "
        f"({info['elements']} elements), training residual {info['residual']:.2e} "
        f"({time.perf_counter() - t0:.0f} s)")
    if info["residual"] > 10 * settings.cubature_rtol:
        log.warning(f"warning: the empirical cubature's training residual is "
                    f"{info['residual']:.2e}, far above its tolerance {settings.cubature_rtol:g}: "
                    f"the training forces need more than their Gram's numerical rank holds "
                    f"(one history's forces orders of magnitude above the others'?)")
    want_indicator, indicator = indicator, None
    # the indicator's own cubature (rom.estimate.indicator)
    if want_indicator and extra_modes.shape[1]:
        w2, info2 = cubature_weights(GalerkinReductor(fom, both), forces,
                                     settings.cubature_rtol, exclude=weights > 0)
        indicator = (extra_modes, w2)
        say(f"indicator cubature: {info2['points']} other points, {extra_modes.shape[1]} "
            f"extra modes, training residual {info2['residual']:.2e}")
    lifted = any(s.length is not None for s in snaps)  # trained on length histories
    meta = {"training_profiles": [s.name for s in snaps], "modes": int(basis.shape[1]),
            "settings": settings.as_dict(), "cubature_residual": info["residual"],
            "cubature_elements": info["elements"], "n_elements": int(fom.mesh.t.shape[1]),
            "product": "euclidean (free dofs)", "singular_values": sv.tolist(),
            "envelope": envelope(snaps)}
    if lifted:
        meta["lifted"] = True
    return GalerkinReductor(fom, basis, weights, indicator, lifted=lifted), meta


def envelope(snaps: list[Snapshots]) -> dict[str, float]:
    """The training histories' envelope (:mod:`rom.estimate.envelope`: largest level, rate and
    number of reversals, on their grid), and where some move the grip, that of their length
    histories (an isometric one counting as ΔL = 0)."""
    env = training_envelope((s.activation, s.times) for s in snaps)
    if any(s.length is not None for s in snaps):
        env.update(length_envelope((np.zeros_like(s.times) if s.length is None else s.length,
                                    s.times) for s in snaps))
    return env


def fe_results(fom: MuscleModel, out: Path, profiles) -> list[Snapshots]:
    """The FE snapshots of ``profiles`` under ``out/fe``, checked against ``fom``."""
    folders = [profile_folder(out, p) for p in profiles]
    missing = [f.name for f in folders if not (f / "snapshots.npz").is_file()]
    if missing:
        raise ValueError(f"no FE snapshots for {missing} under {Path(out) / 'fe'}: run "
                         f"`pennate fe --profiles {','.join(missing)} --out {out}` first")
    other = [f.name for f in folders
             if (read_json(f / "meta.json") or {}).get("config_hash") != fom.hash]
    if other:
        raise ValueError(f"the FE results {other} under {Path(out) / 'fe'} were not computed "
                         f"with this configuration ({fom.hash}): pass the --config they used, "
                         f"or rerun them")
    snaps = [load_snapshots(f) for f in folders]
    if any(s.u.shape[0] != fom.times().size for s in snaps):
        raise ValueError("the FE snapshots have another time grid than the model: rerun them")
    return snaps
