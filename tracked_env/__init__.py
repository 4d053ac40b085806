"""tracked-env: a tracked vehicle on deformable soil, for active-suspension research.

``import tracked_env`` registers ``TrackedVehicle-v0`` with Gymnasium (``gymnasium.make("TrackedVehicle-v0")``;
``gymnasium.make("tracked_env:TrackedVehicle-v0")`` imports this module itself), with a vector entry point:
``gymnasium.make_vec("TrackedVehicle-v0", num_envs=64)`` steps 64 vehicles in one numba call
(``tracked_env.vector``; ``tracked_env.sb3_vec.TrackedVecEnv`` is the same for Stable-Baselines3).
It does not import Gymnasium itself (``tracked_env.registration`` registers when Gymnasium is loaded), so
the packages that only need the parameters (``terrains``) stay light.
"""
from tracked_env.params import SoilParams, VehicleParams
from tracked_env.registration import register_when_gymnasium_loads

__version__ = "0.1.0"
__all__ = ["SoilParams", "VehicleParams", "__version__"]

register_when_gymnasium_loads()
