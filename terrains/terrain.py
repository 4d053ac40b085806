"""Terrain: elevation grid, soil lookup table, and the multi-pass soil state.

The grid is node-based: ``elevation[i, j]`` is the height at ``x = x0 + i * cell_m``, ``y = y0 + j * cell_m``
(first axis along x).  The kernels interpolate elevation and rut bilinearly between nodes and take the soil
of the nearest node.  A point outside ``[x0, x_max] x [y0, y_max]`` is off the map: the kernels flag the
vehicle (status bit ``STATUS_OFF_MAP``) instead of clamping.

The multi-pass state (``MultiPassState``) lives beside the read-only base grids: per node the plastic
sinkage (rut depth below the original surface) and the largest pressure seen.  It can be kept from run to
run, copied, or reset; several vehicles can share one base terrain, each with its own state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tracked_env.params import SoilParams, pack_soil
from terrains.soils import get_soil

N_GRID = 5  # grid vector: x0, y0, cell, nx, ny


@dataclass
class MultiPassState:
    """Per-node soil memory.  ``rut``: plastic sinkage below the original surface [m] (never decreases);
    ``p_max``: the largest pressure the node has carried [Pa]; ``passes``: loadings past the virgin curve."""

    rut: np.ndarray
    p_max: np.ndarray

    @classmethod
    def zeros(cls, shape: tuple[int, int]) -> "MultiPassState":
        return cls(np.zeros(shape), np.zeros(shape))

    def copy(self) -> "MultiPassState":
        return MultiPassState(self.rut.copy(), self.p_max.copy())

    def reset(self) -> None:
        self.rut[...] = 0.0
        self.p_max[...] = 0.0

    @property
    def nbytes(self) -> int:
        return self.rut.nbytes + self.p_max.nbytes


class Terrain:
    """Elevation grid plus soil lookup table plus multi-pass state."""

    def __init__(self, elevation: np.ndarray, cell_m: float, soils: "list[SoilParams | str]",
                 soil_index: np.ndarray | None = None, origin: tuple[float, float] = (0.0, 0.0)):
        elevation = np.asarray(elevation, dtype=np.float64)
        if elevation.ndim != 2 or elevation.shape[0] < 2 or elevation.shape[1] < 2:
            raise ValueError(f"Terrain.elevation must be a 2-D array of at least 2x2 nodes, got shape "
                             f"{elevation.shape}")
        if not np.all(np.isfinite(elevation)):
            bad = np.argwhere(~np.isfinite(elevation))[0]
            raise ValueError(f"Terrain.elevation has a non-finite value at node {tuple(bad)}; every "
                             "elevation must be finite")
        if not (isinstance(cell_m, (int, float)) and math.isfinite(cell_m) and cell_m > 0):
            raise ValueError(f"Terrain.cell_m = {cell_m!r} must be a finite number > 0 [m]")
        if len(soils) == 0:
            raise ValueError("Terrain.soils must name at least one soil")
        self.soils = [get_soil(s) for s in soils]
        if soil_index is None:
            soil_index = np.zeros(elevation.shape, dtype=np.int64)
        soil_index = np.asarray(soil_index)
        if soil_index.shape != elevation.shape:
            raise ValueError(f"Terrain.soil_index has shape {soil_index.shape}, elevation has "
                             f"{elevation.shape}; they must match")
        if soil_index.size and (soil_index.min() < 0 or soil_index.max() >= len(self.soils)):
            raise ValueError(f"Terrain.soil_index values must lie in [0, {len(self.soils) - 1}], got "
                             f"[{soil_index.min()}, {soil_index.max()}]")
        ox, oy = (float(v) for v in origin)
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise ValueError(f"Terrain.origin = {origin!r} must be finite [m]")
        self.elevation = elevation
        self.elevation.flags.writeable = False
        self.soil_index = soil_index.astype(np.int64)
        self.soil_index.flags.writeable = False
        self.cell_m = float(cell_m)
        self.origin = (ox, oy)
        self.soil_table = np.stack([pack_soil(s) for s in self.soils])
        self.state = MultiPassState.zeros(elevation.shape)

    # geometry ---------------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.elevation.shape

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """x_min, x_max, y_min, y_max [m]."""
        nx, ny = self.shape
        return (self.origin[0], self.origin[0] + (nx - 1) * self.cell_m,
                self.origin[1], self.origin[1] + (ny - 1) * self.cell_m)

    def grid_vector(self) -> np.ndarray:
        nx, ny = self.shape
        return np.array([self.origin[0], self.origin[1], self.cell_m, nx, ny], dtype=np.float64)

    def height(self, x: float, y: float) -> float:
        """Original surface height at (x, y), bilinear [m] (Python, for scripts and tests)."""
        return float(_bilinear_py(self.elevation, self.grid_vector(), x, y))

    def rut_at(self, x: float, y: float) -> float:
        return float(_bilinear_py(self.state.rut, self.grid_vector(), x, y))

    # state ------------------------------------------------------------------------------------------
    def new_state(self) -> MultiPassState:
        return MultiPassState.zeros(self.shape)

    def reset_state(self) -> None:
        self.state.reset()

    # constructors -----------------------------------------------------------------------------------
    @classmethod
    def flat(cls, soil: "SoilParams | str" = "rigid", length_m: float = 60.0, width_m: float = 12.0,
             cell_m: float = 0.05, origin: tuple[float, float] | None = None) -> "Terrain":
        """Flat homogeneous ground; the vehicle starts near x = 5 m, y = 0 (origin (-5, -width/2))."""
        nx = int(round(length_m / cell_m)) + 1
        ny = int(round(width_m / cell_m)) + 1
        if origin is None:
            origin = (-5.0, -width_m / 2)
        return cls(np.zeros((nx, ny)), cell_m, [soil], origin=origin)

    @classmethod
    def obstacle_course(cls, n_obstacles: int = 6, height_m: float = 0.10, length_m: float = 0.60,
                        spacing_m: float = 8.0, first_x_m: float = 8.0, width_m: float = 12.0,
                        cell_m: float = 0.05) -> "Terrain":
        """The model's validation course: a rigid street with obstacles across the whole width.

        Each obstacle is a cosine bump ``h = H/2 (1 - cos(2 pi s / length))`` (smooth, so the pitch
        response is the vehicle's, not the grid's)."""
        for name, v, lo in (("n_obstacles", n_obstacles, 0), ("height_m", height_m, 0.0),
                            ("length_m", length_m, cell_m), ("spacing_m", spacing_m, length_m)):
            if not (math.isfinite(v) and v >= lo):
                raise ValueError(f"obstacle_course.{name} = {v!r} must be >= {lo}")
        total = first_x_m + n_obstacles * spacing_m + 15.0
        t = cls.flat("rigid", length_m=total + 5.0, width_m=width_m, cell_m=cell_m)
        x = t.origin[0] + np.arange(t.shape[0]) * cell_m
        h = np.zeros_like(x)
        for k in range(n_obstacles):
            s = x - (first_x_m + k * spacing_m)
            inside = (s >= 0) & (s <= length_m)
            h[inside] = 0.5 * height_m * (1 - np.cos(2 * np.pi * s[inside] / length_m))
        elev = np.repeat(h[:, None], t.shape[1], axis=1)
        return cls(elev, cell_m, ["rigid"], origin=t.origin)


def _bilinear_py(grid: np.ndarray, gv: np.ndarray, x: float, y: float) -> float:
    """Slow reference of the kernels' bilinear lookup; NaN off the map."""
    x0, y0, cell, nx, ny = gv
    fx, fy = (x - x0) / cell, (y - y0) / cell
    if not (0 <= fx <= nx - 1 and 0 <= fy <= ny - 1):
        return float("nan")
    i, j = min(int(fx), int(nx) - 2), min(int(fy), int(ny) - 2)
    tx, ty = fx - i, fy - j
    return ((1 - tx) * (1 - ty) * grid[i, j] + tx * (1 - ty) * grid[i + 1, j]
            + (1 - tx) * ty * grid[i, j + 1] + tx * ty * grid[i + 1, j + 1])
