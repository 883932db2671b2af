"""Charges and inserts: stacks of SMC plies as boxes or prisms, boxes that block cavity volume.

A :class:`Stack` is a box ``origin (x, y, z)`` (lower corner) + ``size (lx, ly, lz)`` (m)
with its own initial temperature (K). Its material is the part of the box that lies in the
open cavity. A :class:`PolygonStack` is a prism: a polygon footprint ``vertices (n, 2)``
(m) of ``thickness`` (m) above ``origin_z`` (m), plain or draped as a stack; it goes
wherever a :class:`Stack` goes (:func:`check_charges`,
:func:`~smcsim.geometry.fractions.stack_fractions`), with ``origin``, ``size`` and
``top_corner`` those of its bounding box and :meth:`PolygonStack.contains` its footprint
(a crossing-number point-in-polygon test, vectorised over the points, closed: points on an
edge are in). A plain stack must lie inside the cavity entirely; a stack with
``fills_cavity=True`` (as made by :func:`stack_below_height`) may reach below the lower
mold, above the upper one and outside the outline, and fills the cavity from the lower
mold up to the box top or the upper mold, whichever is lower; so it is never thicker than
the gap. An :class:`Insert` is a box that rests on the lower mold (a metal insert: its
bottom at or below the lower mold over its whole footprint, its top below the upper mold);
it closes its volume for the flow, and the flow solver sees the cavity's lower bound
raised to its top in its footprint
(:func:`~smcsim.geometry.fractions.column_bounds`).

:func:`check_charges` raises ``ValueError`` before any computation for a box outside the
mold, a stack thicker than the gap, a box outside the cavity, an insert that floats above
the lower mold or reaches the upper mold, and overlapping boxes.
The mold surfaces are bilinear between raster nodes, so their extremes over a footprint
lie at the footprint corners or on raster lines; the checks sample exactly those points.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from smcsim.core import validate
from smcsim.geometry.mold import Mold

__all__ = [
    "Charge",
    "Insert",
    "PolygonStack",
    "Stack",
    "charge_points",
    "check_charges",
    "check_inserts_disjoint",
    "footprint_points",
    "polygon_overlap_area",
    "stack_below_height",
]

_TOLERANCE = 1e-9
"""Relative slack (of the mold's largest extent) for touching boxes and surfaces."""


def _triple(name: str, values: Sequence[float], check) -> tuple[float, float, float]:
    """Three values (x, y, z) in m, each passed through ``check`` (a validate function)."""
    array = validate.array_shape(name, values, (3,))
    return tuple(check(name, array, "m").tolist())


@dataclass(frozen=True, kw_only=True)
class _Box:
    origin: tuple[float, float, float]
    size: tuple[float, float, float]

    def __post_init__(self) -> None:
        name = type(self).__name__
        object.__setattr__(self, "origin", _triple(f"{name}.origin", self.origin, validate.finite))
        object.__setattr__(self, "size", _triple(f"{name}.size", self.size, validate.positive))

    @property
    def top_corner(self) -> tuple[float, float, float]:
        """Upper corner ``origin + size`` (m)."""
        return tuple(o + s for o, s in zip(self.origin, self.size, strict=True))

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Mask (broadcast shape of ``x``, ``y``) of the points (m) in the closed footprint
        ``origin[:2] .. top_corner[:2]``."""
        (x0, y0, _), (x1, y1, _) = self.origin, self.top_corner
        return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)

    def outline(self) -> np.ndarray:
        """Footprint corners (4, 2) (m), counter-clockwise."""
        (x0, y0, _), (x1, y1, _) = self.origin, self.top_corner
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


@dataclass(frozen=True, kw_only=True)
class Stack(_Box):
    """A charge stack: box ``origin`` (lower corner) + ``size`` (m), initial
    ``temperature`` (K, > 0); ``fills_cavity`` lets the box reach beyond the mold surfaces
    and outside the outline, the material being the box's part of the cavity.

    ``draped`` stacks lie on the lower mold, as plies laid on a curved mold do: the
    footprint is ``origin[:2] + size[:2]`` as for a box, but the material fills
    ``z_l(x, y) + origin[2] ... z_l(x, y) + origin[2] + size[2]``, so ``origin[2]`` (>= 0)
    is the stack's distance from the lower mold and ``size[2]`` its thickness."""

    temperature: float
    fills_cavity: bool = False
    draped: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(
            self, "temperature", validate.positive("Stack.temperature", self.temperature, "K")
        )
        object.__setattr__(self, "fills_cavity", bool(self.fills_cavity))
        object.__setattr__(self, "draped", bool(self.draped))
        if self.draped and self.fills_cavity:
            raise ValueError("Stack.draped and Stack.fills_cavity exclude each other")

    def z_range(self, lower: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bottom and top (m) of the stack's material over lower-mold heights ``lower`` (m,
        any shape): the box's z range, or for a draped stack its offsets from ``lower``."""
        lower = np.asarray(lower, dtype=float)
        if self.draped:
            bottom = lower + self.origin[2]
            return bottom, bottom + self.size[2]
        return (
            np.full(lower.shape, self.origin[2]),
            np.full(lower.shape, self.top_corner[2]),
        )


@dataclass(frozen=True, kw_only=True)
class Insert(_Box):
    """A box ``origin`` (lower corner) + ``size`` (m) that blocks the cavity's volume: a
    metal insert resting on the lower mold, ``origin[2] <= z_l(x, y)`` over its footprint
    (it may reach into the lower mold) and its top ``origin[2] + size[2]`` below the upper
    mold (:func:`check_charges`)."""


_EDGE_TOLERANCE = 1e-12
"""Distance (relative to a polygon's largest extent) within which a point lies on an edge."""


def _signed_area(vertices: np.ndarray) -> float:
    """Shoelace area (m^2) of the closed polygon ``vertices (n, 2)``: > 0 counter-clockwise."""
    x, y = vertices[:, 0], vertices[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z component of ``(a - o) x (b - o)`` for point arrays (..., 2): > 0 when ``b`` lies
    to the left of the line ``o -> a``."""
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0]
    )


def _check_simple(name: str, vertices: np.ndarray) -> None:
    """``ValueError`` if two edges of the polygon that are not neighbours meet (a
    self-intersecting or self-touching outline); all edge pairs at once."""
    start, stop = vertices, np.roll(vertices, -1, axis=0)
    count = len(vertices)
    i, j = np.triu_indices(count, k=2)
    keep = ~((i == 0) & (j == count - 1))  # the first and the last edge are neighbours
    i, j = i[keep], j[keep]

    p, q, r, t = start[i], stop[i], start[j], stop[j]
    d1, d2 = _cross(r, t, p), _cross(r, t, q)
    d3, d4 = _cross(p, q, r), _cross(p, q, t)
    meet = (d1 * d2 <= 0.0) & (d3 * d4 <= 0.0)
    # collinear edges meet only where their bounding boxes overlap
    boxes_meet = np.all(
        np.maximum(np.minimum(p, q), np.minimum(r, t))
        <= np.minimum(np.maximum(p, q), np.maximum(r, t)),
        axis=-1,
    )
    meet &= ~((d1 == 0.0) & (d2 == 0.0)) | boxes_meet
    if np.any(meet):
        k = int(np.argmax(meet))
        raise validate.error(
            f"{name}[{int(i[k])}]",
            vertices[i[k]],
            f"its edge to vertex {(int(i[k]) + 1) % count} meets the edge from vertex "
            f"{int(j[k])} to {(int(j[k]) + 1) % count}: the outline crosses itself",
            "a simple polygon (edges meet only their neighbours, at shared vertices)",
            "m",
        )


@dataclass(frozen=True, kw_only=True, eq=False)
class PolygonStack:
    """A charge stack with a polygon footprint: ``vertices (n, 2)`` (m, n >= 3, in either
    orientation, stored counter-clockwise; a simple polygon), material from ``origin_z`` to
    ``origin_z + thickness`` (m), initial ``temperature`` (K, > 0).

    ``draped`` stacks lie on the lower mold as for :class:`Stack`: the material fills
    ``z_l(x, y) + origin_z ... z_l(x, y) + origin_z + thickness``. ``origin``, ``size`` and
    ``top_corner`` are those of the bounding box, so code that reads a :class:`Stack`'s
    box reads the prism's; :meth:`contains` is the footprint itself."""

    vertices: np.ndarray
    thickness: float
    temperature: float
    origin_z: float = 0.0
    draped: bool = False

    fills_cavity = False
    """A polygon stack never reaches beyond the mold surfaces (unlike a ``fills_cavity``
    :class:`Stack`)."""

    def __post_init__(self) -> None:
        vertices = validate.finite_array(
            "PolygonStack.vertices", self.vertices, ("n", 2), "m"
        ).copy()
        if len(vertices) < 3:
            raise validate.error(
                "PolygonStack.vertices.shape", vertices.shape, "fewer than 3 vertices",
                "(n, 2) with n >= 3",
            )  # fmt: skip
        _check_simple("PolygonStack.vertices", vertices)
        extent = float(np.max(np.ptp(vertices, axis=0)))
        area = _signed_area(vertices)
        if not abs(area) > _EDGE_TOLERANCE * extent**2:
            raise validate.error(
                "PolygonStack.vertices", vertices, "the polygon has no area",
                "vertices of a polygon with an area > 0 m^2", "m",
            )  # fmt: skip
        if area < 0.0:
            vertices = vertices[::-1].copy()
        vertices.setflags(write=False)
        object.__setattr__(self, "vertices", vertices)
        for name, check in (("thickness", validate.positive), ("origin_z", validate.finite)):
            object.__setattr__(self, name, check(f"PolygonStack.{name}", getattr(self, name), "m"))
        object.__setattr__(
            self,
            "temperature",
            validate.positive("PolygonStack.temperature", self.temperature, "K"),
        )
        object.__setattr__(self, "draped", bool(self.draped))

    @property
    def area(self) -> float:
        """Footprint area (m^2), the shoelace formula."""
        return _signed_area(self.vertices)

    @property
    def origin(self) -> tuple[float, float, float]:
        """Lower corner of the bounding box ``(x_min, y_min, origin_z)`` (m)."""
        low = self.vertices.min(axis=0)
        return (float(low[0]), float(low[1]), self.origin_z)

    @property
    def size(self) -> tuple[float, float, float]:
        """Bounding box size ``(x extent, y extent, thickness)`` (m)."""
        extent = np.ptp(self.vertices, axis=0)
        return (float(extent[0]), float(extent[1]), self.thickness)

    @property
    def top_corner(self) -> tuple[float, float, float]:
        """Upper corner of the bounding box ``(x_max, y_max, origin_z + thickness)`` (m)."""
        high = self.vertices.max(axis=0)
        return (float(high[0]), float(high[1]), self.origin_z + self.thickness)

    def outline(self) -> np.ndarray:
        """The footprint's vertices (n, 2) (m), counter-clockwise."""
        return self.vertices

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Mask (broadcast shape of ``x``, ``y``) of the points (m) in the closed polygon.

        Crossing number: a point is inside when a ray from it towards +x crosses the
        outline an odd number of times, counting edge ``a -> b`` when
        ``(y_a > y) != (y_b > y)`` and ``x < x_a + (y - y_a)(x_b - x_a)/(y_b - y_a)``;
        points within ``1e-12`` of the largest extent of an edge count as inside. One pass
        per edge, vectorised over the points."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        inside = np.zeros(x.shape, dtype=bool)
        on_edge = np.zeros(x.shape, dtype=bool)
        tolerance = _EDGE_TOLERANCE * float(np.max(np.ptp(self.vertices, axis=0)))
        ends = np.roll(self.vertices, -1, axis=0)
        for (xa, ya), (xb, yb) in zip(self.vertices, ends, strict=True):
            if ya != yb:  # a horizontal edge crosses no ray towards +x
                crosses = (ya > y) != (yb > y)
                x_cross = xa + (y - ya) * ((xb - xa) / (yb - ya))
                inside ^= crosses & (x < x_cross)
            ex, ey = xb - xa, yb - ya
            t = np.clip(((x - xa) * ex + (y - ya) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
            on_edge |= (x - xa - t * ex) ** 2 + (y - ya - t * ey) ** 2 <= tolerance**2
        return inside | on_edge

    def z_range(self, lower: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bottom and top (m) of the stack's material over lower-mold heights ``lower`` (m,
        any shape): ``origin_z .. origin_z + thickness``, or for a draped stack these
        offsets from ``lower``."""
        lower = np.asarray(lower, dtype=float)
        if self.draped:
            bottom = lower + self.origin_z
            return bottom, bottom + self.thickness
        return (
            np.full(lower.shape, self.origin_z),
            np.full(lower.shape, self.origin_z + self.thickness),
        )


Charge = Stack | PolygonStack
"""Anything :func:`check_charges` and :func:`~smcsim.geometry.fractions.stack_fractions`
take as a stack."""


def footprint_points(
    mold: Mold, low: Sequence[float], high: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    """Sample points ``(X, Y)`` (m, 2D) of the rectangle ``low .. high`` (x, y) on which the
    bilinear mold surfaces take their extremes and the outline mask its values: the
    rectangle's edges, the raster lines and the midlines between them, and the points
    halfway between those."""
    axes = []
    for nodes, start, stop in ((mold.x, low[0], high[0]), (mold.y, low[1], high[1])):
        lines = np.concatenate([nodes, 0.5 * (nodes[1:] + nodes[:-1])])
        lines = np.unique(np.concatenate([[start, stop], lines[(lines > start) & (lines < stop)]]))
        axes.append(np.unique(np.concatenate([lines, 0.5 * (lines[1:] + lines[:-1])])))
    return np.meshgrid(*axes, indexing="ij")


_EDGE_SUBDIVISIONS = 8
"""Points per piece of a polygon edge between two sample lines (see :func:`charge_points`)."""


def charge_points(mold: Mold, charge: Charge | Insert) -> tuple[np.ndarray, np.ndarray]:
    """Sample points ``(X, Y)`` (m) of a charge's footprint on which the checks read the
    mold surfaces and the outline mask.

    A box (:class:`Stack`, :class:`Insert`): :func:`footprint_points` of its rectangle (2D
    arrays). A :class:`PolygonStack` (1D arrays): the points of
    :func:`footprint_points` of its bounding box that lie in the polygon, its vertices,
    the crossings of its edges with the sample lines of that grid and
    ``_EDGE_SUBDIVISIONS - 1`` points evenly between consecutive crossings. Along an edge
    that is not parallel to an axis a bilinear surface is quadratic between two raster
    lines, so its extreme there may lie between the crossings; with 8 pieces it is missed
    by at most 1/256 of the quadratic term's change over the piece."""
    if not isinstance(charge, PolygonStack):
        return footprint_points(mold, charge.origin[:2], charge.top_corner[:2])
    x, y = footprint_points(mold, charge.origin[:2], charge.top_corner[:2])
    inside = charge.contains(x, y)
    lines_x, lines_y = x[:, 0], y[0, :]
    pieces = np.arange(_EDGE_SUBDIVISIONS) / _EDGE_SUBDIVISIONS
    edge_x, edge_y = [x[inside]], [y[inside]]
    ends = np.roll(charge.vertices, -1, axis=0)
    for start, stop in zip(charge.vertices, ends, strict=True):
        step = stop - start
        crossings = [np.array([0.0, 1.0])]
        for lines, axis in ((lines_x, 0), (lines_y, 1)):
            if step[axis] != 0.0:
                crossings.append((lines - start[axis]) / step[axis])
        t = np.concatenate(crossings)
        t = np.unique(t[(t >= 0.0) & (t <= 1.0)])
        t = np.concatenate([(t[:-1, None] + np.diff(t)[:, None] * pieces).ravel(), [1.0]])
        edge_x.append(start[0] + t * step[0])
        edge_y.append(start[1] + t * step[1])
    return np.concatenate(edge_x), np.concatenate(edge_y)


def _triangle_overlap(first: np.ndarray, second: np.ndarray) -> float:
    """Area (m^2) of the intersection of two counter-clockwise triangles (3, 2): ``first``
    clipped by the three half-planes of ``second`` (Sutherland-Hodgman)."""
    polygon = list(first)
    for a, b in zip(second, np.roll(second, -1, axis=0), strict=True):
        if not polygon:
            break
        clipped = []
        for p, q in zip(polygon, polygon[1:] + polygon[:1], strict=True):
            side_p = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
            side_q = (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])
            if side_p >= 0.0:
                clipped.append(p)
            if (side_p >= 0.0) != (side_q >= 0.0):
                clipped.append(p + (q - p) * (side_p / (side_p - side_q)))
        polygon = clipped
    return abs(_signed_area(np.array(polygon))) if len(polygon) >= 3 else 0.0


def polygon_overlap_area(first: np.ndarray, second: np.ndarray) -> float:
    """Area (m^2) of the intersection of two simple polygons ``first (n, 2)`` and
    ``second (m, 2)`` (m, counter-clockwise).

    Each polygon's indicator is the signed sum of its fan triangles ``(v_0, v_i, v_i+1)``
    (almost everywhere), so the overlap is ``sum_ij s_i s_j |T_i cap U_j|`` with the signs
    ``s`` of the triangles' areas; each term intersects two convex triangles. A loop over
    the triangle pairs: this is a check before a run, with polygons of few vertices."""

    def fan(vertices):
        triangles = np.stack(
            [np.broadcast_to(vertices[0], vertices[1:-1].shape), vertices[1:-1], vertices[2:]],
            axis=1,
        )
        signs = np.sign([_signed_area(t) for t in triangles])
        triangles = np.where(signs[:, None, None] < 0.0, triangles[:, ::-1], triangles)
        return triangles[signs != 0.0], signs[signs != 0.0]

    triangles_a, signs_a = fan(np.asarray(first, dtype=float))
    triangles_b, signs_b = fan(np.asarray(second, dtype=float))
    low_a, high_a = triangles_a.min(axis=1), triangles_a.max(axis=1)
    low_b, high_b = triangles_b.min(axis=1), triangles_b.max(axis=1)
    boxes_meet = np.all(
        (np.maximum(low_a[:, None], low_b[None]) < np.minimum(high_a[:, None], high_b[None])),
        axis=-1,
    )
    total = 0.0
    for i, j in zip(*np.nonzero(boxes_meet), strict=True):
        total += signs_a[i] * signs_b[j] * _triangle_overlap(triangles_a[i], triangles_b[j])
    return max(total, 0.0)


def _largest_extent(mold: Mold) -> float:
    (x0, y0, z0), (x1, y1, z1) = mold.bounding_box()
    return max(x1 - x0, y1 - y0, z1 - z0)


def stack_below_height(
    mold: Mold,
    height: float,
    region: tuple[tuple[float, float], tuple[float, float]] | None = None,
    *,
    temperature: float,
) -> Stack:
    """Stack filling the cavity from the lower mold up to ``z = height`` (m) over
    ``region`` ((x0, y0), (x1, y1)) (m; ``None``: the mold's bounding box), initial
    ``temperature`` (K). The box reaches down to the lowest lower-surface point of the
    region (``fills_cavity=True``)."""
    (mx0, my0, _), (mx1, my1, _) = mold.bounding_box()
    (x0, y0), (x1, y1) = ((mx0, my0), (mx1, my1)) if region is None else region
    validate.positive("region x extent", x1 - x0, "m")
    validate.positive("region y extent", y1 - y0, "m")
    bottom = float(mold.lower_at(*footprint_points(mold, (x0, y0), (x1, y1))).min())
    height = validate.finite("height", height, "m")
    if not height > bottom:
        raise validate.error(
            "height",
            height,
            "not above the lowest point of the lower mold in the region",
            f"> {bottom:.6g} m",
            "m",
        )
    return Stack(
        origin=(x0, y0, bottom),
        size=(x1 - x0, y1 - y0, height - bottom),
        temperature=temperature,
        fills_cavity=True,
    )


def _names(label: str, box: Charge | Insert) -> tuple[str, str, str]:
    """The fields a message names for a box's footprint, bottom and thickness."""
    if isinstance(box, PolygonStack):
        return f"{label}.vertices", f"{label}.origin_z", f"{label}.thickness"
    return f"{label}.origin", f"{label}.origin[2]", f"{label}.size[2]"


def _draped(box: Charge | Insert) -> bool:
    return isinstance(box, Stack | PolygonStack) and box.draped


def _footprint_value(box: Charge | Insert):
    """The value a message shows for a footprint: a box's origin, a polygon's vertices."""
    return box.vertices if isinstance(box, PolygonStack) else box.origin


def _check_bounding_box(mold: Mold, label: str, box: Charge | Insert, slack: float) -> None:
    (x0, y0, _), (x1, y1, _) = mold.bounding_box()
    for axis, (low, high) in enumerate(((x0, x1), (y0, y1))):
        if isinstance(box, PolygonStack):
            values = box.vertices[:, axis]
            outside = (values < low - slack) | (values > high + slack)
            if outside.any():
                index = int(np.argmax(outside))
                raise validate.error(
                    f"{label}.vertices[{index}, {axis}]",
                    float(values[index]),
                    f"the polygon leaves the mold {mold.name!r}",
                    f"in [{low:.6g}, {high:.6g}] m",
                    "m",
                )
            continue
        start, stop = box.origin[axis], box.top_corner[axis]
        if start < low - slack or stop > high + slack:
            raise validate.error(
                f"{label}.origin[{axis}]",
                start,
                f"with size {box.size[axis]!r} m the box leaves the mold {mold.name!r}",
                f"in [{low:.6g}, {high - box.size[axis]:.6g}] m",
                "m",
            )


def _check_in_mold(
    mold: Mold,
    label: str,
    box: Charge | Insert,
    stroke: float,
    slack: float,
    final_stroke: float | None = None,
) -> None:
    _check_bounding_box(mold, label, box, slack)
    footprint, bottom_name, thickness_name = _names(label, box)
    points = charge_points(mold, box)
    lower, upper = mold.cavity_bounds(*points, stroke)
    inside = mold.inside_at(*points)
    fills = isinstance(box, Stack) and box.fills_cavity
    if not fills and not inside.all():
        where = np.argmin(inside)
        shape = "its polygon" if isinstance(box, PolygonStack) else (
            f"size {validate.show(box.size, 'm')}"
        )  # fmt: skip
        raise validate.error(
            footprint,
            _footprint_value(box),
            f"with {shape} the point (x, y) = "
            f"({points[0].flat[where]:.6g}, {points[1].flat[where]:.6g}) m of its footprint "
            "lies outside the mold outline",
            "a footprint inside the mold outline",
            "m",
        )
    if not inside.any():
        raise validate.error(
            footprint,
            _footprint_value(box),
            "the footprint lies entirely outside the mold outline: it holds no material",
            "a footprint that meets the mold outline",
            "m",
        )
    if isinstance(box, Insert):
        strokes = [(stroke, f"at stroke {stroke:g} m")]
        if final_stroke is not None:
            strokes.append((final_stroke, f"at the final gap (stroke {final_stroke:g} m)"))
        _check_insert(mold, label, box, (points[0][inside], points[1][inside]), strokes, slack)
        return
    lower, upper, gap = lower[inside], upper[inside], (upper - lower)[inside]
    bottom, top = box.origin[2], box.top_corner[2]
    if _draped(box):
        _check_draped(label, box, lower, upper, stroke, slack)
        return
    narrowest = int(np.argmin(gap))
    at = f"(x, y) = ({points[0][inside][narrowest]:.6g}, {points[1][inside][narrowest]:.6g}) m"
    if fills:
        if top <= lower.min() + slack:
            raise validate.error(
                f"{label}.origin[2] + {label}.size[2]",
                top,
                f"the stack holds no material (stroke {stroke:g} m)",
                f"> {lower.min():.6g} m",
                "m",
            )
        return
    if box.size[2] > gap.min() + slack:
        raise validate.error(
            thickness_name,
            box.size[2],
            f"thicker than the initial gap {gap.min():.6g} m at {at} (stroke {stroke:g} m)",
            f"in (0, {gap.min():.6g}] m",
            "m",
        )
    if bottom < lower.max() - slack or top > upper.min() + slack:
        low, high = lower.max(), upper.min() - box.size[2]
        fits = (
            ""
            if low <= high + slack
            else " (empty: no flat box this thick fits between the surfaces)"
        )
        raise validate.error(
            bottom_name,
            bottom,
            f"the box leaves the cavity between the mold surfaces (stroke {stroke:g} m)",
            f"in [{low:.6g}, {high:.6g}] m{fits}",
            "m",
        )


def _check_insert(
    mold: Mold,
    label: str,
    insert: Insert,
    points: tuple[np.ndarray, np.ndarray],
    strokes: Sequence[tuple[float, str]],
    slack: float,
) -> None:
    """An insert rests on the lower mold: its bottom at or below ``z_l`` at every sample
    point (m) of its footprint inside the outline, and its top below ``z_u`` at each stroke
    (m) of ``strokes`` (stroke, the text that names it in a message)."""
    x, y = points
    lower = mold.lower_at(x, y)
    bottom, top = insert.origin[2], insert.top_corner[2]
    deepest = int(np.argmin(lower))
    if bottom > lower[deepest] + slack:
        raise validate.error(
            f"{label}.origin[2]",
            bottom,
            "the insert floats: its bottom lies above the lower mold "
            f"(z = {lower[deepest]:.6g} m at (x, y) = ({x[deepest]:.6g}, {y[deepest]:.6g}) m); "
            "an insert rests on the lower mold over its whole footprint",
            f"<= {lower[deepest]:.6g} m",
            "m",
        )
    for stroke, when in strokes:
        upper = mold.upper_at(x, y, stroke)
        lowest = int(np.argmin(upper))
        if top >= upper[lowest] - slack:
            raise validate.error(
                f"{label}.size[2]",
                insert.size[2],
                f"the insert's top z = {top:.6g} m reaches the upper mold (z = "
                f"{upper[lowest]:.6g} m at (x, y) = ({x[lowest]:.6g}, {y[lowest]:.6g}) m) "
                f"{when}",
                f"< {upper[lowest] - bottom:.6g} m",
                "m",
            )


def _check_draped(label, stack, lower, upper, stroke, slack) -> None:
    """A draped stack's offset and thickness against the gap over its footprint."""
    _footprint, bottom_name, thickness_name = _names(label, stack)
    offset = bottom_name.removeprefix(f"{label}.")
    _bottom, top = stack.z_range(lower)
    if stack.origin[2] < -slack:
        raise validate.error(
            bottom_name,
            stack.origin[2],
            f"negative: a draped stack's {offset} is its distance above the lower mold",
            ">= 0 m",
            "m",
        )
    room = float(np.min(upper - lower)) - stack.origin[2]
    if np.any(top > upper + slack):
        raise validate.error(
            thickness_name,
            stack.size[2],
            f"the draped stack is thicker than the gap above its offset (stroke {stroke:g} m)",
            f"in (0, {room:.6g}] m",
            "m",
        )


def _z_span(mold: Mold, box: Charge | Insert) -> tuple[float, float]:
    """Lowest and highest z (m) of a box's material (a draped stack's over its footprint)."""
    if not _draped(box):
        return box.origin[2], box.top_corner[2]
    points = charge_points(mold, box)
    bottom, top = box.z_range(mold.lower_at(*points))
    return float(bottom.min()), float(top.max())


def _perimeter(outline: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.roll(outline, -1, axis=0) - outline, axis=1)))


def _check_disjoint(
    labelled: Sequence[tuple[str, Charge | Insert]], slack: float, mold=None
) -> None:
    for later, (label, box) in enumerate(labelled):
        for other_label, other in labelled[:later]:
            both_draped = all(_draped(b) for b in (box, other))
            if mold is None or both_draped:  # draped stacks: offsets from the same surface
                spans = [(b.origin[2], b.top_corner[2]) for b in (box, other)]
            else:
                spans = [_z_span(mold, b) for b in (box, other)]
            low = np.maximum([*box.origin[:2], spans[0][0]], [*other.origin[:2], spans[1][0]])
            high = np.minimum(
                [*box.top_corner[:2], spans[0][1]], [*other.top_corner[:2], spans[1][1]]
            )
            if not np.all(high - low > slack):
                continue
            if isinstance(box, PolygonStack) or isinstance(other, PolygonStack):
                # the bounding boxes overlap; the footprints overlap where their
                # intersection has an area wider than the slack along the outlines
                outlines = (box.outline(), other.outline())
                area = polygon_overlap_area(*outlines)
                if area <= slack * min(_perimeter(outline) for outline in outlines):
                    continue
                raise validate.error(
                    _names(label, box)[0],
                    _footprint_value(box),
                    f"puts {label} into {other_label} over {area:.6g} m^2 of their "
                    f"footprints and z in [{low[2]:.6g}, {high[2]:.6g}] m",
                    "an overlap volume of 0 m^3",
                    "m",
                )
            span = ", ".join(
                f"{axis} in [{a:.6g}, {b:.6g}]" for axis, a, b in zip("xyz", low, high, strict=True)
            )
            raise validate.error(
                f"{label}.origin",
                box.origin,
                f"puts {label} into {other_label} over {span} m",
                "an overlap volume of 0 m^3",
                "m",
            )


def check_inserts_disjoint(mold: Mold, inserts: Sequence[Insert]) -> None:
    """``ValueError`` if two of ``inserts`` overlap (the fractions subtract each once)."""
    slack = _TOLERANCE * _largest_extent(mold)
    _check_disjoint([(f"inserts[{i}]", insert) for i, insert in enumerate(inserts)], slack)


def check_charges(
    mold: Mold,
    stacks: Sequence[Charge],
    inserts: Sequence[Insert] = (),
    stroke: float = 0.0,
    *,
    final_stroke: float | None = None,
) -> None:
    """``ValueError`` naming the field, its value and the allowed range if a stack or insert
    lies outside the mold's bounding box, a plain stack or an insert lies outside the
    outline, a stack is thicker than the gap at ``stroke`` (m) or lies outside the cavity,
    a ``fills_cavity`` stack holds no material, an insert floats (its bottom above the
    lower mold somewhere in its footprint) or reaches the upper mold at ``stroke`` or at
    ``final_stroke`` (m, the stroke of the final gap; None: not checked), or two charges
    overlap (touching is fine; a draped stack counts with the z range of its material over
    its footprint; a :class:`PolygonStack` with its polygon, :func:`polygon_overlap_area`).
    Labels: ``stacks[i]``, ``inserts[i]``."""
    stroke = validate.non_negative("stroke", stroke, "m")
    if final_stroke is not None:
        final_stroke = validate.non_negative("final_stroke", final_stroke, "m")
    slack = _TOLERANCE * _largest_extent(mold)
    labelled = [(f"stacks[{i}]", stack) for i, stack in enumerate(stacks)]
    labelled += [(f"inserts[{i}]", insert) for i, insert in enumerate(inserts)]
    for label, box in labelled:
        _check_in_mold(mold, label, box, stroke, slack, final_stroke)
    _check_disjoint(labelled, slack, mold)
