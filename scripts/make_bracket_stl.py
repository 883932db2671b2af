"""Write the STL body of the built-in case ``stl_bracket``,
src/smcsim/cases/data/ribbed_bracket.stl.

The part, drawn in mm (the case reads it with ``scale = 0.001``): a plate 120 x 80 x 3 mm
(x in [0, 120], y in [0, 80], z in [0, 3]) with two ribs below it along y, centred at
x = 35 mm and x = 85 mm, 3 mm wide at the plate, 6 mm deep, flanks at 2 degrees draft
(1.5 - 6 tan 2 deg = 1.29 mm half width at the bottom). The body is the (x, z) profile
extruded along y: one quad (two triangles) per profile edge and the profile, cut into
triangles by ear clipping, as the two end caps; 44 triangles, a closed body. Binary STL.

Run from the repository root: ``python scripts/make_bracket_stl.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh

LENGTH, WIDTH, THICKNESS = 120.0, 80.0, 3.0  # mm
RIB_CENTRES = (35.0, 85.0)  # mm, along x
RIB_WIDTH, RIB_DEPTH, RIB_DRAFT_DEG = 3.0, 6.0, 2.0  # mm, mm, degrees
TARGET = Path(__file__).resolve().parents[1] / "src/smcsim/cases/data/ribbed_bracket.stl"


def profile() -> np.ndarray:
    """The (x, z) cross section (n, 2) in mm, counter-clockwise: the plate's bottom from
    x = 0 to x = LENGTH with a trapezoidal notch down for each rib, then the top back."""
    half_top = 0.5 * RIB_WIDTH
    half_bottom = half_top - RIB_DEPTH * math.tan(math.radians(RIB_DRAFT_DEG))
    points = [(0.0, 0.0)]
    for centre in RIB_CENTRES:
        points += [
            (centre - half_top, 0.0),
            (centre - half_bottom, -RIB_DEPTH),
            (centre + half_bottom, -RIB_DEPTH),
            (centre + half_top, 0.0),
        ]
    points += [(LENGTH, 0.0), (LENGTH, THICKNESS), (0.0, THICKNESS)]
    return np.array(points)


def ear_clipping(polygon: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangles (index triples, counter-clockwise) of the simple counter-clockwise
    ``polygon (n, 2)``: repeatedly cut off a convex corner whose triangle holds no other
    vertex (collinear corners are cut too when their triangle is empty)."""

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def inside(p, a, b, c):
        return cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0

    remaining = list(range(len(polygon)))
    triangles = []
    while len(remaining) > 3:
        for k in range(len(remaining)):
            i, j, m = remaining[k - 1], remaining[k], remaining[(k + 1) % len(remaining)]
            a, b, c = polygon[i], polygon[j], polygon[m]
            if cross(a, b, c) <= 0:  # reflex or collinear corner: not an ear
                continue
            others = (polygon[n] for n in remaining if n not in (i, j, m))
            if any(inside(p, a, b, c) for p in others):
                continue
            triangles.append((i, j, m))
            remaining.pop(k)
            break
        else:
            raise ValueError("no ear found: the profile is not a simple polygon")
    triangles.append(tuple(remaining))
    return triangles


def bracket() -> trimesh.Trimesh:
    """The extruded profile as a closed mesh in mm."""
    section = profile()
    count = len(section)
    front = np.column_stack([section[:, 0], np.zeros(count), section[:, 1]])
    back = front + np.array([0.0, WIDTH, 0.0])
    vertices = np.vstack([front, back])
    faces = []
    for i in range(count):
        j = (i + 1) % count
        faces += [(i, j, count + j), (i, count + j, count + i)]
    for a, b, c in ear_clipping(section):
        faces += [(a, c, b), (count + a, count + b, count + c)]
    mesh = trimesh.Trimesh(vertices=vertices, faces=np.array(faces), process=True)
    mesh.fix_normals()
    if not (mesh.is_watertight and mesh.is_volume):
        raise RuntimeError("the bracket mesh is not a closed volume")
    return mesh


def main() -> None:
    mesh = bracket()
    TARGET.parent.mkdir(parents=True, exist_ok=True)
    TARGET.write_bytes(trimesh.exchange.stl.export_stl(mesh))
    print(
        f"wrote {TARGET.name}: {len(mesh.faces)} triangles, volume {mesh.volume:.1f} mm^3, "
        f"{TARGET.stat().st_size} bytes"
    )


if __name__ == "__main__":
    main()
