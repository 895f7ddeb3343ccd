"""What ``pennate infer`` writes: ``OUT/infer/<name>/``

- ``estimate.csv``: ``t, activation, force, force_lo, force_hi`` on the model's grid (the
  estimate and its 95 % band, :mod:`rom.inference.force`), and ``force_baseline`` with
  ``--baseline``;
- ``residuals.csv``: at the data's times, per column the measured value, the fitted one and
  their difference;
- ``fit.png``: the measurements against the fitted ones, and the force with its band;
- ``meta.json``: the data, the noise used (given or estimated), the settings, the
  coefficients with their standard deviations, the optimiser's record, and the reduced
  model's trust estimate for the fitted history.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from fullfe.base.io import write_columns, write_json
from rom.inference.force import ForceInference, InferSettings
from rom.inference.measurements import Measurements, kind

log = logging.getLogger(__name__)


def run_infer(model, data_file: Path, out: Path, noise: dict | None = None,
              columns: tuple[str, ...] | None = None, settings: InferSettings | None = None,
              baseline: int = 0):
    """Read ``data_file``, fit, write ``OUT/infer/<name>/``; ``baseline``: also the ridge
    baseline trained on that many reduced-model runs (0: none). Returns ``(Inference, folder,
    baseline force or None)``."""
    T = float(model.times[-1] - model.times[0])
    data = Measurements.from_csv(data_file, T, columns)
    log.info(f"{data.name}: {data.times.size} samples of {', '.join(data.columns)}; fitting "
             f"the activation through the reduced model ({model.n_modes} modes)")
    res = ForceInference(model, settings).fit(data, noise)
    base = None
    if baseline:
        from fullfe.base.progress import Progress
        from rom.inference.baseline import RidgeBaseline, training_histories

        with Progress(baseline, "baseline training runs") as bar:
            hist = training_histories(model, baseline, bar)
        sd = dict(zip(data.columns, res.sigma, strict=True))  # the noise the fit used
        base = RidgeBaseline(data.columns, sd).fit(hist).predict(model.times, data)
    folder = Path(out) / "infer" / data.name
    write_inference(res, folder, base)
    return res, folder, base


def write_inference(res, folder: Path, baseline: np.ndarray | None = None) -> Path:
    """The four files of the module docstring (atomically each)."""
    folder = Path(folder)
    cols = [res.times, res.activation, res.force, res.force_lo, res.force_hi]
    names = ["t", "activation", "force", "force_lo", "force_hi"]
    if baseline is not None:
        cols.append(baseline)
        names.append("force_baseline")
    write_columns(folder / "estimate.csv", names, cols)
    d = res.data
    rcols, rnames = [d.times], ["t"]
    for j, c in enumerate(d.columns):
        rcols += [d.values[:, j], res.fitted[:, j], res.residuals[:, j]]
        rnames += [f"{c}_measured", f"{c}_fitted", f"{c}_residual"]
    write_columns(folder / "residuals.csv", rnames, rcols)
    write_json(folder / "meta.json", meta(res))
    plot_inference(res, folder / "fit.png", baseline)
    return folder


def meta(res) -> dict:
    """``meta.json``'s record (module docstring)."""
    est = res.solution.estimate
    rms = np.sqrt(np.mean(res.residuals ** 2, axis=0))
    return {"data": {"name": res.data.name, "samples": int(res.data.times.size),
                     "columns": list(res.data.columns)},
            "noise": {"source": res.sigma_source,
                      "sd": {c: float(s) for c, s in zip(res.data.columns, res.sigma,
                                                         strict=True)}},
            "residual_rms": {c: float(v) for c, v in zip(res.data.columns, rms, strict=True)},
            "chi2_per_dof": res.chi2_per_dof, "consistent": res.consistent,
            "band": "95 %: the noise's (Gauss-Newton at the estimate), the reduced model's "
                    "error bound and the activation basis's, in quadrature",
            "band_peak_parts": {k: float(np.max(v)) for k, v in (res.band_parts or {}).items()},
            "peak_force": float(np.max(res.force)),
            "peak_band_halfwidth": float(np.max(res.force_hi - res.force)),
            "coefficients": res.theta.tolist(), "coefficient_sd": res.theta_sd.tolist(),
            "optimiser": res.optimiser, "wall_s": res.wall_s,
            "converged": res.solution.all_converged, "trusted": res.trusted,
            "estimate": None if est is None else est.as_dict()}


def plot_inference(res, path: Path, baseline: np.ndarray | None = None) -> Path:
    """Measured against fitted (strains and pressures apart), and the force with its band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = res.data
    kinds = [k for k in ("strain", "p") if any(kind(c) == k for c in d.columns)]
    fig, axes = plt.subplots(1, len(kinds) + 1, figsize=(4.6 * (len(kinds) + 1), 3.8),
                             constrained_layout=True)
    for ax, k in zip(axes, kinds, strict=False):
        for j, c in enumerate(d.columns):
            if kind(c) == k:
                line, = ax.plot(d.times, res.fitted[:, j], label=c)
                ax.plot(d.times, d.values[:, j], ".", ms=3, color=line.get_color())
        ax.set(xlabel="time t (s)", ylabel="strain (-)" if k == "strain" else "p (N/cm²)",
               title="measured (dots) and fitted (lines)")
        ax.legend(fontsize=7, ncol=2)
    ax = axes[-1]
    ax.fill_between(res.times, res.force_lo, res.force_hi, alpha=0.3, label="95 % band")
    ax.plot(res.times, res.force, color="k", label="estimate (reduced model)")
    if baseline is not None:
        ax.plot(res.times, baseline, "--", color="tab:red", label="ridge baseline")
    ax.set(xlabel="time t (s)", ylabel="force (N)",
           title=f"{d.name}: force" + ("" if res.trusted else " (UNTRUSTED)"))
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
