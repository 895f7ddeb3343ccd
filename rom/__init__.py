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

from .cubature import cubature_weights
from .io import load_reductor, load_rom, save_reductor
from .model import ReducedModel, ReducedSolution
from .pod import pod
from .reductor import GalerkinReductor
from .settings import RomSettings
from .snapshots import Snapshots, fe_snapshots, load_snapshots, snapshot_matrix
from .train import fit

__all__ = ["GalerkinReductor", "ReducedModel", "ReducedSolution", "RomSettings", "Snapshots",
           "cubature_weights", "fe_snapshots", "fit", "load_reductor", "load_rom",
           "load_snapshots", "pod", "save_reductor", "snapshot_matrix"]
