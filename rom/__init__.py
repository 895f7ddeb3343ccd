"""pennate.rom: the reduced-order model (POD-Galerkin with a Gauss-point empirical cubature,
JAX + diffrax).

Typical use::

    from fullfe.model import build_model
    from rom import RomSettings, fe_snapshots, fit

    fom = build_model()
    settings = RomSettings.from_config(fom.cfg)
    reductor, meta = fit(fom, [fe_snapshots(fom, p) for p in settings.training], settings)
    rom = reductor.reduce()
    sol = rom.solve("NL10_A0.3")   # sol.history.force, sol.history["D_p"], ...
"""

from importlib import import_module

_WHERE = {"cubature_weights": "cubature", "load_reductor": "io", "load_rom": "io",
          "save_reductor": "io", "ReducedModel": "model", "ReducedSolution": "model",
          "pod": "pod", "GalerkinReductor": "reductor", "RomSettings": "settings",
          "Snapshots": "snapshots", "fe_snapshots": "snapshots", "load_snapshots": "snapshots",
          "snapshot_matrix": "snapshots", "fit": "train"}
"""Where each public name lives: imported on first use (PEP 562), so that a query, which
needs a few of them, does not import the training's (the cubature fit, diffrax)."""

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module 'rom' has no attribute {name!r}")
    value = getattr(import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))
