"""What ``pennate rom train`` and ``pennate query`` do (the command line lives in analysis.cli).

``train``: POD of the FE snapshots of the training profiles (from ``OUT/fe``), ECSW, saved to
``OUT/rom/rom.npz`` with its provenance and training envelope. ``query``: one profile through
the reduced model, written as ``OUT/query/<name>/timeseries.csv`` (the FE's columns and grid),
optionally plotted and verified against the FE.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

from fullfe.io import write_csv
from fullfe.model import MuscleModel
from fullfe.profiles import Profile, get_profile
from fullfe.run import TIMESERIES_COLUMNS

from .ecsw import ecsw_weights
from .errors import output_errors, summary
from .io import load_reductor, read_meta, save_reductor
from .pod import pod
from .reductor import GalerkinReductor
from .snapshots import TRAINING_PROFILES, load_snapshots, snapshot_matrix

DEFAULT_MODES = 30


def rom_path(out: Path) -> Path:
    return Path(out) / "rom" / "rom.npz"


def rom_settings(cfg: dict) -> dict:
    """The configuration's ``[rom]`` table with its defaults."""
    rom = {"training": list(TRAINING_PROFILES), "modes": DEFAULT_MODES, "normalize": True,
           "ecsw_rtol": 1e-4, **cfg.get("rom", {})}
    return rom


def fit(fom: MuscleModel, snaps, modes: int | None = None, tol: float | None = None,
        ecsw_rtol: float = 1e-4, normalize: bool = True, log=print):
    """POD of the snapshots ``snaps`` and ECSW: ``(reductor, meta)``."""
    if modes is None and tol is None:
        modes = DEFAULT_MODES
    free = ~fom.problem.constrained()
    basis, sv = pod(snapshot_matrix(snaps, free, normalize), modes=modes,
                    **({} if tol is None else {"rtol": tol}))
    decay = sv / sv[0]
    log(f"POD of {sum(s.u.shape[0] for s in snaps)} snapshots ({len(snaps)} profiles): "
        f"{basis.shape[1]} modes; singular values / first: "
        + ", ".join(f"{k + 1}: {decay[k]:.1e}" for k in (0, 4, 9, 19, 29, 39, 59)
                    if k < decay.size))
    t0 = time.perf_counter()
    weights, info = ecsw_weights(GalerkinReductor(fom, basis), snaps, rtol=ecsw_rtol)
    log(f"ECSW: {info['sampled'].size} of {weights.size} elements sampled, training residual "
        f"{info['residual']:.2e} ({time.perf_counter() - t0:.0f} s)")
    T = float(fom.cfg["time"]["duration"])
    profs = [get_profile(s.name, duration=T) for s in snaps]
    meta = {"training_profiles": [s.name for s in snaps], "modes": int(basis.shape[1]),
            "tol": tol, "normalize": normalize, "ecsw_rtol": ecsw_rtol,
            "ecsw_residual": info["residual"], "n_elements": int(weights.size),
            "product": "euclidean (free dofs)", "singular_values": sv.tolist(),
            "envelope": {"A0": max(p.A0 for p in profs),
                         "rate": max(p.max_rate() for p in profs)}}
    return GalerkinReductor(fom, basis, weights), meta


def fe_results(fom: MuscleModel, out: Path, profiles) -> list:
    """The FE snapshots of ``profiles`` under ``out/fe``, checked against ``fom``."""
    from fullfe.io import read_json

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


def train(fom: MuscleModel, out: Path, profiles=TRAINING_PROFILES, modes: int | None = None,
          tol: float | None = None, ecsw_rtol: float = 1e-4, normalize: bool = True,
          log=print) -> Path:
    """Train on the FE results under ``out/fe`` and save ``out/rom/rom.npz``."""
    reductor, meta = fit(fom, fe_results(fom, out, profiles), modes, tol, ecsw_rtol,
                         normalize, log)
    path = rom_path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_reductor(path, reductor, **meta)
    log(f"saved {path}")
    return path


def require_converged(res: dict, name: str) -> dict:
    """``res`` (a reduced solve) if every step converged, else a clear error naming the step."""
    if not np.all(res["converged"]):
        k = int(np.argmin(res["converged"]))
        raise ValueError(f"the reduced model did not converge at step {k} "
                         f"(t = {res['times'][k]:.3g} s) for {name}")
    return res


