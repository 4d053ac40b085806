"""Terrain lookups (Python side and the kernels' grid vector) against the slow references of tests/naive.py.

The references take the terrain's raw definition (origin, cell_m, the node arrays) and never its
``grid_vector()``: an origin or size that the grid vector got wrong by one cell would otherwise move the
kernel and ``Terrain.height`` together and pass.
"""
import numpy as np
import pytest

import naive
from terrains import Terrain
from terrains.terrain import MultiPassState
from tracked_env.sim.simulator import TerrainBank
from tracked_env.sim import soil as K
from tracked_env.sim import state as ST


def _terrain(rng, n_soils=3):
    nx, ny = int(rng.integers(3, 90)), int(rng.integers(3, 70))
    cell = float(rng.choice([0.05, 0.1, 0.137, 0.5]))
    origin = tuple(rng.uniform(-20, 20, 2))
    xs = origin[0] + cell * np.arange(nx)
    ys = origin[1] + cell * np.arange(ny)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    elev = 0.3 * np.sin(4.1 * X / cell) * np.cos(2.3 * Y / cell) + rng.normal(0, 0.1, (nx, ny)) + 0.05 * X
    soils = ["sandy_loam", "clayey_soil", "rigid", "snow"][:n_soils]
    idx = rng.integers(0, n_soils, (nx, ny))
    rut = np.where(rng.random((nx, ny)) < 0.3, rng.uniform(0, 0.05, (nx, ny)), 0.0)
    t = Terrain(elev, cell, soils, soil_index=idx, origin=origin, base_rut=rut)
    return t


