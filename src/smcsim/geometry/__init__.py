"""Molds as height fields z_lower(x, y), z_upper(x, y) - s and their open fractions on a grid.

* :mod:`~smcsim.geometry.mold`: :class:`Mold` (raster, bilinear lookups, normals, volume)
  and :func:`from_arrays`;
* :mod:`~smcsim.geometry.shapes`: flat boxes and channels, ribbed and beaded plates, dome;
* :mod:`~smcsim.geometry.sources`: heightmap images and STL bodies (vertical ray casting);
* :mod:`~smcsim.geometry.grid`: the flow solver's :class:`CartesianGrid`;
* :mod:`~smcsim.geometry.charges`: :class:`Stack`, :class:`Insert` and their checks;
* :mod:`~smcsim.geometry.fractions`: open volume / face fractions, their stroke rates,
  column bounds and initial stack fill fractions.

All lengths in m, temperatures in K.
"""

from smcsim.geometry.charges import (
    Insert,
    Stack,
    check_charges,
    check_inserts_disjoint,
    footprint_points,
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
from smcsim.geometry.shapes import (
    Bead,
    Rib,
    beaded_plate,
    dome,
    flat_box,
    flat_channel,
    ribbed_plate,
)
from smcsim.geometry.sources import from_image, from_stl, vertical_hits

__all__ = [
    "SIDES",
    "Bead",
    "CartesianGrid",
    "Insert",
    "Mold",
    "Rib",
    "Stack",
    "beaded_plate",
    "cell_open_fraction_rates",
    "cell_open_fractions",
    "check_charges",
    "check_inserts_disjoint",
    "column_bounds",
    "dome",
    "face_open_fractions",
    "flat_box",
    "flat_channel",
    "footprint_points",
    "from_arrays",
    "from_image",
    "from_stl",
    "ribbed_plate",
    "stack_below_height",
    "stack_fractions",
    "vertical_hits",
]
