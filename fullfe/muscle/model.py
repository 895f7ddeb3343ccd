"""The muscle-tendon model of the paper (Figure 1a) as one :class:`Problem`: isometric, or
with the top tendon end moved through a length history (:mod:`fullfe.muscle.lengths`)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from fullfe.base.config import config_hash, load_config, require
from fullfe.fem.newton import NewtonOptions
from fullfe.fem.problem import Problem, Support
from fullfe.materials import muscle_from_config, tendon_from_config
from fullfe.muscle.geometry import Geometry, build_mesh, geometry_from_config
from fullfe.muscle.lengths import LengthHistory, check_length, max_change
from fullfe.muscle.outputs import Sites, sites_from_config


@dataclass
class MuscleModel:
    """Configuration, geometry, mesh, boundary-value problem and output sites of the
    muscle-tendon complex."""

    cfg: dict[str, Any]
    geometry: Geometry
    problem: Problem
    options: NewtonOptions
    sites: Sites

    @property
    def mesh(self):
        return self.problem.mesh

    @property
    def hash(self) -> str:
        return config_hash(self.cfg)

    def force_dofs(self) -> np.ndarray:
        """The y dofs of the bottom support: the force is minus their summed reaction."""
        return 2 * self.problem.boundary_nodes("bottom") + 1

    def problem_for(self, length: LengthHistory | None = None) -> Problem:
        """The problem under ``length``: the top edge moved as a grip by
        :math:`u_y = \\Delta L(t)`, :math:`u_x = 0` (checked against ``[length]``); None or
        isometric: :attr:`problem` itself, unchanged."""
        if length is None or length.isometric:
            return self.problem
        check_length(length, self.geometry, self.cfg)
        if length.isotonic:
            raise ValueError("an isotonic contraction's problem is built with its stepper: "
                             "isotonic_stepper()")
        grip = Support("top", value=lambda t, X: (0.0, length(t)))
        return replace(self.problem, supports=[Support("bottom"), grip])

    def isotonic_stepper(self, length: LengthHistory):
        """``(problem, stepper)`` of an isotonic contraction: the grip's length is a cell that
        the stepper (:class:`~fullfe.muscle.isotonic.IsotonicStepper`) solves for; pass both
        to :func:`~fullfe.fem.quasistatic.solve_quasistatic`."""
        from functools import partial

        from fullfe.muscle.isotonic import IsotonicStepper

        cell = [0.0]
        grip = Support("top", value=lambda t, X: (0.0, cell[0]))
        problem = replace(self.problem, supports=[Support("bottom"), grip])
        top = 2 * int(problem.boundary_nodes("top")[0]) + 1
        return problem, partial(IsotonicStepper, cell=cell, load=dict(length.params)["load"],
                                force_dofs=self.force_dofs(), top_dof=top,
                                limit=max_change(self.geometry, self.cfg))

    def times(self, steps: int | None = None) -> np.ndarray:
        """The uniform time grid 0..T with ``steps`` steps (default from the configuration)."""
        steps = int(self.cfg["time"]["steps"] if steps is None else steps)
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps}")
        return np.linspace(0.0, float(self.cfg["time"]["duration"]), steps + 1)


def solver_options(cfg: dict[str, Any]) -> NewtonOptions:
    s = require(cfg, "solver", "config")
    return NewtonOptions(atol=float(require(s, "atol", "solver")),
                         rtol=float(require(s, "rtol", "solver")),
                         max_iter=int(require(s, "max_iter", "solver")),
                         max_cutbacks=int(require(s, "max_cutbacks", "solver")))


def build_model(cfg: dict[str, Any] | None = None) -> MuscleModel:
    """The model of ``cfg`` (default: the shipped configuration), with every value checked."""
    cfg = load_config() if cfg is None else cfg
    geo = geometry_from_config(cfg)
    sites = sites_from_config(cfg)
    T = require(require(cfg, "time", "config"), "duration", "time")
    if not (isinstance(T, int | float) and 0 < T < np.inf):
        raise ValueError(f"'time.duration' must be > 0 s, got {T!r}")
    thickness = float(require(require(cfg, "model", "config"), "thickness", "model"))
    muscle = muscle_from_config(cfg, N=geo.fibre_direction())
    tendon = tendon_from_config(cfg)
    mesh = build_mesh(geo)
    problem = Problem(mesh, {"belly": muscle, "aponeurosis": tendon, "tendon": tendon},
                      supports=[Support("bottom"), Support("top")], thickness=thickness)
    return MuscleModel(cfg, geo, problem, solver_options(cfg), sites)