def write_timeseries(path: Path, res: dict) -> None:
    """A reduced-model history in the FE's ``timeseries.csv`` columns (atomic)."""
    rows = [[t, a, f] + [res[c][i] for c in TIMESERIES_COLUMNS[3:]]
            for i, (t, a, f) in enumerate(zip(res["times"], res["activation"], res["force"],
                                              strict=True))]
    write_csv(path, TIMESERIES_COLUMNS, rows)


def envelope_warnings(profile: Profile, meta: dict) -> list[str]:
    """The training-envelope bounds that ``profile`` exceeds."""
    env = meta.get("envelope", {})
    out = []
    a_max = float(np.max(profile(np.linspace(0, profile.duration, 201))))
    if "A0" in env and a_max > env["A0"] * (1 + 1e-9):
        out.append(f"peak activation {a_max:.3g} exceeds the training maximum A0 = {env['A0']}")
    if "rate" in env and profile.max_rate() > env["rate"] * (1 + 1e-9):
        out.append(f"activation rate {profile.max_rate():.3g} per unit t/T exceeds the training "
                   f"maximum {env['rate']:.3g}")
    return out


def query(fom: MuscleModel, spec: str, rom_file: Path, out: Path, plot: bool = False,
          verify: bool = False, log=print) -> dict:
    """Run ``spec`` through the saved reduced model; write its time series (and plot)."""
    meta = read_meta(rom_file) if Path(rom_file).is_file() else {}
    rom = load_reductor(rom_file, fom).reduce()
    profile = get_profile(spec, duration=float(fom.cfg["time"]["duration"]))
    for w in envelope_warnings(profile, meta):
        warnings.warn(f"query outside the training envelope: {w}", stacklevel=2)
        log(f"warning: query outside the training envelope: {w}")
    res = require_converged(rom.solve_exported(profile), profile.name)
    folder = Path(out) / "query" / profile.name
    write_timeseries(folder / "timeseries.csv", res)
    log(f"{profile.name}: peak force {np.max(res['force']):.4g} N (reduced model, "
        f"{rom.n_modes} modes; {res['wall_s']:.2f} s including JIT compilation, cached on disk "
        f"for the next query)")
    for r in "ABCDE":
        log(f"  RoI {r} at t = {res['times'][-1]:g} s: p {res[f'{r}_p'][-1]:+.3f} N/cm², "
            f"e1 {res[f'{r}_e1'][-1]:.4f}, gmax {res[f'{r}_gmax'][-1]:.4f}, "
            f"evol {res[f'{r}_evol'][-1]:+.5f}")
    log(f"wrote {folder / 'timeseries.csv'}")
    if plot:
        log(f"wrote {_plot(res, profile.name, folder / 'query.png')}")
    if verify:
        res["errors"] = _verify(fom, profile, res, log)
    return res


def _plot(res: dict, name: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), constrained_layout=True)
    axes[0].plot(res["times"], res["force"], color="k")
    axes[0].set(xlabel="time t (s)", ylabel="force (N)", title=f"{name}: force (reduced model)")
    for r in "ABCDE":
        axes[1].plot(res["times"], res[f"{r}_e1"], label=r)
        axes[2].plot(res["times"], res[f"{r}_p"], label=r)
    axes[1].set(xlabel="time t (s)", ylabel="ε1 (-)", title="max principal strain at RoIs")
    axes[2].set(xlabel="time t (s)", ylabel="p (N/cm²)", title="pressure at RoIs")
    axes[2].legend(title="RoI")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _verify(fom, profile, res, log) -> dict:
    from .snapshots import fe_snapshots

    fe = fe_snapshots(fom, profile)
    worst = summary(output_errors(res, fe.series))
    errs = {q: worst[q] for q in ("force", "p", "e1", "gmax", "evol")}
    log("verify against the FE (max error / peak |FE|): "
        + ", ".join(f"{k} {v:.2%}" for k, v in errs.items())
        + f"; wall: FE {fe.wall_s:.1f} s, reduced {res['wall_s']:.2f} s (both with compilation;"
        " `pennate bench rom` is where speed is measured)")
    return errs
