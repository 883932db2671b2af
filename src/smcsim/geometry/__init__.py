"""Molds as height fields z_lower(x, y), z_upper(x, y) - s and their open fractions on a grid.

* :mod:`~smcsim.geometry.mold`: :class:`Mold` (raster, bilinear lookups, normals, volume)
  and :func:`from_arrays`;
* :mod:`~smcsim.geometry.shapes`: flat boxes and channels, ribbed and beaded plates, dome;
* :mod:`~smcsim.geometry.sources`: heightmap images and STL bodies (vertical ray casting);
* :mod:`~smcsim.geometry.mold_shapes`: :data:`MOLD_SHAPES`, the registry of the mold
  kinds a case file names (validated parameters that build a :class:`Mold`);
* :mod:`~smcsim.geometry.grid`: the flow solver's :class:`CartesianGrid`;
* :mod:`~smcsim.geometry.charges`: :class:`Stack`, :class:`PolygonStack`, :class:`Insert`
  and their checks;
* :mod:`~smcsim.geometry.fractions`: open volume / face fractions, their stroke rates,
  column bounds and initial stack fill fractions.

All lengths in m, temperatures in K.
"""

from smcsim.geometry.charges import (
    Charge,
    Insert,
    PolygonStack,
    Stack,
    charge_points,
    check_charges,
    check_inserts_disjoint,
    footprint_points,
    polygon_overlap_area,
    stack_below_height,
)
from smcsim.geometry.fractions import (
    cell_open_fraction_rates,
    cell_open_fractions,
    column_bounds,
    face_open_fractions,
    stack_fractions,
)
from smcsim.geometry.grid import CartesianGrid
from smcsim.geometry.mold import SIDES, Mold, from_arrays
from smcsim.geometry.mold_shapes import MOLD_SHAPES, MoldShape, mold_shape_union, parse_mold_shape
from smcsim.geometry.shapes import (
    Bead,
    Rib,
    beaded_plate,
    dome,
    flat_box,
    flat_channel,
    ribbed_plate,
)
from smcsim.geometry.sources import (
    from_gray,
    from_image,
    from_stl,
    read_gray_array,
    read_gray_image,
    read_stl_triangles,
    vertical_hits,
)

__all__ = [
    "MOLD_SHAPES",
    "SIDES",
    "Bead",
    "CartesianGrid",
    "Charge",
    "Insert",
    "Mold",
    "MoldShape",
    "PolygonStack",
    "Rib",
    "Stack",
    "beaded_plate",
    "cell_open_fraction_rates",
    "cell_open_fractions",
    "charge_points",
    "check_charges",
    "check_inserts_disjoint",
    "column_bounds",
    "dome",
    "face_open_fractions",
    "flat_box",
    "flat_channel",
    "footprint_points",
    "from_arrays",
    "from_gray",
    "from_image",
    "from_stl",
    "mold_shape_union",
    "parse_mold_shape",
    "polygon_overlap_area",
    "read_gray_array",
    "read_gray_image",
    "read_stl_triangles",
    "ribbed_plate",
    "stack_below_height",
    "stack_fractions",
    "vertical_hits",
]
