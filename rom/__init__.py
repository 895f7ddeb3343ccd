"""pennate.rom: the reduced-order model (POD-Galerkin with hyper-reduction, JAX + diffrax).

Typical use::

    from fullfe.model import build_model
    from rom import GalerkinReductor, RomSettings, ecsw_weights, fe_snapshots, pod
    from rom import snapshot_matrix

    fom = build_model()
    settings = RomSettings.from_config(fom.cfg)
    train = [fe_snapshots(fom, p) for p in settings.training]
    basis, sv = pod(snapshot_matrix(train, ~fom.problem.constrained()), modes=20)
    weights, info = ecsw_weights(GalerkinReductor(fom, basis), train, rtol=1e-4)
    rom = GalerkinReductor(fom, basis, weights).reduce()
    sol = rom.solve("NL10_A0.3")   # sol.history.force, sol.history["D_p"], ...
"""

from .ecsw import ecsw_weights, greedy_nnls
from .io import load_reductor, load_rom, save_reductor
from .model import ReducedModel, ReducedSolution
from .pod import pod
from .reductor import GalerkinReductor
from .settings import RomSettings
from .snapshots import Snapshots, fe_snapshots, load_snapshots, snapshot_matrix

__all__ = ["GalerkinReductor", "ReducedModel", "ReducedSolution", "RomSettings", "Snapshots",
           "ecsw_weights", "fe_snapshots", "greedy_nnls", "load_reductor", "load_rom",
           "load_snapshots", "pod", "save_reductor", "snapshot_matrix"]
