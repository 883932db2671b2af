"""Fiber orientation: closures, evolution models, aspect ratios, batched integration.

Interfaces other code relies on (architecture.md): :func:`closure`, :func:`rate`,
:func:`evolve`, :func:`cox_aspect_ratio`, :func:`zhang_aspect_ratio`,
:func:`shape_factor`, :func:`jeffery_angle`. Also: random directions and the A0
projection (thesis 5.1, 5.2), discrete orientation tensors (5.46), concentration regimes
(2.5 - 2.7), contact estimates (2.51, 2.54), and principal values, directions and in-plane
ellipses of orientation tensors for output (:func:`principal_orientation`,
:func:`orientation_ellipse`).
"""

from smcsim.orientation.aspect import (
    cox_aspect_ratio,
    jeffery_angle,
    jeffery_period,
    shape_factor,
    zhang_aspect_ratio,
)
from smcsim.orientation.closures import CLOSURES, closure, closure_names
from smcsim.orientation.contacts import (
    concentration_regime,
    contacts_per_fiber,
    contacts_per_volume,
    monte_carlo_contacts,
    number_density,
    orientation_functions,
    orientation_functions_named,
    segment_closest_points,
)
from smcsim.orientation.flows import (
    FLOWS,
    HomogeneousFlow,
    make_flow,
    planar_elongation,
    planar_elongation_gradient,
    shear_elongation,
    shear_elongation_gradient,
    simple_shear,
    simple_shear_gradient,
    uniaxial_elongation,
    uniaxial_elongation_gradient,
)
from smcsim.orientation.integrate import IntegrationStats, evolve
from smcsim.orientation.models import MODELS, OrientationModel, model_names, rate
from smcsim.orientation.principal import orientation_ellipse, principal_orientation
from smcsim.orientation.sampling import (
    INITIAL_STATES,
    discrete_orientation_tensor,
    discrete_orientation_tensor4,
    initial_state,
    project_directions,
    random_directions,
    sample_directions,
)

__all__ = [
    "CLOSURES",
    "FLOWS",
    "INITIAL_STATES",
    "MODELS",
    "HomogeneousFlow",
    "IntegrationStats",
    "OrientationModel",
    "closure",
    "closure_names",
    "concentration_regime",
    "contacts_per_fiber",
    "contacts_per_volume",
    "cox_aspect_ratio",
    "discrete_orientation_tensor",
    "discrete_orientation_tensor4",
    "evolve",
    "initial_state",
    "jeffery_angle",
    "jeffery_period",
    "make_flow",
    "model_names",
    "monte_carlo_contacts",
    "number_density",
    "orientation_ellipse",
    "orientation_functions",
    "orientation_functions_named",
    "planar_elongation",
    "planar_elongation_gradient",
    "principal_orientation",
    "project_directions",
    "random_directions",
    "rate",
    "sample_directions",
    "segment_closest_points",
    "shape_factor",
    "shear_elongation",
    "shear_elongation_gradient",
    "simple_shear",
    "simple_shear_gradient",
    "uniaxial_elongation",
    "uniaxial_elongation_gradient",
    "zhang_aspect_ratio",
]
