"""Multi-pass soil state stored in tiles: only the tiles a vehicle has deformed hold memory.

Per vehicle: ``tile_map`` (ntx, nty) int32, the slot of each 32 x 32-node tile in the pool or -1;
``rut`` and ``shear`` pools (capacity, 32, 32) float32 (plastic sinkage [m], residual shear displacement
[m]); ``count`` (1,) int64, slots in use.  Both only ever rise (max).  The rut is all Wong's unload/reload
law needs (``tracked_env.sim.soil``: the largest sinkage and pressure follow from it on the virgin curve),
so the second pool, which held the largest pressure p_max (never read), now holds the repetitive-shear
memory: 8 KiB per tile as before.  ``p_max`` remains as an alias of the second pool for code written
against the former name (its values are shear displacements now).  Reading an unallocated tile gives 0
(virgin soil); writing allocates the next free slot, and when the pool is full the write is dropped and the
caller flags the vehicle (``STATUS_STATE_FULL``) so the Python owner can grow the pool between steps.  As
Chrono's SCM keeps only the deformed nodes, a 200 m run costs a few hundred tiles instead of the whole map.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tracked_env.jit import njit_inline

TILE = 32
SHIFT = 5
MASK = 31
N_GRID = 8          # grid vector: x0, y0, cell, nx, ny of the elevation grid, then cell, nx, ny of the memory grid
MEMORY_REFINE = 4   # memory grid nodes per elevation cell, the terrains' default (``terrains.Terrain``)


def memory_grid_shape(nx: int, ny: int, refine: int = MEMORY_REFINE) -> tuple[int, int]:
    """The memory grid's nodes over an elevation grid of (nx, ny) nodes, ``refine`` per cell."""
    return ((nx - 1) * refine + 1, (ny - 1) * refine + 1)


