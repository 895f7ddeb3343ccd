r"""Inner products on the free dofs of the full model, for :func:`rom.reduction.pod.pod`.

- :func:`mass_product`: the :math:`L^2` product :math:`\int u\cdot v\,dX` (vector Q1 mass
  matrix): a mesh-independent norm of the displacement.
- :func:`energy_product`: the initial tangent stiffness :math:`K_0` (relaxed, passive, at
  zero displacement): the linearised strain energy. With a bulk modulus :math:`10^5` times the
  shear modulus it weights the element dilatations heavily, which is what the pressure needs.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from skfem import BilinearForm, CellBasis, ElementQuad1, ElementVector, asm

from fullfe.fem.quasistatic import SLOW


def mass_product(problem) -> sp.csr_matrix:
    """Vector Q1 mass matrix restricted to the free dofs (dof ``2*node + component``)."""
    basis = CellBasis(problem.mesh, ElementVector(ElementQuad1()), intorder=2)

    @BilinearForm
    def mass(u, v, w):
        return u[0] * v[0] + u[1] * v[1]

    free = ~problem.constrained()
    return asm(mass, basis).tocsr()[free][:, free]


def energy_product(problem) -> sp.csr_matrix:
    """Free-free tangent at zero displacement and activation, relaxed (``dt`` -> infinity)."""
    asm_ = problem.assembler()
    u = np.zeros(asm_.ndof)
    _, K, _ = asm_.residual_tangent(u, asm_.init_states(u), SLOW, 0.0)
    return 0.5 * (K + K.T)
