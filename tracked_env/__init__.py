"""tracked-env: a tracked vehicle on deformable soil, for active-suspension research."""
from tracked_env.params import SoilParams, VehicleParams

__version__ = "0.1.0"
__all__ = ["SoilParams", "VehicleParams", "__version__"]
