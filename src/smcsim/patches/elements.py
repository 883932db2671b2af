"""Total-Lagrangian membrane elements: kinematics, internal forces and tangent stiffness.

Each element gets an orthonormal reference frame in its plane whose first axis is the
reference fiber direction p_F and whose second is ``n x p_F`` (n the element normal),
so every strain and stress component below is in the material frame (1 = fiber,
2 = transverse in the plane). With the reference gradients ``G_a = dN_a/dX`` (2,) of
the shape functions at a Gauss point, the membrane deformation gradient (3 x 2) and
the Green-Lagrange strain (thesis 2.78 - 2.80) are

    F = sum_a x_a (x) G_a,        E = (F^T F - I) / 2,

in Voigt form ``e = (E_11, E_22, 2 E_12)``. For the membrane force resultant
``n = (N_11, N_22, N_12)`` in N/m (the second Piola-Kirchhoff stress integrated
through the thickness), the internal nodal forces and the tangent are

    f_a = sum_g w_g F N G_a                                      (3,) per node
    K_ab = sum_g w_g [ B_a^T (dn/de) B_b + (G_a . N G_b) I_3 ]   (3, 3) per node pair

with ``B_a`` (3 x 3) the derivative of e with respect to x_a and ``w_g`` the Gauss
weight times the reference Jacobian (m^2). Triangles use one Gauss point (constant
strain), quadrilaterals 2 x 2 (bilinear). All kernels are batched over Gauss points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from smcsim.core import validate
from smcsim.patches.mesh import PatchMesh

__all__ = ["MembraneElements"]

_GAUSS = 1.0 / np.sqrt(3.0)
_QUAD_POINTS = np.array(
    [[-_GAUSS, -_GAUSS], [_GAUSS, -_GAUSS], [_GAUSS, _GAUSS], [-_GAUSS, _GAUSS]]
)


def _shape_derivatives(kind: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parent-element derivatives ``dN/dr (q, k, 2)``, weights (q,) and shape values
    ``N (q, k)`` at the q Gauss points."""
    if kind == "triangle":
        derivatives = np.array([[[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]]])
        return derivatives, np.array([0.5]), np.full((1, 3), 1.0 / 3.0)
    r, s = _QUAD_POINTS[:, 0], _QUAD_POINTS[:, 1]
    signs_r = np.array([-1.0, 1.0, 1.0, -1.0])
    signs_s = np.array([-1.0, -1.0, 1.0, 1.0])
    dr = 0.25 * signs_r[None, :] * (1.0 + signs_s[None, :] * s[:, None])
    ds = 0.25 * signs_s[None, :] * (1.0 + signs_r[None, :] * r[:, None])
    values = 0.25 * (1.0 + signs_r[None, :] * r[:, None]) * (1.0 + signs_s[None, :] * s[:, None])
    return np.stack([dr, ds], axis=-1), np.ones(4), values


