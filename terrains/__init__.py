"""Terrains and soils for tracked-env.  This first version holds the simulator's minimal terrain (flat
homogeneous soil, rigid pavement, the six-obstacle validation course) and the named soils."""
from terrains.soils import SOILS, get_soil
from terrains.terrain import MultiPassState, Terrain

__all__ = ["SOILS", "get_soil", "Terrain", "MultiPassState"]
