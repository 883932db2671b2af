"""Molds from data: grayscale heightmap images and STL bodies (vertical ray casting).

* ``from_image``: a grayscale image (values 0..1; RGB is reduced to its luminance
  ``0.299 R + 0.587 G + 0.114 B``) is the depth map of the lower surface below the
  parting plane z = 0, ``z_l = -depth * gray``, and the upper surface follows it,
  ``z_u0 = z_l + thickness`` (a shell of constant vertical thickness). Image columns run
  along x over ``0 .. length``, rows along y over ``0 .. width`` with the top row at
  ``y = width`` (as the image is shown).
* ``from_gray``: the same mold from gray values already in raster layout
  ``gray[i, j]`` at ``(x_i, y_j)``, e.g. an array read from a ``.npy`` file
  (:func:`read_gray_array`).
* ``from_stl``: a closed STL body of the part is cast with vertical rays at the nodes of
  a raster over its (x, y) bounding box; the lowest hit per node is the lower surface, the
  highest the upper one. Nodes without a hit lie outside the outline; they take the heights
  of the nearest node with a hit, so that the interpolation next to the outline stays on
  the part. The ray casting is a vectorised barycentric point-in-triangle test in NumPy
  over (triangle, node) pairs of each triangle's bounding box, so no spatial index is
  needed; triangles parallel to z are skipped. ``scale`` converts the file's length unit
  to m (0.001 for a body drawn in mm).
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import trimesh
from matplotlib.image import imread
from scipy.ndimage import distance_transform_edt

from smcsim.core import validate
from smcsim.geometry.mold import Mold, raster_axis

__all__ = [
    "from_gray",
    "from_image",
    "from_stl",
    "read_gray_array",
    "read_gray_image",
    "read_stl_triangles",
    "vertical_hits",
]

_LUMINANCE = np.array([0.299, 0.587, 0.114])
_BARYCENTRIC_TOLERANCE = 1e-9
_PAIRS_PER_CHUNK = 2_000_000


def _grayscale(image: np.ndarray) -> np.ndarray:
    if np.issubdtype(image.dtype, np.integer):
        image = image / np.iinfo(image.dtype).max
    image = np.asarray(image, dtype=float)
    if image.ndim == 3:
        image = image[..., :3] @ _LUMINANCE if image.shape[2] >= 3 else image[..., 0]
    return image


def _checked_gray(gray: np.ndarray, source: str) -> np.ndarray:
    """``gray`` (2D, at least 2 x 2, values in [0, 1]) or the error naming ``source``."""
    if gray.ndim != 2 or min(gray.shape) < 2:
        raise ValueError(f"the image {source} must have at least 2 x 2 pixels, got {gray.shape}")
    if gray.min() < 0.0 or gray.max() > 1.0:
        raise validate.error(
            f"gray value in {source}",
            float(gray.min() if gray.min() < 0.0 else gray.max()),
            "outside the gray scale",
            "in [0, 1]",
        )
    return gray


def read_gray_image(path: str | Path) -> np.ndarray:
    """Gray values (nxr, nyr) in [0, 1] of the image at ``path`` in raster layout: entry
    ``[i, j]`` is image column ``i`` (along x) and row ``nyr - 1 - j`` (the top row at
    ``y = width``). ``ValueError`` for fewer than 2 x 2 pixels or values outside [0, 1]."""
    gray = _checked_gray(_grayscale(np.asarray(imread(path))), str(path))
    return gray[::-1].T


def read_gray_array(path: str | Path) -> np.ndarray:
    """Gray values (nxr, nyr) in [0, 1] stored in the ``.npy`` file at ``path``, already in
    raster layout (entry ``[i, j]`` at ``(x_i, y_j)``, ``i`` along x); ``ValueError`` for a
    file that is not a real 2D array of at least 2 x 2 finite values in [0, 1]."""
    array = np.load(path, allow_pickle=False)
    if array.dtype.kind not in "iuf":
        raise validate.error(f"the array in {path}.dtype", str(array.dtype), "not real numbers",
                             "a float array of gray values in [0, 1]")  # fmt: skip
    array = np.asarray(array, dtype=float)
    if array.ndim == 2 and min(array.shape) >= 2:
        validate.finite_array(f"the array in {path}", array)
    return _checked_gray(array, str(path))


def from_gray(
    gray: np.ndarray, length: float, width: float, depth: float, thickness: float, name: str
) -> Mold:
    """Mold from gray values ``gray (nxr, nyr)`` in [0, 1] in raster layout (``[i, j]`` at
    ``x_i = i length / (nxr - 1)``, ``y_j = j width / (nyr - 1)``): ``z_l = -depth * gray``,
    ``z_u0 = z_l + thickness`` (all m), closed on all sides."""
    length = validate.positive("length", length, "m")
    width = validate.positive("width", width, "m")
    depth = validate.positive("depth", depth, "m")
    thickness = validate.positive("thickness", thickness, "m")
    gray = _checked_gray(np.asarray(gray, dtype=float), name)
    x = np.linspace(0.0, length, gray.shape[0])
    y = np.linspace(0.0, width, gray.shape[1])
    lower = -depth * gray
    return Mold(x=x, y=y, lower=lower, upper=lower + thickness, name=name)


def from_image(
    path: str | Path, length: float, width: float, depth: float, thickness: float
) -> Mold:
    """Mold from a grayscale heightmap at ``path``: ``z_l = -depth * gray``,
    ``z_u0 = z_l + thickness`` over ``length x width`` (all m), closed on all sides; the
    raster has one node per pixel (columns along x, rows along y, top row at y = width)."""
    length = validate.positive("length", length, "m")
    width = validate.positive("width", width, "m")
    depth = validate.positive("depth", depth, "m")
    thickness = validate.positive("thickness", thickness, "m")
    return from_gray(read_gray_image(path), length, width, depth, thickness, Path(path).stem)


def vertical_hits(
    triangles: np.ndarray, x: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cast vertical rays through the raster nodes ``x (nxr,)``, ``y (nyr,)`` (m, strictly
    increasing) against ``triangles (T, 3, 3)`` (m). Returns the lowest and highest hit
    heights (nxr, nyr) (m; +inf / -inf where none) and the hit mask (nxr, nyr).

    Barycentric coordinates of node p in the (x, y) projection of triangle (a, b, c):
    ``u = (p - a) x (c - a) / D``, ``v = (b - a) x (p - a) / D``, ``D = (b - a) x (c - a)``;
    a hit needs ``u, v, 1 - u - v >= -1e-9`` and lies at ``z = z_a + u (z_b - z_a) +
    v (z_c - z_a)``.
    """
    triangles = np.asarray(triangles, dtype=float)
    a = triangles[:, 0]
    edge_b = triangles[:, 1] - a
    edge_c = triangles[:, 2] - a
    area = edge_b[:, 0] * edge_c[:, 1] - edge_b[:, 1] * edge_c[:, 0]
    scale = max(np.ptp(x), np.ptp(y))
    keep = np.abs(area) > 1e-12 * scale**2
    a, edge_b, edge_c, area = a[keep], edge_b[keep], edge_c[keep], area[keep]
    corners = triangles[keep, :, :2]
    margin = _BARYCENTRIC_TOLERANCE * scale
    first_x = np.searchsorted(x, corners[:, :, 0].min(axis=1) - margin, side="left")
    count_x = np.searchsorted(x, corners[:, :, 0].max(axis=1) + margin, side="right") - first_x
    first_y = np.searchsorted(y, corners[:, :, 1].min(axis=1) - margin, side="left")
    count_y = np.searchsorted(y, corners[:, :, 1].max(axis=1) + margin, side="right") - first_y
    pairs = count_x * count_y
    lowest = np.full(x.size * y.size, np.inf)
    highest = np.full(x.size * y.size, -np.inf)
    ends = np.cumsum(pairs)
    total = int(ends[-1]) if ends.size else 0
    cuts = np.searchsorted(ends, np.arange(_PAIRS_PER_CHUNK, total, _PAIRS_PER_CHUNK))
    bounds = np.unique(np.concatenate([[0], cuts, [pairs.size]]))
    for start, stop in itertools.pairwise(bounds):
        chunk_pairs = pairs[start:stop]
        owner = start + np.repeat(np.arange(stop - start), chunk_pairs)
        offset = np.arange(chunk_pairs.sum()) - np.repeat(
            np.cumsum(chunk_pairs) - chunk_pairs, chunk_pairs
        )
        ix = first_x[owner] + offset // count_y[owner]
        iy = first_y[owner] + offset % count_y[owner]
        px = x[ix] - a[owner, 0]
        py = y[iy] - a[owner, 1]
        u = (px * edge_c[owner, 1] - py * edge_c[owner, 0]) / area[owner]
        v = (edge_b[owner, 0] * py - edge_b[owner, 1] * px) / area[owner]
        tolerance = -_BARYCENTRIC_TOLERANCE
        hit = (u >= tolerance) & (v >= tolerance) & (1.0 - u - v >= tolerance)
        z = a[owner, 2] + u * edge_b[owner, 2] + v * edge_c[owner, 2]
        node = (ix * y.size + iy)[hit]
        np.minimum.at(lowest, node, z[hit])
        np.maximum.at(highest, node, z[hit])
    shape = (x.size, y.size)
    return lowest.reshape(shape), highest.reshape(shape), np.isfinite(lowest).reshape(shape)


