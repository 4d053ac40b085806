"""The terrain's old ruts held once per terrain slot, read-only, under every vehicle's own tiles (issue 14,
item 7: memory at N = 256).

A read is max(shared, own) per node; the claim is that this gives, bit for bit, what one pool holding both
gave before (every vehicle copied its terrain's old ruts into its own pool): the kernels' reads against
``tile_bilinear`` / ``tile_value`` of such a merged pool, and whole trajectories against vehicles that carry
the same old ruts in their own pools.  The rollout digests of ``tests/test_bitwise.py`` pin the rest.
"""
from __future__ import annotations

import numpy as np
import pytest

import naive
from terrains import Terrain, make
from tracked_env.params import VehicleParams
from tracked_env.sim import state as ST
from tracked_env.sim.simulator import Simulator, TerrainBank
from tracked_env.sim.state import MultiPassState


def _pool(shape, capacity=64):
    return MultiPassState.zeros(shape, capacity)


def _write(mp, ref, i, j, z, p):
    ST.tile_write_max(mp.tile_map, mp.rut, mp.shear, mp.count, i, j, z, p)
    ref.write_max(i, j, z, p)


def test_merged_reads_are_the_reads_of_one_pool_holding_both_bit_for_bit():
    rng = np.random.default_rng(140)
    shape = (150, 110)
    own, shared, merged = _pool(shape), _pool(shape), _pool(shape)
    ref = naive.TilePool(64)
    # the shared tiles: old ruts in a band of tiles; the vehicle's own writes partly over them, partly beyond
    for _ in range(4000):
        i, j = int(rng.integers(0, 100)), int(rng.integers(0, 70))
        z, p = rng.uniform(0.0, 0.05), rng.uniform(0.0, 0.02)
        ST.tile_write_max(shared.tile_map, shared.rut, shared.shear, shared.count, i, j, z, p)
        _write(merged, ref, i, j, z, p)
    for _ in range(4000):
        i, j = int(rng.integers(50, 150)), int(rng.integers(30, 110))
        z, p = rng.uniform(0.0, 0.05), rng.uniform(0.0, 0.02)
        ST.tile_write_max(own.tile_map, own.rut, own.shear, own.count, i, j, z, p)
        _write(merged, ref, i, j, z, p)
    seen = {"both": 0, "own": 0, "shared": 0, "none": 0, "border": 0, "own_larger": 0, "shared_larger": 0}
    gv = np.array([-3.0, 2.0, 0.1, shape[0], shape[1]])
    for _ in range(20000):
        i, j = int(rng.integers(0, shape[0] - 1)), int(rng.integers(0, shape[1] - 1))
        if rng.random() < 0.3:
            i = min(shape[0] - 2, 32 * int(rng.integers(0, 5)) + 31)          # corners in two tiles
        tx, ty = rng.random(), rng.random()
        got = ST.rut_bilinear(own.tile_map, own.rut, shared.tile_map, shared.rut, i, j, tx, ty)
        want = ST.tile_bilinear(merged.tile_map, merged.rut, i, j, tx, ty)
        assert got == want, (i, j, tx, ty, got, want)
        assert want == pytest.approx(ref.bilinear(i, j, tx, ty, 0), rel=1e-12, abs=1e-15)
        for pool_o, pool_s, pool_m in ((own.rut, shared.rut, merged.rut), (own.shear, shared.shear, merged.shear)):
            v = ST.merged_value(own.tile_map, pool_o, shared.tile_map, pool_s, i, j)
            assert v == ST.tile_value(merged.tile_map, pool_m, i, j)
        x, y = gv[0] + (i + tx) * gv[2], gv[1] + (j + ty) * gv[2]
        assert (ST.shear_nearest(own.tile_map, own.shear, shared.tile_map, shared.shear, gv, x, y)
                == ST.tile_nearest(merged.tile_map, merged.shear, gv, x, y))
        o, s = own.tile_map[i >> 5, j >> 5] >= 0, shared.tile_map[i >> 5, j >> 5] >= 0
        seen["both" if o and s else "own" if o else "shared" if s else "none"] += 1
        seen["border"] += (i & 31) == 31 or (j & 31) == 31
        if o and s:
            a = own.value(i, j)
            b = shared.value(i, j)
            seen["own_larger"] += a > b
            seen["shared_larger"] += b > a
    assert min(seen.values()) > 200, seen
    # the Python side reads the same: value, values, dense with ``base``
    view = MultiPassState(own.tile_map, own.rut, own.shear, own.count, shape, base=shared)
    np.testing.assert_array_equal(view.dense("rut"), merged.dense("rut"))
    np.testing.assert_array_equal(view.dense("shear"), merged.dense("shear"))
    ii, jj = rng.integers(0, shape[0], 500), rng.integers(0, shape[1], 500)
    np.testing.assert_array_equal(view.values(ii, jj, "rut"), [merged.value(a, b) for a, b in zip(ii, jj)])
    # merged_tiles: the shared tiles first in their order, then the own tiles beyond them: merged's layout when
    # the shared ones were written first
    tm, rut, shear, n = view.merged_tiles()
    assert n == merged.tiles_used
    np.testing.assert_array_equal(tm, merged.tile_map)
    np.testing.assert_array_equal(rut, merged.rut[:n])
    np.testing.assert_array_equal(shear, merged.shear[:n])


