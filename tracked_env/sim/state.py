"""Multi-pass soil state stored in tiles: only the tiles a vehicle has deformed hold memory.

Per vehicle: ``tile_map`` (ntx, nty) int32, the slot of each 32 x 32-node tile in the pool or -1;
``rut`` and ``p_max`` pools (capacity, 32, 32) float32 (plastic sinkage [m], largest pressure [Pa]);
``count`` (1,) int64, slots in use.  Reading an unallocated tile gives 0 (virgin soil); writing allocates
the next free slot, and when the pool is full the write is dropped and the caller flags the vehicle
(``STATUS_STATE_FULL``) so the Python owner can grow the pool between steps.  As Chrono's SCM keeps only the
deformed nodes, a 200 m run costs a few hundred tiles instead of the whole map.
"""
import numpy as np

from tracked_env.jit import njit_inline

TILE = 32
SHIFT = 5
MASK = 31


def tile_grid_shape(nx: int, ny: int) -> tuple[int, int]:
    return ((nx + TILE - 1) // TILE, (ny + TILE - 1) // TILE)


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
def tile_write_max(tmap, rut, pmax, count, i, j, z, p):
    """rut[i, j] = max(rut, z), p_max[i, j] = max(p_max, p), allocating the tile.  False: pool full."""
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
