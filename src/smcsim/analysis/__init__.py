"""Evaluation of bundle results: curvature, mapping to meshes, contacts, separation.

* :mod:`~smcsim.analysis.curvature`: discrete chain curvature (5.42) per node and segment;
* :mod:`~smcsim.analysis.clipping`: exact segment-cell clipping on Cartesian grids;
* :mod:`~smcsim.analysis.mesh_clipping`: the same on tetrahedral / hexahedral meshes;
* :mod:`~smcsim.analysis.mapping`: fiber volume fraction (5.45), orientation tensors (5.46)
  and fiber length per cell, fiber-matrix separation regions;
* :mod:`~smcsim.analysis.bundle_stats`: bundle displacement, global orientation tensor,
  contacts per segment;
* :mod:`~smcsim.analysis.surface_frame`: orientation tensors in the tangent-normal frame
  of a curved mold surface (a knit line on a dome read along and across it).

All lengths in m, areas in m^2, volumes in m^3.
"""

from smcsim.analysis.bundle_stats import (
    bundle_centroids,
    bundle_displacement,
    contacts_per_segment_summary,
    global_orientation,
    node_displacement,
)
from smcsim.analysis.clipping import ClippedSegments, clip_segments_to_grid
from smcsim.analysis.curvature import node_curvature, segment_curvature
from smcsim.analysis.mapping import (
    MappedFields,
    SeparationRegions,
    map_bundles,
    map_to_grid,
    map_to_mesh,
    separation_regions,
)
from smcsim.analysis.mesh_clipping import (
    CELL_TYPES,
    HEXAHEDRON_TETRAHEDRA,
    cell_volumes,
    clip_segments_to_cells,
)
from smcsim.analysis.surface_frame import (
    column_mean,
    frame_components,
    lower_surface,
    surface_frame,
)

__all__ = [
    "CELL_TYPES",
    "HEXAHEDRON_TETRAHEDRA",
    "ClippedSegments",
    "MappedFields",
    "SeparationRegions",
    "bundle_centroids",
    "bundle_displacement",
    "cell_volumes",
    "clip_segments_to_cells",
    "clip_segments_to_grid",
    "column_mean",
    "contacts_per_segment_summary",
    "frame_components",
    "global_orientation",
    "lower_surface",
    "map_bundles",
    "map_to_grid",
    "map_to_mesh",
    "node_curvature",
    "node_displacement",
    "segment_curvature",
    "separation_regions",
    "surface_frame",
]
