"""Constitutive laws of the muscle-tendon complex: one source of truth for FE and ROM."""

from fullfe.base.config import load_config
from fullfe.materials.build import (
    MATERIALS,
    fibre_direction,
    material,
    muscle_from_config,
    tendon_from_config,
)
from fullfe.materials.laws import FibreParams, Muscle, MuscleState, Tendon
from fullfe.materials.point import (
    PointHistory,
    drive,
    plane_strain_stretch,
    relaxation_step,
    simple_shear,
    uniaxial_plane_strain,
)


def load_materials(path=None, **overrides) -> dict:
    """``{'muscle': Muscle, 'tendon': Tendon}`` from the default (or a user's) configuration."""
    cfg = load_config(path, **overrides)
    return {name: material(name, cfg) for name in MATERIALS}


__all__ = [
    "MATERIALS", "FibreParams", "Muscle", "MuscleState", "PointHistory", "Tendon", "drive",
    "fibre_direction", "load_materials", "material", "muscle_from_config", "plane_strain_stretch",
    "relaxation_step", "simple_shear", "tendon_from_config", "uniaxial_plane_strain",
]
