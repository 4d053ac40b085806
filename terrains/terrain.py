"""Terrain: elevation grid, soil lookup table, and the multi-pass soil state.

The grid is node-based: ``elevation[i, j]`` is the height at ``x = x0 + i * cell_m``, ``y = y0 + j * cell_m``
(first axis along x).  The kernels interpolate elevation and rut bilinearly between nodes and take the soil
(and its per-node scale factor on the Bekker moduli) of the nearest node.  A point outside
``[x0, x_max] x [y0, y_max]`` is off the map: the kernels flag the vehicle (status bit ``STATUS_OFF_MAP``;
the env ends the episode) instead of clamping or raising an index error.

The base grids are read-only and shared by every vehicle on the terrain.  The multi-pass state
(``MultiPassState``: plastic sinkage and residual shear displacement per node) is tiled: only the
32 x 32-node tiles a vehicle has deformed hold memory.  It lives on a finer grid than the elevation, the
*memory grid*: the same origin and extent, ``memory_refine`` (default ``MEMORY_REFINE`` = 1: the elevation
grid itself) nodes per elevation cell.  With the multi-pass write along each node's path the comfort does not
depend on it (``benchmarks/convergence.py --memory-refine K``: 5 cm to 6 mm within 0.3 %); the static sinkage
does (sandy loam +22 % against the string at 5 cm, +11 % at 1.25 cm), at 1.9x the time per substep.  ``Terrain.state`` is the state of the terrain's own vehicle (vehicle 0 of
a ``Simulator``); keep it for the next run (multi-pass across runs), ``copy()`` it, or ``reset_state()``
to the terrain's base state (virgin soil plus any ruts the terrain came with).
"""
from __future__ import annotations

import math

import numpy as np

from tracked_env.params import SoilParams, pack_soil
from tracked_env.sim.state import MEMORY_REFINE, N_GRID, MultiPassState, memory_grid_shape  # noqa: F401  (re-exported)
from terrains.soils import get_soil



def _as_float_grid(name: str, arr) -> np.ndarray:
    """A real-valued float64 array, or ValueError naming the field (strings, objects, complex numbers)."""
    a = np.asarray(arr)
    if a.dtype.kind not in "iuf":
        raise ValueError(f"Terrain.{name} must hold real numbers [m], got dtype {a.dtype}")
    return a.astype(np.float64)


def _check_grid(name: str, arr: np.ndarray, shape: tuple[int, int]) -> None:
    if arr.shape != shape:
        raise ValueError(f"Terrain.{name} has shape {arr.shape}, elevation has {shape}; they must match")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"Terrain.{name} has a non-finite value at node {tuple(bad)}")


