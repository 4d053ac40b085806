"""Named terrain presets, generators, and the sampler for domain randomisation.

``make(preset, rng, **overrides)`` draws one terrain; ``TerrainSampler`` gives a fresh terrain per draw
from seed streams that keep training and test draws apart by construction: draw i of split s uses
``SeedSequence(seed, spawn_key=(s, i))``, and SeedSequence hashes distinct spawn keys into distinct streams,
so a controller is never scored on a terrain it was tuned on.

Every preset returns a straight strip (the vehicle starts near x = 5 m, y = 0, heading +x, with a course
along the strip) except ``driving_area``: a rectangle with a figure-of-eight loop course that crosses itself.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from terrains import features as F
from terrains.roughness import iso8608_field
from terrains.soils import SOILS, get_soil
from terrains.terrain import MEMORY_REFINE, Terrain

SPLITS = {"train": 0, "test": 1}


@dataclass(frozen=True)
class TerrainConfig:
    """What a preset draws.  Lengths in m, heights in m; ranges are (low, high) drawn uniformly."""

    length_m: float = 200.0
    width_m: float = 20.0
    cell_m: float = 0.05
    road_classes: tuple = ("C",)              # ISO 8608 classes, one drawn per terrain
    soils: tuple = ("rigid",)                 # soil names for the patches
    patch_m: float = 8.0                      # correlation length of the soil patches
    soil_cov: float = 0.0                     # coefficient of variation of the per-node Bekker moduli
    soil_corr_m: float = 3.0                  # its correlation length
    n_hills: int = 0
    hill_height_m: tuple = (0.0, 0.0)
    hill_radius_m: tuple = (8.0, 25.0)
    n_obstacles: int = 0
    obstacle_height_m: tuple = (0.05, 0.15)
    obstacle_length_m: tuple = (0.4, 0.8)
    obstacle_spacing_m: tuple = (6.0, 12.0)
    n_mud_holes: int = 0
    mud_radius_m: tuple = (1.5, 4.0)
    mud_depth_m: float = 0.15
    mud_soil: str = "clayey_soil"
    n_old_ruts: int = 0
    old_rut_depth_m: float = 0.05
    loop_course: bool = False
    # the soil memory's grid: nodes per elevation cell (``Terrain.memory_refine``; 1, the default: the memory
    # on the elevation grid; 4 halves the static sinkage error at 1.9x the time, the same comfort: README)
    memory_refine: int = MEMORY_REFINE

    def __post_init__(self):
        for name in ("length_m", "width_m", "cell_m", "patch_m", "soil_corr_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"TerrainConfig.{name} = {v!r} must be a finite number > 0")
        if self.cell_m > 0.5:
            raise ValueError(f"TerrainConfig.cell_m = {self.cell_m} m is outside (0, 0.5]: the track nodes are "
                             "8 cm apart")
        if isinstance(self.memory_refine, bool) or not isinstance(self.memory_refine, (int, np.integer)) \
                or not 1 <= self.memory_refine <= 8:
            raise ValueError(f"TerrainConfig.memory_refine = {self.memory_refine!r} must be an integer in [1, 8]")
        if self.length_m < 20 or self.width_m < 6:
            raise ValueError(f"TerrainConfig: length_m = {self.length_m}, width_m = {self.width_m} must be at "
                             "least 20 x 6 m for the vehicle")
        if (self.length_m / self.cell_m) * (self.width_m / self.cell_m) > 2e7:
            raise ValueError("TerrainConfig: more than 2e7 grid nodes; use a coarser cell_m")
        for name in ("n_hills", "n_obstacles", "n_mud_holes", "n_old_ruts"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= v <= 1000:
                raise ValueError(f"TerrainConfig.{name} = {v!r} must be an integer in [0, 1000]")
        if not self.soils:
            raise ValueError("TerrainConfig.soils must name at least one soil")
        for s in list(self.soils) + [self.mud_soil]:
            get_soil(s)
        from terrains.roughness import class_gd0
        for c in self.road_classes:
            if c is not None:
                class_gd0(c)
        for name in ("hill_height_m", "hill_radius_m", "obstacle_height_m", "obstacle_length_m",
                     "obstacle_spacing_m", "mud_radius_m"):
            v = getattr(self, name)
            if (not isinstance(v, tuple) or len(v) != 2 or not all(isinstance(a, (int, float)) and math.isfinite(a)
                                                                    for a in v) or v[0] > v[1] or v[0] < 0):
                raise ValueError(f"TerrainConfig.{name} = {v!r} must be a (low, high) pair with 0 <= low <= high")
        if not (0 <= self.soil_cov <= 2):
            raise ValueError(f"TerrainConfig.soil_cov = {self.soil_cov} outside [0, 2]")
        if not (0 <= self.mud_depth_m <= 1 and 0 <= self.old_rut_depth_m <= 0.5):
            raise ValueError("TerrainConfig.mud_depth_m must be in [0, 1], old_rut_depth_m in [0, 0.5]")


PRESETS: dict[str, TerrainConfig] = {
    "flat_rigid": TerrainConfig(length_m=120.0, width_m=12.0, road_classes=(None,)),
    "rigid_obstacles": TerrainConfig(length_m=120.0, width_m=12.0, road_classes=("A",), n_obstacles=6),
    "rigid_rough": TerrainConfig(road_classes=("C", "D")),
    "sand": TerrainConfig(soils=("dry_sand",), road_classes=("C", "D"), soil_cov=0.25, n_hills=4,
                          hill_height_m=(0.3, 1.0)),
    "sandy_loam": TerrainConfig(soils=("sandy_loam",), road_classes=("C", "D"), soil_cov=0.25,
                                n_old_ruts=2),
    "snow": TerrainConfig(soils=("snow",), road_classes=("B", "C"), soil_cov=0.3, n_hills=3,
                          hill_height_m=(0.3, 1.0)),
    "mixed_offroad": TerrainConfig(soils=("sandy_loam", "clayey_soil", "dry_sand", "lete_sand"),
                                   road_classes=("D", "E"), soil_cov=0.3, n_hills=6, hill_height_m=(0.3, 1.5),
                                   n_mud_holes=4, n_old_ruts=3),
    "driving_area": TerrainConfig(length_m=120.0, width_m=60.0, soils=("sandy_loam", "lete_sand"),
                                  road_classes=("C",), soil_cov=0.2, patch_m=15.0, n_hills=10,
                                  hill_height_m=(0.5, 2.0), hill_radius_m=(10.0, 30.0), loop_course=True),
}


def _config(preset: "str | TerrainConfig", overrides: dict[str, Any]) -> tuple[str, TerrainConfig]:
    if isinstance(preset, TerrainConfig):
        name, cfg = "custom", preset
    elif isinstance(preset, str):
        if preset not in PRESETS:
            raise ValueError(f"terrain preset = {preset!r} is not known; valid presets: {sorted(PRESETS)}")
        name, cfg = preset, PRESETS[preset]
    else:
        raise ValueError(f"terrain preset must be a name or a TerrainConfig, got {type(preset).__name__}")
    if overrides:
        known = {f.name for f in fields(TerrainConfig)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(f"unknown terrain option(s) {unknown}; valid: {sorted(known)}")
        cfg = replace(cfg, **{k: (tuple(v) if isinstance(v, list) else v) for k, v in overrides.items()})
    return name, cfg


def make(preset: "str | TerrainConfig", rng: np.random.Generator, **overrides: Any) -> Terrain:
    """One terrain drawn from ``preset`` (a name in ``PRESETS`` or a ``TerrainConfig``) with ``rng``."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"terrains.make: rng must be a numpy.random.Generator, got {type(rng).__name__}")
    name, c = _config(preset, overrides)
    nx = int(round(c.length_m / c.cell_m)) + 1
    ny = int(round(c.width_m / c.cell_m)) + 1
    shape = (nx, ny)
    origin = (-5.0, -0.5 * c.width_m) if not c.loop_course else (0.0, 0.0)
    x = origin[0] + c.cell_m * np.arange(nx)
    y = origin[1] + c.cell_m * np.arange(ny)
    X, Y = np.meshgrid(x, y, indexing="ij")
    elev = np.zeros(shape)
    road_class = c.road_classes[int(rng.integers(len(c.road_classes)))]
    if road_class is not None:
        elev += iso8608_field(road_class, shape, c.cell_m, rng)
    if c.n_hills:
        elev += F.hills(X, Y, rng, c.n_hills, float(rng.uniform(*c.hill_height_m)), c.hill_radius_m)
    if c.n_obstacles:
        starts, xo = [], 8.0
        for _ in range(c.n_obstacles):
            starts.append(xo)
            xo += float(rng.uniform(*c.obstacle_spacing_m))
        h_obs = float(rng.uniform(*c.obstacle_height_m))
        l_obs = float(rng.uniform(*c.obstacle_length_m))
        elev += F.obstacle_profile(x, starts, h_obs, l_obs)[:, None]
    soils = [get_soil(s) for s in c.soils]
    soil_index = F.soil_patches(shape, c.cell_m, len(soils), c.patch_m, rng)
    if c.n_mud_holes:
        dz, mask = F.mud_holes(X, Y, rng, c.n_mud_holes, c.mud_radius_m, c.mud_depth_m)
        elev += dz
        mud = get_soil(c.mud_soil)
        if mud not in soils:
            soils.append(mud)
        soil_index[mask] = soils.index(mud)
    scale = F.soil_scatter(shape, c.cell_m, c.soil_cov, c.soil_corr_m, rng)
    base_rut = F.old_ruts(X, Y, rng, c.n_old_ruts, c.old_rut_depth_m) if c.n_old_ruts else None
    if c.loop_course:
        course = F.loop_course(x.mean(), y.mean(), 0.38 * (x[-1] - x[0]), 0.7 * (y[-1] - y[0]))
        closed = True
    else:
        course = np.array([[0.0, 0.0], [x[-1] - 2.0, 0.0]])
        closed = False
    t = Terrain(elev, c.cell_m, soils, soil_index=soil_index, origin=origin, soil_scale=scale,
                base_rut=base_rut, course=course, course_closed=closed, name=name, memory_refine=c.memory_refine)
    return t


