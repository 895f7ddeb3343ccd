"""A static / quasi-static boundary-value problem on a scikit-fem quad mesh.

Example (a block stretched by 10 % in x)::

    import numpy as np
    from skfem import MeshQuad
    from fullfe import Problem, Support, solve_quasistatic
    from fullfe.materials import load_materials

    mesh = MeshQuad.init_tensor(np.linspace(0, 1, 5), np.linspace(0, 1, 5)).with_defaults()
    prob = Problem(mesh, {"all": load_materials()["tendon"]},
                   supports=[Support("left"), Support("right", value=lambda t, X: [0.1 * t, 0.0])])
    sol = solve_quasistatic(prob, np.linspace(0, 1, 5))
    sol.u[-1]   # nodal displacements at t = 1, (n_nodes, 2)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from skfem import ElementQuad1, ElementVector, FacetBasis, LinearForm, MeshQuad, asm

from fullfe.fem.assembly import Assembler, Group

COMPONENTS = {"x": 0, "y": 1}


@dataclass
class Support:
    """Prescribed displacement on the nodes of a named boundary.

    ``value``: 0 (fixed), a pair of numbers, or ``value(t, X) -> (2,) or (2, n)`` with ``X``
    the (2, n) reference coordinates of the boundary's nodes; only ``components`` are imposed.
    """

    boundary: str
    components: Sequence[str] = ("x", "y")
    value: float | Sequence[float] | Callable = 0.0


@dataclass
class Traction:
    """Dead-load nominal traction (force per reference area, N/cm^2) on a named boundary:
    a pair of numbers or ``value(t) -> (2,)``."""

    boundary: str
    value: Sequence[float] | Callable


@dataclass
class Problem:
    """Mesh, one material per subdomain (key ``'all'`` for a mesh without subdomains),
    supports, tractions and the out-of-plane thickness (cm; forces come out in N)."""

    mesh: MeshQuad
    materials: dict[str, object]
    supports: list[Support] = field(default_factory=list)
    tractions: list[Traction] = field(default_factory=list)
    thickness: float = 1.0

    def __post_init__(self):
        if not (np.isfinite(self.thickness) and self.thickness > 0):
            raise ValueError(f"thickness must be > 0 cm, got {self.thickness!r}")
        if not isinstance(self.mesh, MeshQuad):
            raise ValueError(f"mesh must be a scikit-fem MeshQuad, got {type(self.mesh).__name__}")
        names = set(self.mesh.boundaries or {})
        for bc in list(self.supports) + list(self.tractions):
            if bc.boundary not in names:
                raise ValueError(f"unknown boundary '{bc.boundary}'; the mesh has: "
                                 f"{sorted(names) or 'none (use mesh.with_boundaries)'}")
        for s in self.supports:
            bad = [c for c in s.components if c not in COMPONENTS]
            if bad or not s.components:
                raise ValueError(f"support components must be among 'x', 'y', got {s.components}")
        self.groups()

    def groups(self) -> list[Group]:
        """Material groups of elements, in subdomain order."""
        subs = self.mesh.subdomains or {}
        if set(self.materials) == {"all"}:
            return [Group("all", self.materials["all"], np.arange(self.mesh.t.shape[1]))]
        unknown = set(self.materials) - set(subs)
        if unknown:
            raise ValueError(f"materials given for unknown subdomains {sorted(unknown)}; the mesh "
                             f"has {sorted(subs) or 'none (use the key all)'}")
        # subdomains sharing one material object form one group: one compiled kernel each
        groups: dict[int, Group] = {}
        for name, mat in self.materials.items():
            elems = np.asarray(subs[name])
            if id(mat) in groups:
                g = groups[id(mat)]
                elems = np.concatenate([g.elements, elems])
                groups[id(mat)] = Group(f"{g.name}+{name}", mat, elems)
            else:
                groups[id(mat)] = Group(name, mat, elems)
        return list(groups.values())

    def constrained(self) -> np.ndarray:
        """Boolean mask (ndof,) of the dofs with a prescribed displacement."""
        mask = np.zeros(2 * self.mesh.p.shape[1], dtype=bool)
        for s in self.supports:
            nodes = self.boundary_nodes(s.boundary)
            for c in s.components:
                mask[2 * nodes + COMPONENTS[c]] = True
        return mask

    def boundary_nodes(self, name: str) -> np.ndarray:
        return np.unique(self.mesh.facets[:, self.mesh.boundaries[name]])

    def prescribed(self, t: float, u: np.ndarray) -> np.ndarray:
        """``u`` with the supports' values at time ``t`` imposed."""
        u = u.copy()
        for s in self.supports:
            nodes = self.boundary_nodes(s.boundary)
            X = self.mesh.p[:, nodes]
            v = s.value(t, X) if callable(s.value) else s.value
            v = np.asarray(v, dtype=float)
            v = np.broadcast_to(v.reshape(2, -1) if v.size > 1 else v, (2, nodes.size))
            for c in s.components:
                k = COMPONENTS[c]
                u[2 * nodes + k] = v[k]
        return u

    def external_force(self, t: float) -> np.ndarray:
        """Nodal external forces (ndof,) of the tractions at time ``t``, N."""
        f = np.zeros(2 * self.mesh.p.shape[1])
        for tr in self.tractions:
            v = np.asarray(tr.value(t) if callable(tr.value) else tr.value, dtype=float)
            f += self._unit_loads(tr.boundary) @ v
        return f * self.thickness

    def _unit_loads(self, name: str) -> np.ndarray:
        cache = self.__dict__.setdefault("_loads", {})
        if name not in cache:
            fb = FacetBasis(self.mesh, ElementVector(ElementQuad1()),
                            facets=self.mesh.boundaries[name])
            cols = [asm(LinearForm(lambda v, w, k=k: v[k]), fb) for k in (0, 1)]
            cache[name] = np.stack(cols, axis=1)
        return cache[name]

    def assembler(self) -> Assembler:
        return Assembler(self.mesh, self.groups(), ~self.constrained(), self.thickness)
