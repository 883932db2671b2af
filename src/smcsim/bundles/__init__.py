"""Direct Bundle Simulation: fiber bundles as overdamped chains in the paste (thesis ch. 5).

Layers inside: ``data`` (structure of arrays), ``generation`` (5.1 - 5.3), ``drag``
(5.16 - 5.21), ``neighbours`` (cell list), ``contacts`` (5.23 - 5.44), ``chains``
(implicit truss), ``flows`` (prescribed flows) and ``stepping`` (one overdamped step).
"""

from smcsim.bundles.contacts import ContactCoupling, ContactLaw, contact_couplings, contact_forces
from smcsim.bundles.data import Bundles, concatenate, equivalent_diameter, straight_bundle
from smcsim.bundles.drag import RESISTANCE_LAWS, grid_sample, grid_spread, resistance_law
from smcsim.bundles.flows import (
    GridVelocitySequence,
    PlanarElongation,
    SimpleShear,
    SqueezeFlow,
    UniaxialElongation,
)
from smcsim.bundles.generation import BundleSpec, generate_bundles
from smcsim.bundles.neighbours import SegmentNeighbours
from smcsim.bundles.stepping import BundleState, BundleStepper
from smcsim.bundles.system import BundleSystem

__all__ = [
    "RESISTANCE_LAWS",
    "BundleSpec",
    "BundleState",
    "BundleStepper",
    "BundleSystem",
    "Bundles",
    "ContactCoupling",
    "ContactLaw",
    "GridVelocitySequence",
    "PlanarElongation",
    "SegmentNeighbours",
    "SimpleShear",
    "SqueezeFlow",
    "UniaxialElongation",
    "concatenate",
    "contact_couplings",
    "contact_forces",
    "equivalent_diameter",
    "generate_bundles",
    "grid_sample",
    "grid_spread",
    "resistance_law",
    "straight_bundle",
]