def start_pose(terrain: Terrain) -> tuple[float, float, float]:
    """Where a vehicle starts on a preset terrain: (x, y, yaw) at the course's start, heading along it."""
    c = terrain.course
    if c is None:
        x0, x1, y0, y1 = terrain.bounds
        return x0 + 5.0, 0.5 * (y0 + y1), 0.0
    d = c[1] - c[0]
    return float(c[0, 0]), float(c[0, 1]), float(math.atan2(d[1], d[0]))


@dataclass
class TerrainSampler:
    """A fresh terrain per draw from a preset or config, on the ``split``'s seed stream.

    ``sample()`` draws the next terrain; ``sample(i)`` draw number i.  Train and test streams are disjoint
    by construction (different SeedSequence spawn keys)."""

    preset: "str | TerrainConfig" = "mixed_offroad"
    seed: int = 0
    split: str = "train"
    overrides: dict = field(default_factory=dict)
    index: int = 0

    def __post_init__(self):
        if self.split not in SPLITS:
            raise ValueError(f"TerrainSampler.split = {self.split!r}; valid: {sorted(SPLITS)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"TerrainSampler.seed = {self.seed!r} must be an integer >= 0")
        _config(self.preset, self.overrides)

    def seed_sequence(self, i: int) -> np.random.SeedSequence:
        return np.random.SeedSequence(int(self.seed), spawn_key=(SPLITS[self.split], int(i)))

    def sample(self, i: int | None = None) -> Terrain:
        if i is None:
            i = self.index
            self.index += 1
        return make(self.preset, np.random.default_rng(self.seed_sequence(i)), **self.overrides)


def iso8608(road_class: str, length_m: float, width_m: float, cell_m: float, rng: np.random.Generator,
            soil: str = "rigid") -> Terrain:
    """A strip with ISO 8608 roughness of ``road_class`` on homogeneous ``soil``."""
    return make(TerrainConfig(length_m=length_m, width_m=width_m, cell_m=cell_m, road_classes=(road_class,),
                              soils=(soil,)), rng)
