"""Boundary conditions of a patch: prescribed motion along directions, fixed sets, loads.

A :class:`Constraint` prescribes the displacement of a node set along one direction d
(unit, 3D): ``u . d = value(t)`` m, with ``value`` the product of ``amplitude`` and a
piecewise linear time table (so displacement control, hold and unloading are one
table). Fixing a set is three constraints along x, y and z with value 0. Directions
at one node need not be the coordinate axes (a clamp that holds a node along the tows
only), so the solver works in a rotated nodal basis: per node an orthonormal frame
``Q (3, 3)`` whose first columns span the constrained directions; the remaining
columns are the free degrees of freedom.

A :class:`NodalLoad` applies a total force ``amplitude * table(t)`` in N along a
direction, shared equally by the nodes of a set (force control).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from smcsim.core import validate

__all__ = ["ConstrainedBasis", "Constraint", "NodalLoad", "TimeTable", "fixed"]


@dataclass(frozen=True)
class TimeTable:
    """Piecewise linear factor of time: ``times (m,)`` in s, increasing, and ``values
    (m,)``; constant outside the table."""

    times: tuple[float, ...] = (0.0, 1.0)
    values: tuple[float, ...] = (0.0, 1.0)

    def __post_init__(self) -> None:
        times = validate.increasing("TimeTable.times", np.asarray(self.times, dtype=float), "s")
        if times.size < 1:
            raise validate.error("len(TimeTable.times)", 0, "empty", "at least one time")
        values = validate.finite_array(
            "TimeTable.values", np.asarray(self.values, dtype=float), times.shape
        )
        object.__setattr__(self, "times", tuple(times.tolist()))
        object.__setattr__(self, "values", tuple(values.tolist()))

    def __call__(self, time: float) -> float:
        return float(np.interp(time, self.times, self.values))

    @property
    def end_time(self) -> float:
        return self.times[-1]


def _unit(direction: Sequence[float], what: str) -> np.ndarray:
    vector = validate.finite_array(f"{what}.direction", np.asarray(direction, dtype=float), (3,))
    norm = np.linalg.norm(vector)
    if not (np.isfinite(norm) and norm > 0.0):
        raise validate.error(f"{what}.direction", vector, "zero", "a nonzero 3-vector")
    return vector / norm


@dataclass(frozen=True)
class Constraint:
    """``u . direction = amplitude * table(t)`` (m) on the nodes ``nodes``."""

    nodes: np.ndarray
    direction: tuple[float, float, float]
    amplitude: float = 0.0
    table: TimeTable = TimeTable()
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "nodes", np.unique(np.asarray(self.nodes, dtype=np.int64)))
        object.__setattr__(self, "direction", tuple(_unit(self.direction, "Constraint")))
        validate.finite("Constraint.amplitude", self.amplitude, "m")

    def value(self, time: float) -> float:
        return self.amplitude * self.table(time)


def fixed(nodes: np.ndarray, name: str = "fixed") -> list[Constraint]:
    """Three constraints holding ``nodes`` in place."""
    return [Constraint(nodes, tuple(axis), name=name) for axis in np.eye(3)]


@dataclass(frozen=True)
class NodalLoad:
    """Total force ``amplitude * table(t)`` in N along ``direction``, split equally over
    ``nodes``."""

    nodes: np.ndarray
    direction: tuple[float, float, float]
    amplitude: float
    table: TimeTable = TimeTable()
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "nodes", np.unique(np.asarray(self.nodes, dtype=np.int64)))
        object.__setattr__(self, "direction", tuple(_unit(self.direction, "NodalLoad")))

    def forces(self, time: float, node_count: int) -> np.ndarray:
        forces = np.zeros((node_count, 3))
        share = self.amplitude * self.table(time) / len(self.nodes)
        forces[self.nodes] += share * np.asarray(self.direction)
        return forces


class ConstrainedBasis:
    """Nodal frames that split the 3n displacements into prescribed and free parts.

    ``rotation`` (3n, 3n) sparse block diagonal maps rotated coordinates q to global
    displacements ``u = Q q``; ``prescribed`` indexes the rotated coordinates that
    the constraints set and ``free`` the others. Raises ``ValueError`` when the
    directions at a node are linearly dependent (two constraints on the same motion).
    """

    def __init__(self, node_count: int, constraints: Sequence[Constraint]) -> None:
        constraints = list(constraints)
        membership = np.zeros((node_count, len(constraints)), dtype=bool)
        for index, constraint in enumerate(constraints):
            if constraint.nodes.size and constraint.nodes.max() >= node_count:
                raise validate.error(
                    f"constraints[{index}].nodes",
                    int(constraint.nodes.max()),
                    f"outside the mesh, constraint {constraint.name!r}",
                    f"node numbers in [0, {node_count})",
                )
            membership[constraint.nodes, index] = True
        frames = np.tile(np.eye(3), (node_count, 1, 1))
        dofs, owners, rows, cols, data = [], [], [], [], []
        entry_count = 0
        # nodes with the same constraints share one frame: one QR per distinct set
        signatures, group = np.unique(membership, axis=0, return_inverse=True)
        groups = _members(group.ravel(), len(signatures))
        for signature, nodes in zip(signatures, groups, strict=True):
            members = np.flatnonzero(signature)
            count = members.size
            if count == 0:
                continue
            stacked = np.array([constraints[k].direction for k in members])
            if count > 3 or np.linalg.matrix_rank(stacked, tol=1e-8) < count:
                names = ", ".join(constraints[k].name or str(k) for k in members)
                raise validate.error(
                    f"constraints at node {int(nodes[0])}",
                    names,
                    f"{count} constraints along linearly dependent directions",
                    "at most 3 constraints per node, along independent directions",
                )
            frame, _ = np.linalg.qr(np.concatenate([stacked.T, np.eye(3)], axis=1)[:, :3])
            frames[nodes] = frame
            # q_c = (D^T Q_c)^-1 (D^T u): rotated dof (node, a) from entry (node, b)
            inverse = np.linalg.inv(stacked @ frame[:, :count])
            entries = entry_count + np.arange(nodes.size * count).reshape(nodes.size, count)
            entry_count += entries.size
            node_dofs = 3 * nodes[:, None] + np.arange(count)
            dofs.append(node_dofs.ravel())
            owners.append(np.broadcast_to(members, entries.shape).ravel())
            rows.append(np.repeat(node_dofs, count, axis=1).ravel())
            cols.append(np.tile(entries, (1, count)).ravel())
            data.append(np.broadcast_to(inverse.ravel(), (nodes.size, count * count)).ravel())
        self.frames = frames
        self.node_count = node_count
        self._constraints = constraints
        prescribed = np.zeros(3 * node_count, dtype=bool)
        if dofs:
            prescribed[np.concatenate(dofs)] = True
        self.prescribed = np.flatnonzero(prescribed)
        self.free = np.flatnonzero(~prescribed)
        self._owners = np.concatenate(owners) if owners else np.zeros(0, dtype=np.int64)
        map_rows = np.searchsorted(self.prescribed, np.concatenate(rows)) if rows else []
        self._values_map = sp.csr_matrix(
            (
                np.concatenate(data) if data else [],
                (map_rows, np.concatenate(cols) if cols else []),
            ),
            shape=(self.prescribed.size, entry_count),
        )
        block = np.arange(3 * node_count).reshape(node_count, 3)
        self.rotation = sp.csr_matrix(
            (frames.ravel(), (np.repeat(block, 3, axis=1).ravel(), np.tile(block, (1, 3)).ravel())),
            shape=(3 * node_count, 3 * node_count),
        )

    def prescribed_values(self, time: float) -> np.ndarray:
        """Rotated prescribed coordinates (len(prescribed),) at ``time``: the node's
        constrained directions d_k span the first columns of its frame Q, so
        ``q_c = (D^T Q_c)^-1 values`` for the prescribed ``values = D^T u``."""
        values = np.array([c.value(time) for c in self._constraints])
        return self._values_map @ values[self._owners] if self._owners.size else np.zeros(0)

    def to_global(self, rotated: np.ndarray) -> np.ndarray:
        """Global displacements (n, 3) from rotated coordinates (3n,)."""
        return (self.rotation @ rotated).reshape(-1, 3)

    def to_rotated(self, vector: np.ndarray) -> np.ndarray:
        """Rotated components (3n,) of a global nodal field (n, 3) (forces or motions)."""
        return self.rotation.T @ np.asarray(vector).reshape(-1)


def _members(group: np.ndarray, count: int) -> list[np.ndarray]:
    """Indices of each of the ``count`` groups in the labels ``group`` (n,)."""
    order = np.argsort(group, kind="stable")
    bounds = np.searchsorted(group[order], np.arange(count + 1))
    return [order[bounds[k] : bounds[k + 1]] for k in range(count)]