def _rutted_pair():
    """A flat sandy-loam terrain with an old rut along the left track's path, and the same terrain without it."""
    flat = Terrain.flat("sandy_loam", length_m=30, width_m=8)
    y = 0.5 * VehicleParams().track_gauge
    X, Y = np.meshgrid(flat.origin[0] + flat.cell_m * np.arange(flat.shape[0]),
                       flat.origin[1] + flat.cell_m * np.arange(flat.shape[1]), indexing="ij")
    rut = np.where((X > 6.0) & (X < 14.0) & (np.abs(Y - y) < 0.4), 0.03, 0.0)
    kw = dict(soils=flat.soils, soil_index=flat.soil_index, origin=flat.origin, soil_scale=flat.soil_scale)
    return (Terrain(flat.elevation, flat.cell_m, base_rut=rut, **kw), Terrain(flat.elevation, flat.cell_m, **kw))


def _drive(terrain, n, state=None, seconds=1.6):
    bank = TerrainBank(1, terrain.shape)
    bank.load(0, terrain)
    sim = Simulator(bank, n_envs=n, dt=2e-3)
    for e in range(n):
        sim.assign(e, 0, state)
        sim.place(e, x=5.0 + 0.3 * e, y=0.0, speed=3.0)
        sim.command(e, speed=3.0, yaw_rate=0.05 * (e - 1))
    for _ in range(int(seconds / 0.02)):
        sim.step(n_substeps=10)
    return sim


def test_vehicles_over_shared_old_ruts_run_bitwise_as_with_the_ruts_in_their_own_pools():
    rutted, plain = _rutted_pair()
    assert rutted.base_state.tiles_used > 0
    shared = _drive(rutted, 3)                                # the bank shares the old ruts
    copied = _drive(plain, 3, state=rutted.base_state)        # every vehicle's own pool holds them
    virgin = _drive(plain, 3)
    assert not np.array_equal(shared.state, virgin.state)     # the old rut mattered
    np.testing.assert_array_equal(shared.state, copied.state)
    np.testing.assert_array_equal(shared.out, copied.out)
    for a, b in zip(shared.merged_pools(), copied.merged_pools()):
        np.testing.assert_array_equal(a, b)
    # what the vehicles hold themselves: only their writes, not the old ruts
    assert np.all(copied.tcount >= rutted.base_state.tiles_used)
    assert np.all(shared.tcount < copied.tcount)
    for e in range(3):
        assert not any(shared.status(e).values())
        assert np.array_equal(shared.state_of(e).dense(), copied.state_of(e).dense())
        assert rutted.rut_at(8.0, 0.8, shared.state_of(e)) >= 0.03 - 1e-7


