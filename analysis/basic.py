"""One curated import for a notebook (as pyMOR's ``pymor.basic``): the model, the profiles,
a run, the results loader, the reduced model and the error measures.

    from analysis.basic import *

    fom = build_model(load_config())                 # the default model
    h = fe_snapshots(fom, "NL10_A0.3").history       # one FE run, in memory
    rom = load_rom("out")                            # the main job's reduced model
    sol = rom.solve("nonlinear:k=7,A0=0.6")          # a what-if query
    summary(output_errors(sol.history, h))           # how far apart
"""

from analysis.findings.results import load_all as load_all
from analysis.findings.results import load_result as load_result
from fullfe.base.config import load_config as load_config
from fullfe.muscle.history import COLUMNS as COLUMNS
from fullfe.muscle.history import QUANTITIES as QUANTITIES
from fullfe.muscle.history import ROI_NAMES as ROI_NAMES
from fullfe.muscle.history import History as History
from fullfe.muscle.model import build_model as build_model
from fullfe.muscle.profiles import PROFILE_NAMES as PROFILE_NAMES
from fullfe.muscle.profiles import get_profile as get_profile
from fullfe.runs.run import run_profile as run_profile
from rom.estimate.errors import TARGETS as TARGETS
from rom.estimate.errors import output_errors as output_errors
from rom.estimate.errors import summary as summary
from rom.reduction.io import load_rom as load_rom
from rom.reduction.settings import RomSettings as RomSettings
from rom.reduction.snapshots import fe_snapshots as fe_snapshots

__all__ = ["COLUMNS", "PROFILE_NAMES", "QUANTITIES", "ROI_NAMES", "TARGETS", "History",
           "RomSettings", "build_model", "fe_snapshots", "get_profile", "load_all",
           "load_config", "load_result", "load_rom", "output_errors", "run_profile",
           "summary"]