@dataclass(frozen=True)
class MembraneElements:
    """Reference geometry of a :class:`PatchMesh` at its Gauss points.

    ``gradients (e, q, k, 2)``: ``G_a`` in the material frame (1/m); ``weights (e, q)``:
    reference area per Gauss point (m^2); ``frames (e, 2, 3)``: the reference fiber and
    transverse directions; ``areas (e,)`` reference element areas (m^2).
    """

    mesh: PatchMesh
    gradients: np.ndarray
    weights: np.ndarray
    frames: np.ndarray
    areas: np.ndarray

    @classmethod
    def build(cls, mesh: PatchMesh) -> MembraneElements:
        derivatives, parent_weights, _ = _shape_derivatives(mesh.kind)
        corners = mesh.nodes[mesh.elements]  # (e, k, 3)
        normals = PatchMesh.reference_normals(mesh.nodes, mesh.elements)
        first = mesh.fiber_directions
        second = np.cross(normals, first)
        frames = np.stack([first, second], axis=1)  # (e, 2, 3)
        local = np.einsum("ekx,eix->eki", corners - corners[:, :1], frames)  # (e, k, 2)
        jacobian = np.einsum("eki,qkr->eqir", local, derivatives)  # dX_i/dr_r
        determinant = np.linalg.det(jacobian)
        if not np.all(determinant > 0.0):
            bad = int(np.argmin(determinant.min(axis=1)))
            raise validate.error(
                f"PatchMesh.elements[{bad}]",
                mesh.elements[bad],
                "inverted or degenerate: the nodes must run counter-clockwise about the "
                "element normal",
                "counter-clockwise nodes and a nonzero area",
            )
        inverse = np.linalg.inv(jacobian)  # dr_r/dX_i
        gradients = np.einsum("qkr,eqri->eqki", derivatives, inverse)
        weights = determinant * parent_weights[None, :]
        return cls(mesh, gradients, weights, frames, weights.sum(axis=1))

    @property
    def characteristic_lengths(self) -> np.ndarray:
        """``l_c = sqrt(A)`` per element (m), the length of the damage regularisation."""
        return np.sqrt(self.areas)

    @property
    def dof_count(self) -> int:
        return 3 * self.mesh.node_count

    def deformation_gradients(self, positions: np.ndarray) -> np.ndarray:
        """``F (e, q, 3, 2)`` for current node positions ``positions (n, 3)`` in m."""
        current = positions[self.mesh.elements]  # (e, k, 3)
        return np.einsum("ekx,eqki->eqxi", current, self.gradients)

    @staticmethod
    def green_strains(deformation: np.ndarray) -> np.ndarray:
        """Voigt Green-Lagrange strains ``(E_11, E_22, 2 E_12)`` (..., 3) from F (..., 3, 2)."""
        c = np.einsum("...xi,...xj->...ij", deformation, deformation)
        return np.stack([0.5 * (c[..., 0, 0] - 1.0), 0.5 * (c[..., 1, 1] - 1.0), c[..., 0, 1]], -1)

    def _strain_derivatives(self, deformation: np.ndarray) -> np.ndarray:
        """``B (e, q, 3, k, 3)``: derivative of the Voigt strain by the node positions."""
        g = self.gradients
        f1, f2 = deformation[..., 0], deformation[..., 1]  # (e, q, 3)
        b11 = g[..., 0, None] * f1[:, :, None, :]
        b22 = g[..., 1, None] * f2[:, :, None, :]
        b12 = g[..., 1, None] * f1[:, :, None, :] + g[..., 0, None] * f2[:, :, None, :]
        return np.stack([b11, b22, b12], axis=2)

    def internal_forces(self, deformation: np.ndarray, resultants: np.ndarray) -> np.ndarray:
        """Nodal internal forces (n, 3) in N from F (e, q, 3, 2) and ``n (e, q, 3)`` N/m."""
        tensor = _voigt_to_tensor(resultants)  # (e, q, 2, 2)
        per_node = np.einsum(
            "eq,eqxi,eqij,eqkj->ekx", self.weights, deformation, tensor, self.gradients
        )
        forces = np.zeros((self.mesh.node_count, 3))
        np.add.at(forces, self.mesh.elements, per_node)
        return forces

    def tangent(
        self, deformation: np.ndarray, resultants: np.ndarray, moduli: np.ndarray
    ) -> sp.csr_matrix:
        """Tangent stiffness (3n, 3n) in N/m from F, ``n (e, q, 3)`` and the material
        tangent ``dn/de (e, q, 3, 3)`` (N/m per unit Voigt strain)."""
        b = self._strain_derivatives(deformation)  # (e, q, 3, k, 3)
        material = np.einsum("eq,eqvax,eqvw,eqwby->eaxby", self.weights, b, moduli, b)
        tensor = _voigt_to_tensor(resultants)
        geometric = np.einsum(
            "eq,eqai,eqij,eqbj->eab", self.weights, self.gradients, tensor, self.gradients
        )
        k = self.mesh.elements.shape[1]
        blocks = material + geometric[:, :, None, :, None] * np.eye(3)[None, None, :, None, :]
        dofs = (3 * self.mesh.elements[:, :, None] + np.arange(3)).reshape(-1, 3 * k)
        rows = np.repeat(dofs, 3 * k, axis=1).ravel()
        cols = np.tile(dofs, (1, 3 * k)).ravel()
        size = self.dof_count
        return sp.csr_matrix((blocks.reshape(-1), (rows, cols)), shape=(size, size))


def _voigt_to_tensor(voigt: np.ndarray) -> np.ndarray:
    """(..., 3) ``(a_11, a_22, a_12)`` -> symmetric (..., 2, 2)."""
    return np.stack(
        [
            np.stack([voigt[..., 0], voigt[..., 2]], -1),
            np.stack([voigt[..., 2], voigt[..., 1]], -1),
        ],
        -2,
    )
