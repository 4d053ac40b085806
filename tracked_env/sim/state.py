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

The ruts a terrain comes with (``Terrain.base_state``, old passes baked into the terrain) are not copied into
every vehicle's pool: the ``TerrainBank`` holds them once per slot (``btmap`` (n_slots, ntx, nty) int32 into
the read-only pools ``btrut`` / ``btshear`` (n_tiles, 32, 32) float32), and a vehicle's own pool holds only what
it writes.  Every read returns max(shared, own) per node (``merged_value``, ``rut_bilinear``,
``shear_nearest``): the values a single pool holding both would give, bit for bit, since both only ever
rise.  On the Python side ``MultiPassState.base`` is that shared state (``None``: everything is in the own
pool, as for ``Terrain.base_state`` itself).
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
MEMORY_REFINE = 1   # memory grid nodes per elevation cell, the terrains' default (``terrains.Terrain``)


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
    slots in use; ``shape``: the terrain grid (nx, ny); ``base``: a read-only state under this one (the
    terrain's own old ruts, shared by every vehicle on it; ``None``: none): every read is max(base, own), the
    arrays above hold only what differs from it."""

    tile_map: np.ndarray
    rut: np.ndarray
    shear: np.ndarray
    count: np.ndarray
    shape: tuple = field(default=(0, 0))
    base: "MultiPassState | None" = None

    @property
    def p_max(self) -> np.ndarray:
        """The second pool under its former name (it held the largest pressure; now ``shear``)."""
        return self.shear

    @classmethod
    def zeros(cls, shape: tuple[int, int], capacity: int = 64,
              base: "MultiPassState | None" = None) -> "MultiPassState":
        tm = np.full(tile_grid_shape(*shape), -1, dtype=np.int32)
        return cls(tm, np.zeros((capacity, TILE, TILE), np.float32), np.zeros((capacity, TILE, TILE), np.float32),
                   np.zeros(1, np.int64), tuple(shape), base)

    @property
    def capacity(self) -> int:
        return self.rut.shape[0]

    @property
    def tiles_used(self) -> int:
        return int(self.count[0])

    @property
    def nbytes(self) -> int:
        """Memory this vehicle's state holds (tile map + the pool slots in use; not the shared ``base``)
        [bytes]."""
        return int(self.tile_map.nbytes + 2 * self.tiles_used * TILE * TILE * 4)

    def copy(self) -> "MultiPassState":
        """A deep copy of the own tiles; the read-only ``base`` is shared, not copied."""
        n = max(self.tiles_used, 1)
        cap = max(self.capacity, n)
        out = MultiPassState.zeros(self.shape, cap, self.base)
        out.assign(self)
        return out

    def merged_tiles(self):
        """(tile_map, rut, shear, count) of one pool holding base and own together: the base's tiles first in
        its slot order, then the own tiles it lacks in their order, values max(base, own) -- the layout of a
        state that copied its base in (as every vehicle's pool did before the old ruts were shared)."""
        if self.base is None:
            n = self.tiles_used
            return self.tile_map.copy(), self.rut[:n].copy(), self.shear[:n].copy(), n
        b = self.base
        nb = b.tiles_used
        own = [(int(self.tile_map[ti, tj]), ti, tj) for ti, tj in zip(*np.nonzero(self.tile_map >= 0))]
        extra = sorted((s, ti, tj) for s, ti, tj in own if b.tile_map[ti, tj] < 0)
        n = nb + len(extra)
        tm = b.tile_map.copy()
        rut = np.zeros((n, TILE, TILE), np.float32)
        shear = np.zeros((n, TILE, TILE), np.float32)
        rut[:nb] = b.rut[:nb]
        shear[:nb] = b.shear[:nb]
        for k, (s, ti, tj) in enumerate(extra):
            tm[ti, tj] = nb + k
        for s, ti, tj in own:
            d = tm[ti, tj]
            rut[d] = np.maximum(rut[d], self.rut[s])
            shear[d] = np.maximum(shear[d], self.shear[s])
        return tm, rut, shear, n

    def assign(self, other: "MultiPassState") -> None:
        """Make this state equal to ``other``, in place (its arrays may be views into a simulator).

        With the same ``base`` the own tiles are copied; otherwise this state's own pool receives the tiles
        where ``other`` (read as max(its base, its own)) differs from this state's base.  A state below this
        state's base anywhere cannot be represented (the base is part of the terrain): ValueError."""
        self.set_own(*self.own_part(other))

    def own_part(self, other: "MultiPassState"):
        """(tile_map, rut, shear, n): what this state's own pool holds to equal ``other`` (see ``assign``)."""
        if other.shape != self.shape:
            raise ValueError(f"MultiPassState.assign: grid {other.shape} does not match {self.shape}")
        if other.base is self.base:
            n = other.tiles_used
            return other.tile_map, other.rut[:n], other.shear[:n], n
        return self._difference_to_base(*other.merged_tiles())

    def set_own(self, tm, rut, shear, n) -> None:
        """Set the own pool to ``n`` tiles (``own_part``'s result), in place."""
        if n > self.capacity:
            raise ValueError(f"MultiPassState.assign: {n} tiles do not fit a pool of {self.capacity}")
        self.tile_map[...] = tm
        self.rut[...] = 0.0
        self.shear[...] = 0.0
        self.rut[:n] = rut
        self.shear[:n] = shear
        self.count[0] = n

    def _difference_to_base(self, tm, rut, shear, n):
        """The tiles of the full pool (tm, rut, shear, n) that differ from ``self.base`` (all of them without a
        base), renumbered in their order."""
        b = self.base
        keep = []
        for ti, tj in zip(*np.nonzero(tm >= 0)):
            s = int(tm[ti, tj])
            sb = -1 if b is None else int(b.tile_map[ti, tj])
            if sb >= 0:
                if np.any(rut[s] < b.rut[sb]) or np.any(shear[s] < b.shear[sb]):
                    raise ValueError("MultiPassState.assign: the state lies below the terrain's own ruts (its "
                                     f"base state) in tile {(int(ti), int(tj))}; a terrain's old ruts cannot be "
                                     "undone")
                if np.array_equal(rut[s], b.rut[sb]) and np.array_equal(shear[s], b.shear[sb]):
                    continue
            keep.append((s, ti, tj))
        if b is not None:
            for ti, tj in zip(*np.nonzero((b.tile_map >= 0) & (tm < 0))):
                sb = int(b.tile_map[ti, tj])
                if np.any(b.rut[sb] > 0) or np.any(b.shear[sb] > 0):
                    raise ValueError("MultiPassState.assign: the state lacks the terrain's own ruts (its base "
                                     f"state) in tile {(int(ti), int(tj))}; a terrain's old ruts cannot be undone")
        keep.sort()
        out_tm = np.full_like(tm, -1)
        out_r = np.zeros((len(keep), TILE, TILE), np.float32)
        out_s = np.zeros((len(keep), TILE, TILE), np.float32)
        for k, (s, ti, tj) in enumerate(keep):
            out_tm[ti, tj] = k
            out_r[k] = rut[s]
            out_s[k] = shear[s]
        return out_tm, out_r, out_s, len(keep)

    def reset(self) -> None:
        """Virgin soil everywhere."""
        self.tile_map[...] = -1
        self.rut[...] = 0.0
        self.shear[...] = 0.0
        self.count[0] = 0

    def grown(self, capacity: int) -> "MultiPassState":
        out = MultiPassState.zeros(self.shape, capacity, self.base)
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
        out = out[:nx, :ny]
        return out if self.base is None else np.maximum(out, self.base.dense(which))

    def value(self, i: int, j: int, which: str = "rut") -> float:
        pool = self._pool(which, "value")
        slot = self.tile_map[i >> SHIFT, j >> SHIFT]
        v = 0.0 if slot < 0 else float(pool[slot, i & MASK, j & MASK])
        return v if self.base is None else max(v, self.base.value(i, j, which))

    def values(self, i: np.ndarray, j: np.ndarray, which: str = "rut") -> np.ndarray:
        """``value`` at the node index arrays (i, j) (inside the grid), vectorised."""
        pool = self._pool(which, "values")
        slot = self.tile_map[i >> SHIFT, j >> SHIFT]
        v = np.where(slot >= 0, pool[np.maximum(slot, 0), i & MASK, j & MASK], 0.0)
        return v if self.base is None else np.maximum(v, self.base.values(i, j, which))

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
def merged_value(tmap, pool, bmap, bpool, i, j):
    """max(own, shared) at node (i, j): the vehicle's tiles ``tmap`` / ``pool`` over the terrain slot's
    read-only old-rut tiles ``bmap`` / ``bpool`` (``TerrainBank``); 0 where neither holds a tile."""
    a = tile_value(tmap, pool, i, j)
    c = tile_value(bmap, bpool, i, j)
    return a if a > c else c


@njit_inline
def rut_bilinear(tmap, trut, bmap, brut, i, j, tx, ty):
    """Bilinear rut [m] at the fractions (tx, ty) of cell (i, j): per corner the larger of the vehicle's own
    rut (``tmap``, ``trut``) and the terrain's old rut shared by every vehicle on it (``bmap``, ``brut``);
    the same value, bit for bit, as ``tile_bilinear`` of one pool holding both (the layout before the old
    ruts were shared)."""
    a = i & MASK
    b = j & MASK
    if a < MASK and b < MASK:
        # all four corners in one tile (31 cells in 32): one lookup in each map
        ti = i >> SHIFT
        tj = j >> SHIFT
        so = tmap[ti, tj]
        sb = bmap[ti, tj]
        if sb < 0:
            if so < 0:
                return 0.0
            return ((1.0 - tx) * (1.0 - ty) * trut[so, a, b] + tx * (1.0 - ty) * trut[so, a + 1, b]
                    + (1.0 - tx) * ty * trut[so, a, b + 1] + tx * ty * trut[so, a + 1, b + 1])
        if so < 0:
            return ((1.0 - tx) * (1.0 - ty) * brut[sb, a, b] + tx * (1.0 - ty) * brut[sb, a + 1, b]
                    + (1.0 - tx) * ty * brut[sb, a, b + 1] + tx * ty * brut[sb, a + 1, b + 1])
        return ((1.0 - tx) * (1.0 - ty) * max(trut[so, a, b], brut[sb, a, b])
                + tx * (1.0 - ty) * max(trut[so, a + 1, b], brut[sb, a + 1, b])
                + (1.0 - tx) * ty * max(trut[so, a, b + 1], brut[sb, a, b + 1])
                + tx * ty * max(trut[so, a + 1, b + 1], brut[sb, a + 1, b + 1]))
    return ((1.0 - tx) * (1.0 - ty) * merged_value(tmap, trut, bmap, brut, i, j)
            + tx * (1.0 - ty) * merged_value(tmap, trut, bmap, brut, i + 1, j)
            + (1.0 - tx) * ty * merged_value(tmap, trut, bmap, brut, i, j + 1)
            + tx * ty * merged_value(tmap, trut, bmap, brut, i + 1, j + 1))


@njit_inline
def shear_nearest(tmap, tshear, bmap, bshear, gv, x, y):
    """Residual shear displacement [m] at the memory grid's node nearest the world point (x, y) (grid vector
    ``gv``, its memory part ``gv[5:8]``): the larger of the vehicle's own (``tmap``, ``tshear``) and the
    terrain slot's shared one (``bmap``, ``bshear``); 0 off the map or where neither holds a tile."""
    cell = gv[5]
    ii = int(math.floor((x - gv[0]) / cell + 0.5))
    jj = int(math.floor((y - gv[1]) / cell + 0.5))
    if ii < 0 or jj < 0 or ii >= int(gv[6]) or jj >= int(gv[7]):
        return 0.0
    return merged_value(tmap, tshear, bmap, bshear, ii, jj)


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


def no_shared_tiles(tile_shape: tuple[int, int]):
    """(map, rut, shear): a terrain slot's shared old-rut tiles when it has none (the map all -1), for the
    kernels' ``bmap``, ``brut``, ``bshear`` arguments outside a ``TerrainBank`` (tests, benchmarks)."""
    return (np.full(tuple(tile_shape), -1, dtype=np.int32), np.zeros((1, TILE, TILE), np.float32),
            np.zeros((1, TILE, TILE), np.float32))
