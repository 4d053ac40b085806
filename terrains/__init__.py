"""Terrains and soils for tracked-env: grids, soil tables, tiled multi-pass state, generators, presets,
the train/test sampler, I/O and plots."""
from terrains.presets import PRESETS, TerrainConfig, TerrainSampler, iso8608, make, start_pose
from terrains.soils import SOILS, get_soil
from terrains.terrain import MultiPassState, Terrain
from terrains import io  # noqa: E402  (terrains.io.save / load / from_asc after `import terrains`)

__all__ = ["SOILS", "get_soil", "Terrain", "MultiPassState", "PRESETS", "TerrainConfig", "TerrainSampler",
           "make", "iso8608", "start_pose", "io"]
