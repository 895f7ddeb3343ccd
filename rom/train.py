"""Training a reduced model from FE results: POD of the snapshots, then the hyper-reduction.

What ``pennate rom train`` runs (the command line lives in ``analysis.cli``): the FE snapshots
of the training profiles (from ``OUT/fe``), POD, the Gauss-point empirical cubature, saved to
``OUT/rom/rom.npz`` with its provenance, its settings and its training envelope.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from fullfe.io import read_json
from fullfe.model import MuscleModel

from .cubature import cubature_weights, training_forces
from .envelope import envelope as training_envelope
from .pod import pod
from .reductor import GalerkinReductor
from .settings import RomSettings
from .snapshots import Snapshots, load_snapshots, snapshot_matrix

log = logging.getLogger(__name__)

SINGULAR_REPORTED = (1, 5, 10, 20, 30, 40, 60)


def rom_path(out: Path) -> Path:
    """Where a trained reduced model lives under an output folder."""
    return Path(out) / "rom" / "rom.npz"


def fit(fom: MuscleModel, snaps: list[Snapshots], settings: RomSettings, quiet: bool = False,
        cache: dict | None = None, indicator: bool = True):
    """POD of the snapshots ``snaps`` and the empirical cubature: ``(reductor, meta)``.
    ``cache``: the training point forces of histories already seen (by name), reused.
    ``indicator=False`` leaves out the error indicator's second cubature (a model that is
    only scored, as a cross-validation fold)."""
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
                                     settings.cubature_rtol)
    say(f"empirical cubature: {info['points']} of {weights.size} Gauss points "
        f"({info['elements']} elements), training residual {info['residual']:.2e} "
        f"({time.perf_counter() - t0:.0f} s)")
    want_indicator, indicator = indicator, None
    if want_indicator and extra_modes.shape[1]:  # the indicator's own cubature (rom.indicator)
        w2, info2 = cubature_weights(GalerkinReductor(fom, both), forces,
                                     settings.cubature_rtol, exclude=weights > 0)
        indicator = (extra_modes, w2)
        say(f"indicator cubature: {info2['points']} other points, {extra_modes.shape[1]} "
            f"extra modes, training residual {info2['residual']:.2e}")
    meta = {"training_profiles": [s.name for s in snaps], "modes": int(basis.shape[1]),
            "settings": settings.as_dict(), "cubature_residual": info["residual"],
            "cubature_elements": info["elements"], "n_elements": int(fom.mesh.t.shape[1]),
            "product": "euclidean (free dofs)", "singular_values": sv.tolist(),
            "envelope": envelope(snaps)}
    return GalerkinReductor(fom, basis, weights, indicator), meta


def envelope(snaps: list[Snapshots]) -> dict[str, float]:
    """The training histories' envelope (:mod:`rom.envelope`: largest level, rate and
    number of reversals, on their grid)."""
    return training_envelope((s.activation, s.times) for s in snaps)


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
    """What ``pennate rom train`` runs: the greedy training from the FE results under
    ``out/fe`` (the configuration's training profiles first), the error model calibrated on
    the other Table-4 results there, saved to ``out/rom/rom.npz``. ``settings`` default to
    the model configuration's ``[rom]``."""
    from fullfe.profiles import PROFILE_NAMES

    from .evaluate import settings_key, train_and_calibrate

    settings = settings or RomSettings.from_config(fom.cfg)
    found = [n for n in PROFILE_NAMES if (Path(out) / "fe" / n / "snapshots.npz").is_file()]
    names = list(dict.fromkeys([*settings.training, *found]))
    snaps = dict(zip(names, fe_results(fom, out, names), strict=True))
    path = rom_path(out)
    train_and_calibrate(fom, Path(out), settings, snaps, path,
                        settings_key(fom, settings, settings.training))
    return path