class Terrain:
    """Elevation grid + soil lookup table (+ per-node scatter) + multi-pass state (+ optional course).

    ``soils``: the soil table (SoilParams or names of ``terrains.SOILS``); ``soil_index`` (nx, ny): which
    soil at each node; ``soil_scale`` (nx, ny): factor on k_c and k_phi at each node (1: as tabulated);
    ``base_rut`` (nx, ny): ruts the terrain comes with [m] (compacted soil: the reload line follows from the
    depth, Wong's repetitive loading; no shear memory); ``course``: waypoints (n, 2) [m] of a course to drive,
    ``course_closed`` whether it is a loop; ``name``: label of the generator or preset.
    """

    def __init__(self, elevation: np.ndarray, cell_m: float, soils: "list[SoilParams | str]",
                 soil_index: np.ndarray | None = None, origin: tuple[float, float] = (0.0, 0.0),
                 soil_scale: np.ndarray | None = None, base_rut: np.ndarray | None = None,
                 course: np.ndarray | None = None, course_closed: bool = False, name: str = "terrain",
                 memory_refine: int = MEMORY_REFINE):
        elevation = _as_float_grid("elevation", elevation)
        if isinstance(memory_refine, bool) or not isinstance(memory_refine, (int, np.integer)) \
                or not 1 <= memory_refine <= 8:
            raise ValueError(f"Terrain.memory_refine = {memory_refine!r} must be an integer in [1, 8] (memory grid "
                             "nodes per elevation cell)")
        self.memory_refine = int(memory_refine)
        if elevation.ndim != 2 or elevation.shape[0] < 2 or elevation.shape[1] < 2:
            raise ValueError(f"Terrain.elevation must be a 2-D array of at least 2x2 nodes, got shape "
                             f"{elevation.shape}")
        _check_grid("elevation", elevation, elevation.shape)
        if isinstance(cell_m, bool) or not (isinstance(cell_m, (int, float, np.floating)) and math.isfinite(cell_m)
                                            and cell_m > 0):
            raise ValueError(f"Terrain.cell_m = {cell_m!r} must be a finite number > 0 [m]")
        if not isinstance(soils, (list, tuple)) or len(soils) == 0:
            raise ValueError("Terrain.soils must be a non-empty list of SoilParams or soil names")
        self.soils = [get_soil(s) for s in soils]
        shape = elevation.shape
        if soil_index is None:
            soil_index = np.zeros(shape, dtype=np.int64)
        soil_index = np.asarray(soil_index)
        if soil_index.shape != shape:
            raise ValueError(f"Terrain.soil_index has shape {soil_index.shape}, elevation has {shape}; they "
                             "must match")
        if not np.issubdtype(soil_index.dtype, np.integer):
            raise ValueError(f"Terrain.soil_index must hold integers, got dtype {soil_index.dtype}")
        if soil_index.size and (soil_index.min() < 0 or soil_index.max() >= len(self.soils)):
            raise ValueError(f"Terrain.soil_index values must lie in [0, {len(self.soils) - 1}], got "
                             f"[{soil_index.min()}, {soil_index.max()}]")
        if soil_scale is None:
            soil_scale = np.ones(shape)
        soil_scale = _as_float_grid('soil_scale', soil_scale)
        _check_grid("soil_scale", soil_scale, shape)
        if soil_scale.min() <= 0:
            raise ValueError(f"Terrain.soil_scale must be > 0 everywhere, got minimum {soil_scale.min()}")
        try:
            ox, oy = (float(v) for v in origin)
        except (TypeError, ValueError):
            raise ValueError(f"Terrain.origin = {origin!r} must be two numbers [m]") from None
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise ValueError(f"Terrain.origin = {origin!r} must be finite [m]")
        if len(self.soils) > 127:
            raise ValueError(f"Terrain.soils: {len(self.soils)} soils, at most 127")
        # compact, fixed dtypes (one compiled kernel for every terrain): a 200 m x 20 m strip at 5 cm cells
        # costs 6.4 + 1.6 + 6.4 MB, shared read-only by every vehicle on it
        self.elevation = np.ascontiguousarray(elevation, dtype=np.float32)
        self.elevation.flags.writeable = False
        self.soil_index = np.ascontiguousarray(soil_index, dtype=np.int8)
        self.soil_index.flags.writeable = False
        self.soil_scale = np.ascontiguousarray(soil_scale, dtype=np.float32)
        self.soil_scale.flags.writeable = False
        self.cell_m = float(cell_m)
        self.origin = (ox, oy)
        self.name = str(name)
        self.soil_table = np.stack([pack_soil(s) for s in self.soils])
        if course is not None:
            course = np.asarray(course, dtype=np.float64)
            if course.ndim != 2 or course.shape[1] != 2 or course.shape[0] < 2 or not np.all(np.isfinite(course)):
                raise ValueError(f"Terrain.course must be finite waypoints of shape (n >= 2, 2), got "
                                 f"{course.shape}")
        self.course = course
        self.course_closed = bool(course_closed)
        self.base_rut = None
        if base_rut is not None:
            base_rut = _as_float_grid('base_rut', base_rut).astype(np.float32)
            _check_grid("base_rut", base_rut, shape)
            if base_rut.min() < 0:
                raise ValueError("Terrain.base_rut must be >= 0 [m]")
            self.base_rut = base_rut
            self.base_rut.flags.writeable = False
        self.base_state = self._make_base_state()
        self.state = self.base_state.copy()

    def _make_base_state(self) -> MultiPassState:
        st = MultiPassState.zeros(self.memory_shape, 16)
        if self.base_rut is not None and np.any(self.base_rut > 0):
            # an old rut is compacted soil: the reload line follows from its depth (Wong's law on the virgin
            # curve, ``sim.soil``); rigid ground keeps no rut; it carries no shear memory.  On the memory
            # grid: the elevation grid's bilinear rut sampled at the memory nodes (the same surface), rigid
            # where the nearest elevation node is
            soft = np.zeros(self.shape, bool)
            for k, s in enumerate(self.soils):
                if not s.rigid:
                    soft |= self.soil_index == k
            rut = self.to_memory_grid(np.where(soft, self.base_rut, 0.0))
            rut = np.where(self.to_memory_grid(soft.astype(np.float64), nearest=True) > 0.5, rut, 0.0)
            need = st.tiles_needed(rut)
            st = MultiPassState.zeros(self.memory_shape, max(16, need))
            st.write_dense(rut.astype(np.float32))
        return st

    @property
    def memory_shape(self) -> tuple[int, int]:
        """The memory grid's nodes (nx, ny): ``memory_refine`` per elevation cell, the same extent."""
        return memory_grid_shape(*self.shape, self.memory_refine)

    @property
    def memory_cell_m(self) -> float:
        return self.cell_m / self.memory_refine

    def to_memory_grid(self, grid: np.ndarray, nearest: bool = False) -> np.ndarray:
        """An elevation-grid field at the memory grid's nodes: bilinear (the surface the kernels read, which
        the finer grid reproduces exactly), or the nearest elevation node's value."""
        k = self.memory_refine
        g = np.asarray(grid, dtype=np.float64)
        if k == 1:
            return g.copy()
        nx, ny = g.shape
        fx = np.arange((nx - 1) * k + 1) / k
        fy = np.arange((ny - 1) * k + 1) / k
        if nearest:
            return g[np.ix_(np.floor(fx + 0.5).astype(int), np.floor(fy + 0.5).astype(int))]
        i0 = np.minimum(np.floor(fx).astype(int), nx - 2)
        j0 = np.minimum(np.floor(fy).astype(int), ny - 2)
        tx = (fx - i0)[:, None]
        ty = (fy - j0)[None, :]
        return ((1 - tx) * (1 - ty) * g[i0][:, j0] + tx * (1 - ty) * g[i0 + 1][:, j0]
                + (1 - tx) * ty * g[i0][:, j0 + 1] + tx * ty * g[i0 + 1][:, j0 + 1])

    # geometry ---------------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.elevation.shape

    @property
    def nbytes(self) -> int:
        """Memory of the shared base grids [bytes]."""
        extra = self.base_rut.nbytes if self.base_rut is not None else 0
        return int(self.elevation.nbytes + self.soil_index.nbytes + self.soil_scale.nbytes + extra)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """x_min, x_max, y_min, y_max [m]."""
        nx, ny = self.shape
        return (self.origin[0], self.origin[0] + (nx - 1) * self.cell_m,
                self.origin[1], self.origin[1] + (ny - 1) * self.cell_m)

    def contains(self, x: float, y: float) -> bool:
        x0, x1, y0, y1 = self.bounds
        return bool(x0 <= x <= x1 and y0 <= y <= y1)

    def grid_vector(self) -> np.ndarray:
        """x0, y0, cell, nx, ny of the elevation grid, then cell, nx, ny of the memory grid (``N_GRID``)."""
        nx, ny = self.shape
        mx, my = self.memory_shape
        return np.array([self.origin[0], self.origin[1], self.cell_m, nx, ny, self.memory_cell_m, mx, my],
                        dtype=np.float64)

    def _cell(self, x: float, y: float, memory: bool = False):
        x0, y0, cell, nx, ny = self.grid_vector()[:5]
        if memory:
            cell = self.memory_cell_m
            nx, ny = self.memory_shape
        fx, fy = (x - x0) / cell, (y - y0) / cell
        if not (0 <= fx <= nx - 1 and 0 <= fy <= ny - 1):
            raise ValueError(f"Terrain: point ({x}, {y}) is off the map, bounds {self.bounds}")
        i, j = min(int(fx), int(nx) - 2), min(int(fy), int(ny) - 2)
        return i, j, fx - i, fy - j

    def height(self, x: float, y: float) -> float:
        """Original surface height at (x, y), bilinear [m]."""
        i, j, tx, ty = self._cell(x, y)
        g = self.elevation
        return float((1 - tx) * (1 - ty) * float(g[i, j]) + tx * (1 - ty) * float(g[i + 1, j])
                     + (1 - tx) * ty * float(g[i, j + 1]) + tx * ty * float(g[i + 1, j + 1]))

    def rut_at(self, x: float, y: float, state: MultiPassState | None = None) -> float:
        """Plastic sinkage of ``state`` (default: the terrain's) at (x, y), bilinear on the memory grid [m]."""
        st = self.state if state is None else state
        i, j, tx, ty = self._cell(x, y, memory=True)
        v = st.value
        return float((1 - tx) * (1 - ty) * v(i, j) + tx * (1 - ty) * v(i + 1, j)
                     + (1 - tx) * ty * v(i, j + 1) + tx * ty * v(i + 1, j + 1))

    def surface(self, x: float, y: float) -> float:
        """Current surface: original height less the rut [m]."""
        return self.height(x, y) - self.rut_at(x, y)

    def soil_at(self, x: float, y: float) -> SoilParams:
        i, j, tx, ty = self._cell(x, y)
        return self.soils[self.soil_index[i + (tx >= 0.5), j + (ty >= 0.5)]]

    # state ------------------------------------------------------------------------------------------
    def new_state(self) -> MultiPassState:
        """A fresh copy of the base state (virgin soil plus the terrain's own ruts)."""
        return self.base_state.copy()

    def reset_state(self) -> None:
        """Back to the base state, in place (a simulator driving on this terrain sees the grid at once; a
        vehicle standing on it keeps its track nodes' rut records until the soil under them moves on, so use
        ``Simulator.reset_state``, which clears them too, to reset under a standing vehicle)."""
        self.state.assign(self.base_state)

    # constructors -----------------------------------------------------------------------------------
    @classmethod
    def flat(cls, soil: "SoilParams | str" = "rigid", length_m: float = 60.0, width_m: float = 12.0,
             cell_m: float = 0.05, origin: tuple[float, float] | None = None,
             memory_refine: int = MEMORY_REFINE) -> "Terrain":
        """Flat homogeneous ground; the vehicle starts near x = 5 m, y = 0 (origin (-5, -width/2));
        ``memory_refine``: the soil memory's nodes per cell."""
        for name, v in (("length_m", length_m), ("width_m", width_m), ("cell_m", cell_m)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"Terrain.flat: {name} = {v!r} must be a finite number > 0 [m]")
        nx = int(round(length_m / cell_m)) + 1
        ny = int(round(width_m / cell_m)) + 1
        if origin is None:
            origin = (-5.0, -width_m / 2)
        return cls(np.zeros((nx, ny)), cell_m, [soil], origin=origin, name=f"flat_{get_soil(soil).name}",
                   memory_refine=memory_refine)

    @classmethod
    def obstacle_course(cls, n_obstacles: int = 6, height_m: float = 0.10, length_m: float = 0.60,
                        spacing_m: float = 8.0, first_x_m: float = 8.0, width_m: float = 12.0,
                        cell_m: float = 0.05) -> "Terrain":
        """The model's validation course: a rigid street with obstacles across the whole width.

        Each obstacle is a cosine bump ``h = H/2 (1 - cos(2 pi s / length))`` (smooth, so the pitch
        response is the vehicle's, not the grid's)."""
        from terrains.features import obstacle_profile
        if isinstance(n_obstacles, bool) or not isinstance(n_obstacles, (int, np.integer)) or n_obstacles < 0:
            raise ValueError(f"obstacle_course.n_obstacles = {n_obstacles!r} must be an integer >= 0")
        for name, v, lo in (("height_m", height_m, 0.0), ("length_m", length_m, cell_m),
                            ("spacing_m", spacing_m, length_m), ("cell_m", cell_m, 1e-3)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= lo):
                raise ValueError(f"obstacle_course.{name} = {v!r} must be a finite number >= {lo}")
        total = first_x_m + n_obstacles * spacing_m + 15.0
        t = cls.flat("rigid", length_m=total + 5.0, width_m=width_m, cell_m=cell_m)
        x = t.origin[0] + np.arange(t.shape[0]) * cell_m
        h = obstacle_profile(x, [first_x_m + k * spacing_m for k in range(n_obstacles)], height_m, length_m)
        elev = np.repeat(h[:, None], t.shape[1], axis=1)
        course = np.array([[t.origin[0] + 8.0, 0.0], [t.bounds[1] - 1.0, 0.0]])
        return cls(elev, cell_m, ["rigid"], origin=t.origin, course=course, name="rigid_obstacles")
