"""Quasi-static implicit solution of a patch: Newton with line search per time step.

At every step ``t_n -> t_n + dt`` the prescribed displacements of the constraints are
set, and the free coordinates solve ``r = Q_f^T (f_int(x) - f_ext) = 0`` with the
consistent tangent (elements: :mod:`smcsim.patches.elements`; ply: :mod:`material`).
The viscous matrix stress uses the strain of the last converged step, and damage
starts from its converged value, so the update is backward Euler in time and damage
never decreases. A Newton step is damped by backtracking on the residual norm
(halving up to 6 times); a step whose Newton iterations fail is cut in half, down to
``dt / 2^max_cuts``, before :class:`PatchSolverError` reports the failure.

External nodal forces (e.g. the pressure and friction of the SMC during co-molding)
enter as ``NodalLoad`` objects or as an ``external_forces (n, 3)`` array per step.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse.linalg as spla

from smcsim.core import validate
from smcsim.patches.constraints import ConstrainedBasis, Constraint, NodalLoad
from smcsim.patches.elements import MembraneElements
from smcsim.patches.material import PatchMaterial, ply_stress_and_tangent
from smcsim.patches.mesh import PatchMesh

__all__ = ["PatchModel", "PatchSolverError", "PatchState", "StepReport"]


class PatchSolverError(RuntimeError):
    """A step did not converge even with the smallest allowed time step."""


@dataclass(frozen=True)
class PatchState:
    """Converged state: ``time`` s, node ``positions (n, 3)`` m, Gauss-point ``strain
    (e, q, 3)`` (Voigt Green strain in the material frame), ``damage (e, q, 2)`` (D_M,
    D_S), ``stress (e, q, 3)`` (second Piola-Kirchhoff ply stress, Pa) and the internal
    nodal ``forces (n, 3)`` in N."""

    time: float
    positions: np.ndarray
    strain: np.ndarray
    damage: np.ndarray
    stress: np.ndarray
    forces: np.ndarray


@dataclass(frozen=True)
class StepReport:
    """Newton iterations, time-step cuts and the final residual norm (N) of a step."""

    iterations: int
    cuts: int
    residual: float


class PatchModel:
    """A meshed patch with its material, constraints and loads (module docstring).

    ``temperature`` in K: a float or one value per element (e,). ``planar = True`` holds
    every node along z that no constraint holds there already (a flat membrane has no
    stiffness out of its plane before it is loaded there). Elements so large that
    softening would snap back are refused (:meth:`PatchMaterial.check_element_size`).
    """

    def __init__(
        self,
        mesh: PatchMesh,
        material: PatchMaterial,
        constraints: Sequence[Constraint],
        *,
        loads: Sequence[NodalLoad] = (),
        temperature: float | np.ndarray = 293.15,
        planar: bool = True,
        relative_tolerance: float = 1e-8,
        max_iterations: int = 30,
        max_cuts: int = 8,
    ) -> None:
        self.mesh = mesh
        self.material = material
        self.elements = MembraneElements.build(mesh)
        element_temperature = np.broadcast_to(
            np.asarray(temperature, dtype=float), (mesh.element_count,)
        )
        validate.positive("temperature", element_temperature, "K")
        lengths = self.elements.characteristic_lengths
        for value in np.unique(element_temperature):
            material.check_element_size(float(lengths[element_temperature == value].max()), value)
        points = self.elements.weights.shape[1]
        self.temperature = element_temperature
        self.properties = material.properties(np.repeat(element_temperature, points))
        self._lengths = np.repeat(lengths, points)
        constraints = list(constraints)
        if planar:  # z held wherever no constraint holds it already
            held = np.zeros(mesh.node_count, dtype=bool)
            for constraint in constraints:
                if abs(constraint.direction[2]) > 1.0 - 1e-12:
                    held[constraint.nodes] = True
            constraints.append(Constraint(np.flatnonzero(~held), (0.0, 0.0, 1.0), name="planar"))
        self.constraints = constraints
        self.loads = list(loads)
        self.basis = ConstrainedBasis(mesh.node_count, constraints)
        self.relative_tolerance = float(relative_tolerance)
        self.max_iterations = int(max_iterations)
        self.max_cuts = int(max_cuts)

    def initial_state(self) -> PatchState:
        shape = self.elements.weights.shape
        return PatchState(
            0.0, self.mesh.nodes.copy(), np.zeros((*shape, 3)), np.zeros((*shape, 2)),
            np.zeros((*shape, 3)), np.zeros_like(self.mesh.nodes),
        )  # fmt: skip

    def evaluate(self, positions: np.ndarray, state: PatchState, dt: float):
        """Internal forces (n, 3), stress (e, q, 3), damage (e, q, 2), strain and the
        material tangent at ``positions`` after a step of ``dt`` from ``state``."""
        shape = self.elements.weights.shape
        deformation = self.elements.deformation_gradients(positions)
        strain = MembraneElements.green_strains(deformation)
        stress, damage, _, tangent = ply_stress_and_tangent(
            strain.reshape(-1, 3), state.strain.reshape(-1, 3), dt,
            state.damage.reshape(-1, 2), self.properties, self._lengths,
        )  # fmt: skip
        thickness = self.material.thickness
        stress = stress.reshape((*shape, 3))
        forces = self.elements.internal_forces(deformation, thickness * stress)
        return (
            forces, stress, damage.reshape((*shape, 2)), strain, deformation,
            thickness * tangent.reshape((*shape, 3, 3)),
        )  # fmt: skip

    def external_forces(self, time: float) -> np.ndarray:
        forces = np.zeros((self.mesh.node_count, 3))
        for load in self.loads:
            forces += load.forces(time, self.mesh.node_count)
        return forces

    def _newton(self, state: PatchState, time: float, dt: float, external: np.ndarray):
        basis = self.basis
        rotated = basis.to_rotated(state.positions - self.mesh.nodes)
        rotated[basis.prescribed] = basis.prescribed_values(time)
        free = basis.free
        external_rotated = basis.to_rotated(external)

        def residual_at(coordinates):
            positions = self.mesh.nodes + basis.to_global(coordinates)
            result = self.evaluate(positions, state, dt)
            residual = basis.to_rotated(result[0])[free] - external_rotated[free]
            return residual, result, positions

        residual, result, positions = residual_at(rotated)
        scale = max(np.linalg.norm(result[0]), np.linalg.norm(external), 1e-30)
        for iteration in range(self.max_iterations + 1):
            norm = np.linalg.norm(residual)
            if norm <= self.relative_tolerance * scale or not free.size:
                return result, positions, iteration, norm
            if iteration == self.max_iterations:
                break
            _, _, _, _, deformation, moduli = result
            stiffness = self.elements.tangent(
                deformation, result[1] * self.material.thickness, moduli
            )
            rotated_stiffness = (basis.rotation.T @ stiffness @ basis.rotation).tocsc()
            matrix = rotated_stiffness[free][:, free]
            with np.errstate(all="ignore"):
                correction = spla.spsolve(matrix, -residual)
            if not np.all(np.isfinite(correction)):
                break
            fraction = 1.0
            for _ in range(7):
                trial = rotated.copy()
                trial[free] += fraction * correction
                new_residual, new_result, new_positions = residual_at(trial)
                if np.linalg.norm(new_residual) < (1.0 - 1e-4 * fraction) * norm:
                    break
                fraction *= 0.5
            else:
                break  # no descent along the Newton direction: cut the time step
            rotated, residual, result, positions = trial, new_residual, new_result, new_positions
            scale = max(scale, np.linalg.norm(result[0]))
        return None, None, self.max_iterations, float(np.linalg.norm(residual))

    def step(
        self, state: PatchState, dt: float, external_forces: np.ndarray | None = None
    ) -> tuple[PatchState, StepReport]:
        """Advance ``state`` by ``dt`` s (cut in halves where Newton fails)."""
        remaining, cuts, iterations, current = dt, 0, 0, state
        size = dt
        while remaining > 1e-12 * dt:
            size = min(size, remaining)
            time = current.time + size
            external = self.external_forces(time)
            if external_forces is not None:
                external = external + external_forces
            result, positions, count, norm = self._newton(current, time, size, external)
            iterations += count
            if result is None:
                if cuts >= self.max_cuts:
                    raise PatchSolverError(
                        f"the patch step at t = {time:.6g} s did not converge in "
                        f"{self.max_iterations} Newton iterations even with dt = {size:.3g} s "
                        f"(residual {norm:.3g} N)"
                    )
                cuts += 1
                size *= 0.5
                continue
            forces, stress, damage, strain, _, _ = result
            current = replace(
                current, time=time, positions=positions, strain=strain, damage=damage,
                stress=stress, forces=forces,
            )  # fmt: skip
            remaining -= size
        return current, StepReport(iterations, cuts, norm)

    def reaction(self, state: PatchState, nodes: np.ndarray, direction) -> float:
        """Total internal force (N) of ``nodes`` along ``direction``: the force the
        constraints exert on the patch there (its reaction)."""
        unit = np.asarray(direction, dtype=float)
        return float(np.sum(state.forces[nodes] @ (unit / np.linalg.norm(unit))))
