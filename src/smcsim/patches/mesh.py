"""Patch meshes: flat or curved membranes of 3-node triangles or 4-node quadrilaterals.

A :class:`PatchMesh` holds the reference (undeformed) node positions ``nodes (n, 3)`` in
m, the element connectivity ``elements (e, 3)`` (triangles) or ``(e, 4)``
(quadrilaterals, counter-clockwise seen from the element normal), the reference fiber
direction p_F per element ``fiber_directions (e, 3)`` (unit, tangent to the element),
and named node sets for boundary conditions.

Meshes are built in code (:func:`rectangle`) or read through meshio
(:func:`from_meshio`: any format meshio reads, with "triangle" or "quad" cells).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smcsim.core import validate

__all__ = ["ELEMENT_KINDS", "PatchMesh", "fiber_direction", "from_meshio", "rectangle"]

ELEMENT_KINDS = {3: "triangle", 4: "quad"}


def fiber_direction(angle_deg: float) -> np.ndarray:
    """Unit direction (3,) in the x-y plane at ``angle_deg`` degrees from x towards y."""
    angle = np.deg2rad(float(angle_deg))
    return np.array([np.cos(angle), np.sin(angle), 0.0])


@dataclass(frozen=True)
class PatchMesh:
    """Reference mesh of a patch (module docstring).

    ``nodes (n, 3)`` m; ``elements (e, k)`` int with k = 3 or 4; ``fiber_directions
    (e, 3)`` unit vectors (a single (3,) direction is broadcast to all elements; the
    component along the element normal is removed); ``node_sets`` maps a name to node
    indices.
    """

    nodes: np.ndarray
    elements: np.ndarray
    fiber_directions: np.ndarray
    node_sets: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        nodes = validate.finite_array("PatchMesh.nodes", self.nodes, ("n", 3), "m")
        elements = np.ascontiguousarray(self.elements, dtype=np.int64)
        if elements.ndim != 2 or elements.shape[1] not in ELEMENT_KINDS or len(elements) == 0:
            raise validate.error(
                "PatchMesh.elements.shape",
                elements.shape,
                "wrong shape",
                "(e, 3) or (e, 4) with e >= 1",
            )
        validate.integer_array(
            "PatchMesh.elements", elements, lower=0, upper=len(nodes), upper_closed=False
        )
        given = np.broadcast_to(np.asarray(self.fiber_directions, dtype=float), (len(elements), 3))
        normals = self.reference_normals(nodes, elements)
        directions = given - np.sum(given * normals, axis=1)[:, None] * normals
        length = np.linalg.norm(directions, axis=1)
        if not np.all(length > 1e-9):
            bad = int(np.argmin(length))
            raise validate.error(
                f"PatchMesh.fiber_directions[{bad}]",
                given[bad],
                f"no component in the plane of element {bad}: the fiber direction must be "
                "tangent to the patch",
                "a direction not normal to the element",
            )
        sets = {}
        for name, indices in self.node_sets.items():
            indices = np.unique(np.asarray(indices, dtype=np.int64))
            validate.integer_array(
                f"PatchMesh.node_sets[{name!r}]",
                indices,
                lower=0,
                upper=len(nodes),
                upper_closed=False,
            )
            sets[name] = indices
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "elements", elements)
        object.__setattr__(self, "fiber_directions", directions / length[:, None])
        object.__setattr__(self, "node_sets", sets)

    @staticmethod
    def reference_normals(nodes: np.ndarray, elements: np.ndarray) -> np.ndarray:
        """Unit normals (e, 3) of the elements: the cross product of the diagonals
        (quadrilaterals) or of two edges (triangles)."""
        corners = nodes[elements]
        if elements.shape[1] == 4:
            normal = np.cross(corners[:, 2] - corners[:, 0], corners[:, 3] - corners[:, 1])
        else:
            normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        length = np.linalg.norm(normal, axis=1)
        if not np.all(length > 0.0):
            bad = int(np.argmin(length))
            raise validate.error(
                f"PatchMesh.elements[{bad}]",
                elements[bad],
                "degenerate: zero area",
                "an element of nonzero area",
            )
        return normal / length[:, None]

    @property
    def kind(self) -> str:
        """``"triangle"`` or ``"quad"``."""
        return ELEMENT_KINDS[self.elements.shape[1]]

    @property
    def node_count(self) -> int:
        return len(self.nodes)

    @property
    def element_count(self) -> int:
        return len(self.elements)

    def node_set(self, name: str) -> np.ndarray:
        """Node indices of the set ``name`` (``KeyError`` listing the sets otherwise)."""
        try:
            return self.node_sets[name]
        except KeyError:
            raise KeyError(
                f"node set {name!r} is not in the mesh; sets: {', '.join(self.node_sets) or 'none'}"
            ) from None

    def nodes_in_box(self, lower, upper, tolerance: float = 1e-9) -> np.ndarray:
        """Indices of the nodes inside the box ``[lower, upper]`` (m; 2 or 3 components,
        z unbounded for 2), widened by ``tolerance`` m."""
        lower = np.asarray(lower, dtype=float)
        upper = np.asarray(upper, dtype=float)
        if lower.shape not in ((2,), (3,)):
            raise validate.error("lower.shape", lower.shape, "wrong shape", "(2,) or (3,)")
        validate.array_shape("upper", upper, lower.shape)
        if np.any(upper < lower):
            i = int(np.argmax(upper < lower))
            raise validate.error(
                f"upper[{i}]",
                float(upper[i]),
                "below lower",
                f">= lower[{i}] = {float(lower[i])!r} m",
                "m",
            )
        k = lower.size
        inside = np.all(
            (self.nodes[:, :k] >= lower - tolerance) & (self.nodes[:, :k] <= upper + tolerance),
            axis=1,
        )
        return np.flatnonzero(inside)

    def with_node_sets(self, **sets: np.ndarray) -> PatchMesh:
        """A copy with the node sets ``sets`` added (or replaced)."""
        return PatchMesh(
            self.nodes, self.elements, self.fiber_directions, dict(self.node_sets) | sets
        )


def rectangle(
    length: float,
    width: float,
    nx: int,
    ny: int,
    *,
    kind: str = "quad",
    fiber_angle: float = 0.0,
    origin: tuple[float, float] = (0.0, 0.0),
) -> PatchMesh:
    """Structured mesh of the rectangle ``[x0, x0 + length] x [y0, y0 + width]`` (m) in
    the plane z = 0 with ``nx x ny`` cells, quadrilaterals or (``kind = "triangle"``) each
    cell split into two triangles along its rising diagonal; fibers at ``fiber_angle``
    degrees from x. Node sets: ``left``, ``right``, ``bottom``, ``top`` (the edges
    x = x0, x = x0 + length, y = y0, y = y0 + width) and ``all``.
    """
    validate.positive("rectangle length", length, "m")
    validate.positive("rectangle width", width, "m")
    nx = validate.integer_in_range("rectangle nx", nx, lower=1)
    ny = validate.integer_in_range("rectangle ny", ny, lower=1)
    validate.one_of("rectangle kind", kind, ("quad", "triangle"))
    x = origin[0] + np.linspace(0.0, length, nx + 1)
    y = origin[1] + np.linspace(0.0, width, ny + 1)
    gx, gy = np.meshgrid(x, y, indexing="xy")
    nodes = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    index = np.arange(gx.size).reshape(ny + 1, nx + 1)
    a, b = index[:-1, :-1].ravel(), index[:-1, 1:].ravel()
    c, d = index[1:, 1:].ravel(), index[1:, :-1].ravel()
    if kind == "quad":
        elements = np.column_stack([a, b, c, d])
    else:
        elements = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    sets = {
        "left": index[:, 0],
        "right": index[:, -1],
        "bottom": index[0, :],
        "top": index[-1, :],
        "all": index.ravel(),
    }
    return PatchMesh(nodes, elements, fiber_direction(fiber_angle), sets)


def from_meshio(
    path: str | Path, *, fiber_direction_vector=(1.0, 0.0, 0.0), scale: float = 1.0
) -> PatchMesh:
    """Read a membrane mesh with meshio (all "triangle" or all "quad" cells; other cell
    types are ignored). ``scale`` converts the file's length unit to m (1e-3 for mm).
    A cell field ``fiber_direction`` (e, 3) overrides ``fiber_direction_vector``; point
    sets of the file (``point_sets``) become node sets.
    """
    import meshio

    mesh = meshio.read(path)
    blocks = [(i, b) for i, b in enumerate(mesh.cells) if b.type in ("triangle", "quad")]
    kinds = {b.type for _, b in blocks}
    if len(kinds) != 1:
        raise validate.error(
            f"cell types of {path}",
            sorted(kinds),
            "not one of triangle, quad" if kinds else "no triangle or quad cells",
            "only triangle or only quad cells",
        )
    elements = np.concatenate([b.data for _, b in blocks])
    directions = np.asarray(fiber_direction_vector, dtype=float)
    if "fiber_direction" in mesh.cell_data:
        directions = np.concatenate([mesh.cell_data["fiber_direction"][i] for i, _ in blocks])
    points = np.zeros((len(mesh.points), 3))
    points[:, : mesh.points.shape[1]] = mesh.points
    sets = {name: np.asarray(v) for name, v in getattr(mesh, "point_sets", {}).items()}
    return PatchMesh(points * float(scale), elements, directions, sets)
