"""Direct Bundle Simulation: fiber bundles as overdamped chains in the paste (thesis ch. 5)."""

from smcsim.bundles.data import Bundles, equivalent_diameter

__all__ = ["Bundles", "equivalent_diameter"]