def tile_grid_shape(nx: int, ny: int) -> tuple[int, int]:
    return ((nx + TILE - 1) // TILE, (ny + TILE - 1) // TILE)


@dataclass
class MultiPassState:
    """Tiled per-node soil memory of one vehicle.

    ``tile_map`` (ntx, nty) int32: pool slot of each tile or -1; ``rut`` / ``shear`` (capacity, 32, 32)
    float32: plastic sinkage below the original surface [m] (never decreases) and the residual shear
    displacement the passes so far left in the soil [m] (magnitude, never decreases); ``count`` (1,) int64:
    slots in use; ``shape``: the terrain grid (nx, ny)."""

    tile_map: np.ndarray
    rut: np.ndarray
    shear: np.ndarray
    count: np.ndarray
    shape: tuple = field(default=(0, 0))

    @property
    def p_max(self) -> np.ndarray:
        """The second pool under its former name (it held the largest pressure; now ``shear``)."""
        return self.shear

    @classmethod
    def zeros(cls, shape: tuple[int, int], capacity: int = 64) -> "MultiPassState":
        tm = np.full(tile_grid_shape(*shape), -1, dtype=np.int32)
        return cls(tm, np.zeros((capacity, TILE, TILE), np.float32), np.zeros((capacity, TILE, TILE), np.float32),
                   np.zeros(1, np.int64), tuple(shape))

    @property
    def capacity(self) -> int:
        return self.rut.shape[0]

    @property
    def tiles_used(self) -> int:
        return int(self.count[0])

    @property
    def nbytes(self) -> int:
        """Memory this vehicle's state holds (tile map + the pool slots in use) [bytes]."""
        return int(self.tile_map.nbytes + 2 * self.tiles_used * TILE * TILE * 4)

    def copy(self) -> "MultiPassState":
        n = max(self.tiles_used, 1)
        cap = max(self.capacity, n)
        out = MultiPassState.zeros(self.shape, cap)
        out.assign(self)
        return out

    def assign(self, other: "MultiPassState") -> None:
        """Make this state equal to ``other``, in place (its arrays may be views into a simulator)."""
        if other.shape != self.shape:
            raise ValueError(f"MultiPassState.assign: grid {other.shape} does not match {self.shape}")
        n = other.tiles_used
        if n > self.capacity:
            raise ValueError(f"MultiPassState.assign: {n} tiles do not fit a pool of {self.capacity}")
        self.tile_map[...] = other.tile_map
        self.rut[...] = 0.0
        self.shear[...] = 0.0
        self.rut[:n] = other.rut[:n]
        self.shear[:n] = other.shear[:n]
        self.count[0] = n

    def reset(self) -> None:
        """Virgin soil everywhere."""
        self.tile_map[...] = -1
        self.rut[...] = 0.0
        self.shear[...] = 0.0
        self.count[0] = 0

    def grown(self, capacity: int) -> "MultiPassState":
        out = MultiPassState.zeros(self.shape, capacity)
        out.assign(self)
        return out

    def _pool(self, which: str, owner: str) -> np.ndarray:
        pool = {"rut": self.rut, "shear": self.shear, "p_max": self.shear}.get(which)
        if pool is None:
            raise ValueError(f"MultiPassState.{owner}: which = {which!r}, valid: 'rut', 'shear' ('p_max': the "
                             "former name of 'shear')")
        return pool

    def dense(self, which: str = "rut") -> np.ndarray:
        """The full (nx, ny) grid of ``rut`` or ``shear`` (for plots and tests; costs a full grid)."""
        pool = self._pool(which, "dense")
        nx, ny = self.shape
        out = np.zeros((self.tile_map.shape[0] * TILE, self.tile_map.shape[1] * TILE), np.float32)
        for ti, tj in zip(*np.nonzero(self.tile_map >= 0)):
            out[ti * TILE:(ti + 1) * TILE, tj * TILE:(tj + 1) * TILE] = pool[self.tile_map[ti, tj]]
        return out[:nx, :ny]

    def value(self, i: int, j: int, which: str = "rut") -> float:
        slot = self.tile_map[i >> SHIFT, j >> SHIFT]
        if slot < 0:
            return 0.0
        pool = self._pool(which, "value")
        return float(pool[slot, i & MASK, j & MASK])

    def write_dense(self, rut: np.ndarray, p_max: np.ndarray | None = None,
                    shear: np.ndarray | None = None) -> None:
        """Merge dense grids (e.g. the ruts a terrain comes with) into the state: max with what is there.

        ``rut`` [m]; ``shear`` residual shear displacement [m] (default 0: a terrain's own ruts carry no
        shear memory).  ``p_max`` is accepted for callers of the former two-record state and not stored:
        the unload/reload line follows from the rut (Wong's law on the virgin curve)."""
        if shear is None:
            shear = np.zeros(self.shape, np.float32)
        for name, g in (("rut", rut), ("p_max", p_max), ("shear", shear)):
            if g is not None and np.shape(g) != self.shape:
                raise ValueError(f"MultiPassState.write_dense: grid {name} {np.shape(g)} must be {self.shape}")
        if np.any(~np.isfinite(rut)) or np.any(rut < 0):
            raise ValueError("MultiPassState.write_dense: rut depths must be finite and >= 0")
        if np.any(~np.isfinite(shear)) or np.any(shear < 0):
            raise ValueError("MultiPassState.write_dense: shear displacements must be finite and >= 0")
        ntx, nty = self.tile_map.shape
        occupied = _tiles_with_positive(np.maximum(rut, shear), ntx, nty)
        need = list(zip(*np.nonzero(occupied & (self.tile_map < 0))))     # row-major, as the tile loop was
        if self.tiles_used + len(need) > self.capacity:
            raise ValueError(f"MultiPassState.write_dense: needs {self.tiles_used + len(need)} tiles, pool has "
                             f"{self.capacity}; grow it first")
        for ti, tj in need:
            self.tile_map[ti, tj] = self.count[0]
            self.count[0] += 1
        for ti, tj in zip(*np.nonzero(self.tile_map >= 0)):
            s = self.tile_map[ti, tj]
            blk_r = rut[ti * TILE:(ti + 1) * TILE, tj * TILE:(tj + 1) * TILE]
            blk_s = shear[ti * TILE:(ti + 1) * TILE, tj * TILE:(tj + 1) * TILE]
            a, b = blk_r.shape
            self.rut[s, :a, :b] = np.maximum(self.rut[s, :a, :b], blk_r)
            self.shear[s, :a, :b] = np.maximum(self.shear[s, :a, :b], blk_s)

    def tiles_needed(self, rut: np.ndarray) -> int:
        ntx, nty = self.tile_map.shape
        return int(_tiles_with_positive(rut, ntx, nty).sum())


def _tiles_with_positive(grid: np.ndarray, ntx: int, nty: int) -> np.ndarray:
    """(ntx, nty) bool: which 32 x 32 tiles of ``grid`` hold a value > 0 (one pass, no loop over tiles)."""
    pad = np.zeros((ntx * TILE, nty * TILE), dtype=bool)
    pad[:grid.shape[0], :grid.shape[1]] = grid > 0
    return pad.reshape(ntx, TILE, nty, TILE).any(axis=(1, 3))


@njit_inline
def tile_value(tmap, pool, i, j):
    slot = tmap[i >> SHIFT, j >> SHIFT]
    if slot < 0:
        return 0.0
    return pool[slot, i & MASK, j & MASK]


@njit_inline
def tile_bilinear(tmap, pool, i, j, tx, ty):
    """Bilinear value of the tiled field at the fractions (tx, ty) of cell (i, j)."""
    a = i & MASK
    b = j & MASK
    if a < MASK and b < MASK:
        # all four corners in one tile (31 cells in 32): one map lookup
        slot = tmap[i >> SHIFT, j >> SHIFT]
        if slot < 0:
            return 0.0
        return ((1.0 - tx) * (1.0 - ty) * pool[slot, a, b] + tx * (1.0 - ty) * pool[slot, a + 1, b]
                + (1.0 - tx) * ty * pool[slot, a, b + 1] + tx * ty * pool[slot, a + 1, b + 1])
    return ((1.0 - tx) * (1.0 - ty) * tile_value(tmap, pool, i, j)
            + tx * (1.0 - ty) * tile_value(tmap, pool, i + 1, j)
            + (1.0 - tx) * ty * tile_value(tmap, pool, i, j + 1)
            + tx * ty * tile_value(tmap, pool, i + 1, j + 1))


@njit_inline
def tile_nearest(tmap, pool, gv, x, y):
    """Value of the tiled field at the memory grid's node nearest the world point (x, y) (grid vector ``gv``,
    its memory part ``gv[5:8]``); 0 off the map or in a tile not allocated."""
    cell = gv[5]
    ii = int(math.floor((x - gv[0]) / cell + 0.5))
    jj = int(math.floor((y - gv[1]) / cell + 0.5))
    if ii < 0 or jj < 0 or ii >= int(gv[6]) or jj >= int(gv[7]):
        return 0.0
    return tile_value(tmap, pool, ii, jj)


@njit_inline
def tile_write_max(tmap, rut, pmax, count, i, j, z, p):
    """rut[i, j] = max(rut, z), second pool [i, j] = max(it, p) (the residual shear), allocating the tile.
    False: pool full."""
    ti = i >> SHIFT
    tj = j >> SHIFT
    slot = tmap[ti, tj]
    if slot < 0:
        if count[0] >= rut.shape[0]:
            return False
        slot = count[0]
        count[0] += 1
        tmap[ti, tj] = slot
    a = i & MASK
    b = j & MASK
    if z > rut[slot, a, b]:
        rut[slot, a, b] = z
    if p > pmax[slot, a, b]:
        pmax[slot, a, b] = p
    return True
