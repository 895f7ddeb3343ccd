"""Training a reduced model from FE results: POD of the snapshots, then the hyper-reduction.

What ``pennate rom train`` runs (the command line lives in ``analysis.cli``): the FE snapshots
of the training profiles (from ``OUT/fe``), POD, ECSW, saved to ``OUT/rom/rom.npz`` with its
provenance, its settings and its training envelope.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from fullfe.io import read_json
from fullfe.model import MuscleModel
from fullfe.profiles import get_profile

from .ecsw import ecsw_weights
from .io import save_reductor
from .pod import pod
from .reductor import GalerkinReductor
from .settings import RomSettings
from .snapshots import Snapshots, load_snapshots, snapshot_matrix

log = logging.getLogger(__name__)

SINGULAR_REPORTED = (1, 5, 10, 20, 30, 40, 60)


def rom_path(out: Path) -> Path:
    """Where a trained reduced model lives under an output folder."""
    return Path(out) / "rom" / "rom.npz"


def fit(fom: MuscleModel, snaps: list[Snapshots], settings: RomSettings, quiet: bool = False):
    """POD of the snapshots ``snaps`` and ECSW: ``(reductor, meta)``."""
    say = (lambda *_: None) if quiet else log.info
    free = ~fom.problem.constrained()
    basis, sv = pod(snapshot_matrix(snaps, free, settings.normalize), modes=settings.modes,
                    rtol=settings.pod_rtol)
    decay = sv / sv[0]
    say(f"POD of {sum(s.u.shape[0] for s in snaps)} snapshots ({len(snaps)} profiles): "
        f"{basis.shape[1]} modes; singular values / first: "
        + ", ".join(f"{k}: {decay[k - 1]:.1e}" for k in SINGULAR_REPORTED if k <= decay.size))
    t0 = time.perf_counter()
    weights, info = ecsw_weights(GalerkinReductor(fom, basis), snaps, rtol=settings.ecsw_rtol,
                                 progress=not quiet)
    say(f"ECSW: {info['sampled'].size} of {weights.size} elements sampled, training residual "
        f"{info['residual']:.2e} ({time.perf_counter() - t0:.0f} s)")
    T = float(fom.cfg["time"]["duration"])
    profs = [get_profile(s.name, duration=T) for s in snaps]
    meta = {"training_profiles": [s.name for s in snaps], "modes": int(basis.shape[1]),
            "settings": settings.as_dict(), "ecsw_residual": info["residual"],
            "n_elements": int(weights.size), "product": "euclidean (free dofs)",
            "singular_values": sv.tolist(),
            "envelope": {"A0": max(p.A0 for p in profs),
                         "rate": max(p.max_rate() for p in profs)}}
    return GalerkinReductor(fom, basis, weights), meta


def fe_results(fom: MuscleModel, out: Path, profiles) -> list[Snapshots]:
    """The FE snapshots of ``profiles`` under ``out/fe``, checked against ``fom``."""
    folders = [Path(out) / "fe" / p for p in profiles]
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


def train(fom: MuscleModel, out: Path, settings: RomSettings | None = None) -> Path:
    """Train on the FE results under ``out/fe`` and save ``out/rom/rom.npz``; ``settings``
    default to the model configuration's ``[rom]``."""
    settings = settings or RomSettings.from_config(fom.cfg)
    reductor, meta = fit(fom, fe_results(fom, out, settings.training), settings)
    path = rom_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_reductor(path, reductor, **meta)
    log.info(f"saved {path}")
    return path