def _inside(rng, t, m):
    nx, ny = t.shape
    fx = rng.uniform(0, nx - 1, m)
    fy = rng.uniform(0, ny - 1, m)
    fx[: m // 4] = rng.integers(0, nx - 1, m // 4)       # on node lines
    return t.origin[0] + fx * t.cell_m, t.origin[1] + fy * t.cell_m


def test_grid_vector_and_bounds_mean_origin_cell_and_node_counts():
    rng = np.random.default_rng(1)
    for _ in range(10):
        t = _terrain(rng)
        nx, ny = t.shape
        mx, my = t.memory_shape
        assert (mx, my) == ((nx - 1) * t.memory_refine + 1, (ny - 1) * t.memory_refine + 1)
        np.testing.assert_array_equal(t.grid_vector(), [t.origin[0], t.origin[1], t.cell_m, nx, ny,
                                                        t.cell_m / t.memory_refine, mx, my])
        assert t.bounds == pytest.approx((t.origin[0], t.origin[0] + (nx - 1) * t.cell_m,
                                          t.origin[1], t.origin[1] + (ny - 1) * t.cell_m), rel=1e-15, abs=1e-12)


def test_terrain_height_is_the_bilinear_interpolant_of_the_nodes():
    rng = np.random.default_rng(2)
    for _ in range(15):
        t = _terrain(rng)
        elev = t.elevation.astype(np.float64)          # the stored (float32) node values
        for x, y in zip(*_inside(rng, t, 80)):
            ref = naive.bilinear_at(elev, t.origin[0], t.origin[1], t.cell_m, x, y)
            assert t.height(x, y) == pytest.approx(ref, abs=1e-11)


def test_rut_and_surface_are_bilinear_in_the_multipass_state():
    rng = np.random.default_rng(3)
    for _ in range(10):
        t = _terrain(rng)
        dense = t.state.dense("rut").astype(np.float64)          # on the memory grid
        assert dense.shape == t.memory_shape
        for x, y in zip(*_inside(rng, t, 50)):
            ref = naive.bilinear_at(dense, t.origin[0], t.origin[1], t.memory_cell_m, x, y)
            assert t.rut_at(x, y) == pytest.approx(ref, abs=1e-12)
            h = naive.bilinear_at(t.elevation.astype(np.float64), t.origin[0], t.origin[1], t.cell_m, x, y)
            assert t.surface(x, y) == pytest.approx(h - ref, abs=1e-11)


def test_base_ruts_are_the_terrains_own_ruts_on_soil_only_with_no_shear_memory():
    """A terrain's own ruts: the rut record is the base rut on soil (its reload line follows from the depth),
    nothing on rigid ground; the second record (residual shear) is 0."""
    rng = np.random.default_rng(4)
    t0 = _terrain(rng)
    # on a memory grid finer than the elevation's (the default is the elevation grid itself)
    t = Terrain(t0.elevation, t0.cell_m, t0.soils, soil_index=t0.soil_index, origin=t0.origin,
                base_rut=t0.base_rut, memory_refine=4)
    rut = t.base_rut.astype(np.float64)
    second = t.state.dense("shear").astype(np.float64)
    assert np.all(second == 0.0)
    k = t.memory_refine
    seen = 0
    for i in range(t.shape[0]):
        for j in range(t.shape[1]):
            s = t.soils[t.soil_index[i, j]]
            if s.rigid or rut[i, j] == 0:
                assert t.state.value(k * i, k * j) == 0.0
            else:
                assert t.state.value(k * i, k * j) == pytest.approx(rut[i, j], rel=1e-7)
                seen += 1
    assert seen > 0
    # between the elevation nodes: the elevation grid's bilinear rut on soil (rigid ground keeps none), where
    # the memory node's nearest elevation node is soil
    soft = np.array([[not t.soils[t.soil_index[i, j]].rigid for j in range(t.shape[1])] for i in range(t.shape[0])])
    rs = np.where(soft, rut, 0.0)
    mx, my = t.memory_shape
    seen = 0
    for _ in range(400):
        a_, b_ = int(rng.integers(mx)), int(rng.integers(my))
        if 2 * (a_ % k) == k or 2 * (b_ % k) == k:
            continue                                    # half way between elevation nodes: the nearest is a tie
        x, y = t.origin[0] + a_ * t.memory_cell_m, t.origin[1] + b_ * t.memory_cell_m
        ni, nj = naive.nearest_node_at(t.origin[0], t.origin[1], t.cell_m, t.shape[0], t.shape[1], x, y)
        want = naive.bilinear_at(rs, t.origin[0], t.origin[1], t.cell_m, x, y) if soft[ni, nj] else 0.0
        assert t.state.value(a_, b_) == pytest.approx(want, rel=1e-6, abs=1e-9)
        seen += want > 0
    assert seen > 20


def test_soil_at_is_the_soil_of_the_nearest_node():
    rng = np.random.default_rng(5)
    for _ in range(10):
        t = _terrain(rng)
        nx, ny = t.shape
        for x, y in zip(*_inside(rng, t, 60)):
            i, j = naive.nearest_node_at(t.origin[0], t.origin[1], t.cell_m, nx, ny, x, y)
            assert t.soil_at(x, y) is t.soils[t.soil_index[i, j]]


def test_kernel_lookup_on_a_padded_bank_slot_is_the_terrains_interpolant():
    """Two terrains of different sizes in one padded bank: each slot's grid vector gives its own origin and
    true size; the kernel's cell, bilinear value, nearest soil node and rut agree with the references on
    that terrain alone, and a point beyond the true size (inside the padding) is off the map."""
    rng = np.random.default_rng(6)
    ta, tb = _terrain(rng), _terrain(rng)
    shape = (max(ta.shape[0], tb.shape[0]) + 5, max(ta.shape[1], tb.shape[1]) + 3)
    bank = TerrainBank(2, shape)
    bank.load(0, ta)
    bank.load(1, tb)
    for k, t in enumerate((ta, tb)):
        gv = bank.gv[k]
        elev = t.elevation.astype(np.float64)
        st = t.state
        dense = st.dense("rut").astype(np.float64)
        nx, ny = t.shape
        for x, y in zip(*_inside(rng, t, 80)):
            i, j, tx, ty = K.grid_cell(gv, x, y)
            assert i >= 0
            ref = naive.bilinear_at(elev, t.origin[0], t.origin[1], t.cell_m, x, y)
            assert K.bilinear(bank.elev[k], i, j, tx, ty) == pytest.approx(ref, abs=1e-11)
            ni, nj = K.nearest_node(i, j, tx, ty)
            ri, rj = naive.nearest_node_at(t.origin[0], t.origin[1], t.cell_m, nx, ny, x, y)
            assert bank.soil_index[k, ni, nj] == t.soil_index[ri, rj]
            rr = naive.bilinear_at(dense, t.origin[0], t.origin[1], t.memory_cell_m, x, y)
            mi, mj, mtx, mty = K.memory_cell(gv, x, y)
            assert ST.tile_bilinear(st.tile_map, st.rut, mi, mj, mtx, mty) == pytest.approx(rr, abs=1e-12)
        x_pad = t.origin[0] + (nx - 1 + 0.5) * t.cell_m
        assert K.grid_cell(gv, x_pad, t.origin[1])[0] == -1


def test_multipass_state_copy_is_deep_and_equal():
    rng = np.random.default_rng(7)
    t = _terrain(rng)
    c = t.state.copy()
    assert isinstance(c, MultiPassState)
    np.testing.assert_array_equal(c.dense("rut"), t.state.dense("rut"))
    np.testing.assert_array_equal(c.dense("p_max"), t.state.dense("p_max"))
    ST.tile_write_max(c.tile_map, c.rut, c.p_max, c.count, 0, 0, 9.0, 9.0)
    assert t.state.value(0, 0) != 9.0
    t.reset_state()
    np.testing.assert_array_equal(t.state.dense("rut"), t.base_state.dense("rut"))