def test_a_batch_holds_the_old_ruts_once_per_terrain_slot():
    from tracked_env.batch import VehicleBatch
    from tracked_env.config import EnvConfig
    b = VehicleBatch(EnvConfig("test", terrain="sandy_loam"), 8, n_terrains=2)
    b.reset(range(8), [np.random.default_rng(s) for s in range(8)])
    sim, bank = b.sim, b.sim.bank
    base_tiles = sum(t.base_state.tiles_used for t in bank.terrains)
    assert base_tiles > 100                                   # sandy loam comes with old ruts
    assert bank.btrut.shape[0] == base_tiles
    # no vehicle copied them: each holds only the few tiles its settle wrote (about 50)
    assert int(sim.tcount.max()) < 0.25 * base_tiles and sim.trut.shape[1] <= 64
    for e in range(8):
        t = b.terrain_of(e)
        st = sim.state_of(e)
        assert st.base is t.base_state
        np.testing.assert_array_equal(np.maximum(st.dense(), t.base_state.dense()), st.dense())
        k = int(sim.slot[e])
        np.testing.assert_array_equal(bank.btmap[k, :st.tile_map.shape[0], :st.tile_map.shape[1]] >= 0,
                                      t.base_state.tile_map >= 0)


def test_assign_keeps_the_old_ruts_and_refuses_a_state_below_them():
    rutted, plain = _rutted_pair()
    sim = Simulator(rutted, n_envs=2)
    assert sim.state_of(0).tiles_used == 0                    # Simulator(terrain): nothing copied
    np.testing.assert_array_equal(rutted.state.dense(), rutted.base_state.dense())
    sim.place(0, x=5.0, speed=3.0)
    sim.command(0, speed=3.0)
    sim.step(n_substeps=500)
    kept = sim.state_of(0).copy()
    assert kept.base is rutted.base_state and kept.tiles_used > 0
    sim.assign(1, 0, kept)
    np.testing.assert_array_equal(sim.state_of(1).dense(), kept.dense())
    # the same values without a base (baked in): only the tiles beyond the old ruts land in the own pool
    baked = MultiPassState(*kept.merged_tiles()[:3], np.array([kept.merged_tiles()[3]]), kept.shape)
    sim.assign(1, 0, baked)
    np.testing.assert_array_equal(sim.state_of(1).dense(), kept.dense())
    assert sim.state_of(1).tiles_used <= kept.tiles_used
    with pytest.raises(ValueError, match="old ruts"):
        sim.assign(1, 0, MultiPassState.zeros(rutted.memory_shape))   # virgin soil where the terrain has ruts
    sim.reset_state(0)
    assert sim.state_of(0).tiles_used == 0
    np.testing.assert_array_equal(rutted.state.dense(), rutted.base_state.dense())


def test_replacing_the_soil_memory_clears_the_rut_records_the_nodes_carry():
    """A vehicle standing on its rut carries the rut's records (``rut_carry``); after ``reset_state`` or
    ``assign`` the memory they came from is gone, so are they (``NO_RECORD``: else the vehicle would keep
    sitting on a rut the soil no longer has, at rest for ever, the carry only moving with the ground; and a
    node whose soil was under the track reads its record, not the grid, so a memory assigned with deeper
    ruts would go unseen)."""
    from tracked_env.sim.layout import N_NODES, NO_RECORD, ST
    t = Terrain.flat("sandy_loam", length_m=30.0)
    sim = Simulator(t)
    sim.place(0, x=5.0)
    sim.step(n_substeps=400)                                  # settled: a rut under every loaded node
    sl = slice(ST.rut_carry, ST.rut_carry + 2 * N_NODES)
    assert sim.state[0, sl].max() > 1e-3
    sim.reset_state(0)
    assert np.all(sim.state[0, sl] == NO_RECORD) and t.state.dense().max() == 0.0
    sim.step(n_substeps=400)
    assert sim.state[0, sl].max() > 1e-3
    sim.assign(0, 0)
    assert np.all(sim.state[0, sl] == NO_RECORD)
    # the standing vehicle given a memory with a 40 mm rut everywhere (deeper than its own, 5-25 mm): at the
    # next substep every node bearing on the soil stands on that rut
    sim.step(n_substeps=400)
    loaded = sim.state[0, ST.ps_prev:ST.ps_prev + 2 * N_NODES] > 0.0
    assert loaded.sum() > 20 and sim.state[0, sl][loaded].max() < 0.035
    deep = MultiPassState.zeros(t.memory_shape, capacity=256)
    deep.write_dense(np.full(t.memory_shape, 0.04), np.zeros(t.memory_shape))
    sim.assign(0, 0, deep)
    sim.step(n_substeps=1)
    assert np.all(sim.state[0, sl][loaded] >= 0.04 - 1e-6), sim.state[0, sl][loaded]
