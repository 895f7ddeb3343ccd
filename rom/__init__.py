"""pennate.rom: the reduced-order model (POD-Galerkin with a Gauss-point empirical cubature,
JAX + diffrax).

Typical use::

    from fullfe.muscle.model import build_model
    from rom import RomSettings, fe_snapshots, fit

    fom = build_model()
    settings = RomSettings.from_config(fom.cfg)
    reductor, meta = fit(fom, [fe_snapshots(fom, p) for p in settings.training], settings)
    rom = reductor.reduce()
    sol = rom.solve("NL10_A0.3")   # sol.history.force, sol.history["D_p"], ...
"""

from fullfe.base.lazy import lazy_exports

_WHERE = {"cubature_weights": "rom.reduction.cubature", "load_reductor": "rom.reduction.io",
          "load_rom": "rom.reduction.io", "save_reductor": "rom.reduction.io",
          "ReducedModel": "rom.reduced.model", "ReducedSolution": "rom.reduced.model",
          "pod": "rom.reduction.pod", "GalerkinReductor": "rom.reduction.reductor",
          "RomSettings": "rom.reduction.settings", "Snapshots": "rom.reduction.snapshots",
          "fe_snapshots": "rom.reduction.snapshots", "load_snapshots": "rom.reduction.snapshots",
          "snapshot_matrix": "rom.reduction.snapshots", "fit": "rom.training.fit"}
"""Where each public name lives: imported on first use, so that a query, which needs a few
of them, does not import the training's (the cubature fit, diffrax)."""

__all__ = sorted(_WHERE)

__getattr__, __dir__ = lazy_exports(globals(), _WHERE)