def read_stl_triangles(path: str | Path, scale: float = 1.0) -> np.ndarray:
    """Triangles (T, 3, 3) in m of the STL body at ``path``, its coordinates times
    ``scale`` (m per file unit). ``ValueError`` for a file that holds no triangles, a body
    that is not closed (not watertight) or one without extent in x or y."""
    scale = validate.positive("scale", scale, "m per file unit")
    mesh = trimesh.load(path, force="mesh")
    if len(mesh.faces) == 0:
        raise ValueError(f"the STL file {path} holds no triangles")
    if not mesh.is_watertight:
        raise ValueError(
            f"the STL body in {path} is not closed: {len(mesh.faces)} triangles with open "
            "edges (expected a closed, watertight body of the part)"
        )
    triangles = mesh.triangles if scale == 1.0 else mesh.triangles * scale
    low, high = triangles.reshape(-1, 3).min(axis=0), triangles.reshape(-1, 3).max(axis=0)
    validate.positive("the STL body's x extent", high[0] - low[0], "m")
    validate.positive("the STL body's y extent", high[1] - low[1], "m")
    return triangles


def from_stl(path: str | Path, resolution: float, *, scale: float = 1.0) -> Mold:
    """Mold from the closed STL body of the part at ``path`` (coordinates times ``scale``
    in m), cast on a raster of spacing at most ``resolution`` (m) over the body's (x, y)
    bounding box; lowest hit = lower surface, highest hit = upper surface, nodes without a
    hit outside the outline."""
    resolution = validate.positive("resolution", resolution, "m")
    scale = validate.positive("scale", scale, "m per file unit")
    mesh = trimesh.load(path, force="mesh")
    triangles = mesh.triangles if scale == 1.0 else mesh.triangles * scale
    (x0, y0, _), (x1, y1, _) = mesh.bounds * scale
    validate.positive("the STL body's x extent", x1 - x0, "m")
    validate.positive("the STL body's y extent", y1 - y0, "m")
    x = x0 + raster_axis(x1 - x0, resolution)
    y = y0 + raster_axis(y1 - y0, resolution)
    lower, upper, hit = vertical_hits(triangles, x, y)
    if not hit.any():
        raise ValueError(f"no vertical ray hits the STL body in {path}: it has no area in (x, y)")
    nearest = distance_transform_edt(~hit, return_distances=False, return_indices=True)
    lower, upper = lower[tuple(nearest)], upper[tuple(nearest)]
    return Mold(x=x, y=y, lower=lower, upper=upper, inside=hit, name=Path(path).stem)
