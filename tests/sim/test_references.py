"""Simulator kernels against the slow references of ``tests/naive.py`` (written from the definitions).

Randomised inputs, tolerances at rounding level unless a comment says why.  Each test was seen to fail
with a one-line bug planted in its kernel (see the issue 11 closing note for the list).
"""
import math

import numpy as np
import pytest
from scipy.signal import sosfilt
from scipy.spatial.transform import Rotation

import naive
from tracked_env import comfort as C
from tracked_env.sim import soil as K
from tracked_env.sim import state as ST


# ---- bilinear terrain lookup ---------------------------------------------------------------------------
def _random_grid(rng):
    """A random grid vector (origin, cell, node counts) and a non-linear field on it.

    The field must not be bilinear (or linear) across cells: on a linear field a lookup one cell off with a
    fraction measured from the wrong node extrapolates to the same value, and such a bug passes.  Random
    node values plus an oscillation of about one cell wavelength make every cell different."""
    nx, ny = int(rng.integers(2, 40)), int(rng.integers(2, 40))
    cell = float(10 ** rng.uniform(-2, 0.5))
    x0, y0 = rng.uniform(-50, 50, 2)
    xs, ys = x0 + cell * np.arange(nx), y0 + cell * np.arange(ny)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    field = rng.normal(size=(nx, ny)) + np.sin(5.0 * X / cell) * np.cos(3.0 * Y / cell) + 0.1 * X * Y
    return np.array([x0, y0, cell, nx, ny, cell, nx, ny]), field


def _points(rng, gv, m):
    """Random points on the map, a share of them on node lines, nodes and the last row/column."""
    x0, y0, cell, nx, ny = gv[:5]
    fx = rng.uniform(0, nx - 1, m)
    fy = rng.uniform(0, ny - 1, m)
    k = m // 5
    fx[:k] = rng.integers(0, int(nx) - 1, k)           # on a node line x = const
    fy[k:2 * k] = rng.integers(0, int(ny) - 1, k)
    fx[2 * k:3 * k] = rng.uniform(nx - 2, nx - 1, k)   # last cell column (where the index is clamped)
    fy[2 * k:3 * k] = rng.uniform(ny - 2, ny - 1, k)
    fx[3 * k] = nx - 1 - 1e-9                          # the far corner (within rounding: see below)
    fy[3 * k] = ny - 1 - 1e-9
    return x0 + fx * cell, y0 + fy * cell


def test_bilinear_lookup_matches_the_textbook_formula_on_random_grids():
    rng = np.random.default_rng(11)
    for _ in range(60):
        gv, f = _random_grid(rng)
        scale = np.max(np.abs(f))
        for x, y in zip(*_points(rng, gv, 60)):
            i, j, tx, ty = K.grid_cell(gv, x, y)
            assert i >= 0, (gv, x, y)
            assert 0.0 <= tx <= 1.0 + 1e-12 and 0.0 <= ty <= 1.0 + 1e-12
            ref = naive.bilinear_at(f, gv[0], gv[1], gv[2], x, y)
            # rounding of (x - x0) / cell at |x0| / cell up to 5e3: relative 1e-12 of the field
            assert K.bilinear(f, i, j, tx, ty) == pytest.approx(ref, abs=1e-10 * scale)


def test_bilinear_at_the_nodes_is_the_node_value():
    """The grid vector's meaning: node (i, j) sits at (x0 + i cell, y0 + j cell)."""
    rng = np.random.default_rng(12)
    for _ in range(20):
        gv, f = _random_grid(rng)
        x0, y0, cell, nx, ny = gv[:5]
        for _ in range(20):
            i, j = int(rng.integers(nx)), int(rng.integers(ny))
            # x0 + i cell rounds; on the far edge it may land 1 ulp beyond the map (see the off-map test)
            x, y = x0 + min(i, nx - 1 - 1e-9) * cell, y0 + min(j, ny - 1 - 1e-9) * cell
            gi, gj, tx, ty = K.grid_cell(gv, x, y)
            assert gi >= 0
            assert K.bilinear(f, gi, gj, tx, ty) == pytest.approx(f[i, j], abs=1e-9 * np.max(np.abs(f)))


def test_bilinear_on_the_far_edges_where_the_cell_index_is_clamped():
    """On the last node row/column the fraction is nx - 1 exactly: the kernel clamps the cell to nx - 2 and
    takes tx = 1.  Grids with binary-exact origin and cell so that x0 + (nx - 1) cell is the edge exactly."""
    rng = np.random.default_rng(16)
    for _ in range(40):
        nx, ny = int(rng.integers(2, 30)), int(rng.integers(2, 30))
        cell = float(rng.choice([0.125, 0.25, 0.5, 2.0]))
        x0, y0 = cell * rng.integers(-40, 40, 2)
        gv = np.array([x0, y0, cell, nx, ny, cell, nx, ny])
        f = rng.normal(size=(nx, ny))
        x1, y1 = x0 + (nx - 1) * cell, y0 + (ny - 1) * cell
        pts = [(x1, y0 + rng.uniform(0, ny - 1) * cell) for _ in range(5)]
        pts += [(x0 + rng.uniform(0, nx - 1) * cell, y1) for _ in range(5)]
        pts += [(x1, y1), (x0, y1), (x1, y0)]
        for x, y in pts:
            i, j, tx, ty = K.grid_cell(gv, x, y)
            assert i >= 0
            ref = naive.bilinear_at(f, x0, y0, cell, x, y)
            assert K.bilinear(f, i, j, tx, ty) == pytest.approx(ref, abs=1e-12)
        assert K.bilinear(f, *K.grid_cell(gv, x1, y1)) == pytest.approx(f[-1, -1], abs=1e-14)


def test_bilinear_gradient_matches_the_differentiated_formula():
    rng = np.random.default_rng(13)
    for _ in range(40):
        gv, f = _random_grid(rng)
        scale = np.max(np.abs(f)) / gv[2]
        for x, y in zip(*_points(rng, gv, 30)):
            i, j, tx, ty = K.grid_cell(gv, x, y)
            if min(tx, 1 - tx, ty, 1 - ty) < 1e-6:
                continue        # on a cell edge the slope across it is one-sided: either side is valid
            gx, gy = K.bilinear_grad(f, i, j, tx, ty, gv[2])
            rx, ry = naive.bilinear_grad_at(f, gv[0], gv[1], gv[2], x, y)
            assert gx == pytest.approx(rx, abs=1e-9 * scale)
            assert gy == pytest.approx(ry, abs=1e-9 * scale)


def test_nearest_node_is_the_nearest_by_distance():
    rng = np.random.default_rng(14)
    for _ in range(30):
        gv, _ = _random_grid(rng)
        x0, y0, cell, nx, ny = gv[:5]
        for _ in range(30):
            x, y = x0 + rng.uniform(0, nx - 1) * cell, y0 + rng.uniform(0, ny - 1) * cell
            i, j, tx, ty = K.grid_cell(gv, x, y)
            assert K.nearest_node(i, j, tx, ty) == naive.nearest_node_at(x0, y0, cell, nx, ny, x, y)


def test_off_the_map_is_exactly_outside_the_node_rectangle():
    rng = np.random.default_rng(15)
    for _ in range(30):
        gv, _ = _random_grid(rng)
        x0, y0, cell, nx, ny = gv[:5]
        x1, y1 = x0 + (nx - 1) * cell, y0 + (ny - 1) * cell
        e = 1e-6 * cell
        xm, ym = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        for x, y in ((x0 - e, ym), (x1 + e, ym), (xm, y0 - e), (xm, y1 + e), (math.nan, ym), (xm, math.inf)):
            assert not naive.on_map(x0, y0, cell, nx, ny, x, y)
            assert K.grid_cell(gv, x, y)[0] == -1
        # the far edges one part in 1e9 of a cell inside: the kernel tests the fraction (x - x0) / cell <= nx - 1,
        # and x0 + (nx - 1) cell itself (Terrain.bounds' x_max) rounds to beyond the map about a third of the time
        x1, y1 = x1 - 1e-9 * cell, y1 - 1e-9 * cell
        for x, y in ((x0, ym), (x1, ym), (xm, y0), (xm, y1), (x0 + e, y1 - e), (x1, y1)):
            assert naive.on_map(x0, y0, cell, nx, ny, x, y)
            i, j, tx, ty = K.grid_cell(gv, x, y)
            assert 0 <= i <= nx - 2 and 0 <= j <= ny - 2


# ---- tiled multi-pass state ----------------------------------------------------------------------------
def _pool(shape, capacity):
    tm = np.full(ST.tile_grid_shape(*shape), -1, dtype=np.int32)
    return (tm, np.zeros((capacity, 32, 32), np.float32), np.zeros((capacity, 32, 32), np.float32),
            np.zeros(1, np.int64))


def _random_node(rng, shape):
    """A node, often on a tile border (i & 31 in {0, 31}) or the grid's last row/column."""
    nx, ny = shape
    i, j = int(rng.integers(nx)), int(rng.integers(ny))
    u = rng.random()
    if u < 0.3:
        i = min(nx - 1, 32 * int(rng.integers(0, (nx + 31) // 32)) + int(rng.choice([0, 31])))
    elif u < 0.5:
        j = min(ny - 1, 32 * int(rng.integers(0, (ny + 31) // 32)) + int(rng.choice([0, 31])))
    elif u < 0.6:
        i, j = nx - 1, ny - 1
    return i, j


def test_tile_grid_shape_covers_the_grid_with_32_node_tiles():
    for nx in (1, 2, 31, 32, 33, 63, 64, 65, 1000):
        for ny in (1, 32, 33, 97):
            assert ST.tile_grid_shape(nx, ny) == (math.ceil(nx / 32), math.ceil(ny / 32))


@pytest.mark.parametrize("capacity", [1, 3, 64])
def test_tile_pool_writes_and_reads_as_a_dict_with_max(capacity):
    rng = np.random.default_rng(capacity)
    shape = (int(rng.integers(40, 140)), int(rng.integers(40, 140)))
    tm, rut, pmax, count = _pool(shape, capacity)
    ref = naive.TilePool(capacity)
    for step in range(3000):
        i, j = _random_node(rng, shape)
        z, p = rng.uniform(-0.01, 0.1), rng.uniform(-1e3, 1e5)
        ok = ST.tile_write_max(tm, rut, pmax, count, i, j, z, p)
        assert ok == ref.write_max(i, j, z, p)
        assert count[0] == len(ref.tiles)
        # reads at random nodes and cells, including cells whose corners straddle a tile border
        a, b = _random_node(rng, shape)
        assert ST.tile_value(tm, rut, a, b) == ref.value(a, b, 0)
        assert ST.tile_value(tm, pmax, a, b) == ref.value(a, b, 1)
        ci, cj = min(a, shape[0] - 2), min(b, shape[1] - 2)
        tx, ty = rng.random(), rng.random()
        assert ST.tile_bilinear(tm, rut, ci, cj, tx, ty) == pytest.approx(ref.bilinear(ci, cj, tx, ty, 0),
                                                                           rel=1e-12, abs=1e-15)
        assert ST.tile_bilinear(tm, pmax, ci, cj, tx, ty) == pytest.approx(ref.bilinear(ci, cj, tx, ty, 1),
                                                                            rel=1e-12, abs=1e-9)
    if capacity < 4:
        assert not ok or len(ref.tiles) == capacity    # the small pools did fill
    np.testing.assert_array_equal(_dense(tm, rut, shape), ref.dense(shape, 0))


def _dense(tm, pool, shape):
    return np.array([[ST.tile_value(tm, pool, i, j) for j in range(shape[1])] for i in range(shape[0])])


def test_tile_bilinear_across_every_kind_of_tile_border():
    """Cells with a = 31 and/or b = 31 read their corners from up to four tiles, some not allocated."""
    rng = np.random.default_rng(5)
    shape = (100, 100)
    tm, rut, pmax, count = _pool(shape, 16)
    ref = naive.TilePool(16)
    for ti, tj in ((0, 0), (1, 1), (0, 2), (2, 0)):          # (1, 0), (0, 1), (2, 2), ... stay virgin
        for _ in range(400):
            i, j = 32 * ti + int(rng.integers(32)), 32 * tj + int(rng.integers(32))
            z = rng.uniform(0, 0.1)
            assert ST.tile_write_max(tm, rut, pmax, count, i, j, z, 1e4 * z) == ref.write_max(i, j, z, 1e4 * z)
    for i in (30, 31, 32, 63, 64, 95, 98):
        for j in (0, 31, 32, 62, 63, 64, 98):
            tx, ty = rng.random(), rng.random()
            assert ST.tile_bilinear(tm, rut, i, j, tx, ty) == pytest.approx(ref.bilinear(i, j, tx, ty), rel=1e-12,
                                                                            abs=1e-15)


def test_multipass_state_wrappers_agree_with_the_reference():
    from terrains.terrain import MultiPassState
    rng = np.random.default_rng(8)
    shape = (75, 130)
    mp = MultiPassState.zeros(shape, capacity=6)
    ref = naive.TilePool(6)
    for _ in range(800):
        i, j = _random_node(rng, shape)
        z, p = rng.uniform(0, 0.08), rng.uniform(0, 9e4)
        assert ST.tile_write_max(mp.tile_map, mp.rut, mp.p_max, mp.count, i, j, z, p) == ref.write_max(i, j, z, p)
    assert mp.tiles_used == len(ref.tiles)
    np.testing.assert_array_equal(mp.dense("rut"), ref.dense(shape, 0))
    np.testing.assert_array_equal(mp.dense("p_max"), ref.dense(shape, 1))
    for _ in range(200):
        i, j = int(rng.integers(shape[0])), int(rng.integers(shape[1]))
        assert mp.value(i, j) == ref.value(i, j, 0)
        assert mp.value(i, j, "p_max") == ref.value(i, j, 1)
    cp = mp.copy()
    np.testing.assert_array_equal(cp.dense("rut"), ref.dense(shape, 0))
    big = MultiPassState.zeros(shape, capacity=20)
    big.assign(mp)
    np.testing.assert_array_equal(big.dense("p_max"), ref.dense(shape, 1))
    assert big.tiles_used == len(ref.tiles)
    # the copy is independent of the original
    ST.tile_write_max(cp.tile_map, cp.rut, cp.p_max, cp.count, 0, 0, 1.0, 1.0)
    assert mp.value(0, 0) == ref.value(0, 0, 0)
    small = MultiPassState.zeros(shape, capacity=max(1, len(ref.tiles) - 1))
    with pytest.raises(ValueError, match="do not fit"):
        small.assign(mp)
    with pytest.raises(ValueError, match="does not match"):
        MultiPassState.zeros((shape[0], shape[1] + 1), 8).assign(mp)
    # write_dense merges with max semantics
    extra = np.where(rng.random(shape) < 0.01, rng.uniform(0, 0.1, shape), 0.0).astype(np.float32)
    big.write_dense(extra, 1e5 * extra)
    want = np.maximum(ref.dense(shape, 0), extra.astype(np.float64))
    np.testing.assert_array_equal(big.dense("rut"), want)
    big.reset()
    assert big.tiles_used == 0 and not np.any(big.dense())


# ---- the coupled hull + wheel accelerations (Schur complement) -------------------------------------------
def _hull_case(rng, seed, planar_paths):
    vp_like = dict(m_hull=rng.uniform(2000, 6000), inertia=rng.uniform(500, 9000, 3),
                   m_wheel=rng.uniform(30, 90, 10), R=Rotation.random(random_state=seed).as_matrix(),
                   omega=rng.normal(0, 1, 3), F_hull=rng.normal(0, 3e4, 3), T_hull=rng.normal(0, 5e3, 3))
    side = np.r_[np.full(5, 0.8), np.full(5, -0.8)]
    r = np.column_stack([rng.uniform(-1.2, 1.2, 10), side + rng.normal(0, 0.05, 10), rng.uniform(-0.7, -0.4, 10)])
    d = rng.normal(0, 0.3, (10, 3))
    dd = rng.normal(0, 0.3, (10, 3))
    if planar_paths:          # the vehicle's wheels move in the hull's x-z plane
        d[:, 1] = 0.0
        dd[:, 1] = 0.0
    return dict(vp_like, r=r, d=d, dd=dd, qd=rng.normal(0, 2, 10), Q=rng.normal(0, 2e3, 10),
                F_wheel=rng.normal(0, 5e3, (10, 3)))


def test_naive_hull_reference_satisfies_its_own_momentum_balances():
    """The reference's solution, put back into Newton-Euler for hull + wheels, balances (a check of the
    reference itself, independent of how it assembles the system)."""
    rng = np.random.default_rng(21)
    for seed in range(20):
        c = _hull_case(rng, seed, planar_paths=False)
        A, al, qdd = naive.hull_accelerations(**c)
        R, om, I = c["R"], c["omega"], np.diag(c["inertia"])
        a = [A + np.cross(al, c["r"][k]) + np.cross(om, np.cross(om, c["r"][k])) + 2 * np.cross(om, c["d"][k] * c["qd"][k])
             + c["dd"][k] * c["qd"][k] ** 2 + c["d"][k] * qdd[k] for k in range(10)]
        fb = [R.T @ c["F_wheel"][k] for k in range(10)]
        lin = c["m_hull"] * A + sum(c["m_wheel"][k] * a[k] for k in range(10)) - R.T @ c["F_hull"] - sum(fb)
        ang = (I @ al + np.cross(om, I @ om) + sum(np.cross(c["r"][k], c["m_wheel"][k] * a[k] - fb[k]) for k in range(10))
               - c["T_hull"])
        path = [c["d"][k] @ (c["m_wheel"][k] * a[k] - fb[k]) - c["Q"][k] for k in range(10)]
        assert np.max(np.abs(lin)) < 1e-8 * np.max(np.abs(c["F_hull"]))
        assert np.max(np.abs(ang)) < 1e-8 * np.max(np.abs(c["T_hull"]))
        assert np.max(np.abs(path)) < 1e-8 * np.max(np.abs(c["Q"]))


def test_schur_hull_solve_matches_the_16_unknown_newton_euler_system():
    """``tracked_env.sim.hull.solve_accelerations`` (the kernel's Schur complement onto the 6 hull unknowns)
    against the full 16 x 16 system.  Relative 1e-9: both are direct solves of well-conditioned systems
    (condition number ~1e3); the difference is rounding.  In the kernel's domain: the wheel paths lie in the
    hull's x-z plane and each station has one wheel mass on both sides (the reference is general)."""
    from tracked_env.sim.hull import solve_accelerations
    rng = np.random.default_rng(22)
    for seed in range(100):
        c = _hull_case(rng, seed, planar_paths=True)
        c["m_wheel"] = np.tile(c["m_wheel"][:5], 2)
        args = [np.ascontiguousarray(c[k], dtype=np.float64) if isinstance(c[k], np.ndarray) else float(c[k])
                for k in ("m_hull", "inertia", "m_wheel", "R", "omega", "F_hull", "T_hull", "r", "d", "dd", "qd",
                          "Q", "F_wheel")]
        got = solve_accelerations(*args)
        ref = naive.hull_accelerations(**c)
        for g, r_ in zip(got, ref):
            np.testing.assert_allclose(np.asarray(g), r_, rtol=1e-9, atol=1e-9 * np.max(np.abs(r_)))


# ---- seat point and ISO 2631-1 filters -------------------------------------------------------------------
def test_iso_stream_reference_is_the_difference_equation_and_scipy():
    """The reference's DF-II-T recursion, the plain difference equation and scipy's sosfilt agree."""
    rng = np.random.default_rng(31)
    x = rng.normal(size=800)
    for w in ("Wk", "Wd", "We"):
        s = C.sos(w, 1000.0)
        y = naive.iso_filter_stream(s, x)
        np.testing.assert_allclose(y, sosfilt(s, x), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(y, naive.difference_equation(s, x), rtol=1e-9, atol=1e-12)


def test_comfort_streaming_biquads_match_the_reference():
    rng = np.random.default_rng(32)
    x = rng.normal(size=3000)
    for w in ("Wk", "Wd", "We", "Wc", "Wj", "Wf"):
        coef = C.sos(w, 1000.0)
        st = np.zeros((coef.shape[0], 2))
        y = np.empty_like(x)
        C.sos_run(coef, st, x, y)
        np.testing.assert_allclose(y, naive.iso_filter_stream(coef, x), rtol=1e-10, atol=1e-13)


# ISO 8041 reference values |W(f)| at the reference frequency 100 rad/s (15.915 Hz), 4 significant figures
# (ISO 8041, as listed e.g. in ZETLAB's weighting-filter documentation): Wc 0.5145, Wd 0.1261,
# We 0.06287, Wj 1.019.  tests/env/test_comfort.py checks Wk and Wd against ISO 2631-1 Table 3 already;
# We (the rotational weighting on roll, pitch and yaw) had no check against the standard.
ISO8041_100RAD = {"Wc": 0.5145, "Wd": 0.1261, "We": 0.06287, "Wj": 1.019}


@pytest.mark.parametrize("name", sorted(ISO8041_100RAD))
def test_weightings_at_the_iso_8041_reference_frequency(name):
    f = 100.0 / (2 * math.pi)
    want = ISO8041_100RAD[name]
    assert abs(C.response(name, f)) == pytest.approx(want, rel=6e-4)           # 4 figures: +- half a unit
    # the simulator's 1 kHz sections (pre-warped bilinear): 0.1 % from the analog value at 16 Hz
    assert abs(C.digital_response(name, f, 1000.0)) == pytest.approx(want, rel=2e-3)


def _run_recording(n, seed=0, preset="rigid_rough", speed=4.0):
    """Drive a simulator substep by substep, recording the state before each substep and the outputs."""
    import terrains
    from tracked_env.sim.simulator import Simulator
    t = terrains.make(preset, np.random.default_rng(seed), length_m=60.0)
    sim = Simulator(t)
    sim.place(x=0.0, speed=speed)
    sim.command(speed=speed, yaw_rate=0.3, actuators=np.random.default_rng(seed).uniform(-3e3, 3e3, 8))
    before, outs = [], []
    for _ in range(n):
        before.append(sim.state[0].copy())
        sim.step(n_substeps=1)
        outs.append(sim.out[0].copy())
    assert not sim.status()["diverged"]
    return sim, np.array(before), np.array(outs)


def test_kernel_seat_acceleration_is_the_rigid_body_point_acceleration():
    """Seat output = A + alpha x s + omega x (omega x s) in the hull frame, with the hull acceleration and
    angular acceleration the kernel reports and the angular velocity at the start of the substep."""
    from tracked_env.sim import layout as L
    sim, before, outs = _run_recording(400)
    s = np.array(sim.vehicles[0].seat_position)
    worst = 0.0
    for st, out in zip(before, outs):
        qw, qx, qy, qz = st[L.STATE["quat"]]
        R = Rotation.from_quat([qx, qy, qz, qw]).as_matrix()
        A = R.T @ out[L.OT.hull_acc:L.OT.hull_acc + 3]
        ref = naive.seat_acceleration(A, out[L.OT.alpha:L.OT.alpha + 3], st[L.STATE["omega"]], s)
        got = out[L.OT.seat_acc:L.OT.seat_acc + 3]
        worst = max(worst, np.max(np.abs(got - ref)) / (np.max(np.abs(ref)) + 1e-3))
    # the kernel keeps A in the body frame; we rebuild it from the world output with scipy's rotation
    # (a rotation and back: rounding 1e-15 relative to |A| ~ 10 m/s^2)
    assert worst < 1e-9


def test_kernel_iso_filters_of_all_six_axes_are_the_reference_cascade():
    """out[iso_aw] of each substep = the ISO cascade (x, y: Wd; z: Wk; roll, pitch, yaw: We at 1 kHz) run
    over the seat accelerations (x, y, z) and the angular accelerations (roll, pitch, yaw)."""
    from tracked_env.sim import layout as L
    sim, _, outs = _run_recording(1500, seed=3)
    fs = 1.0 / sim.dt
    for a, ax in enumerate(C.AXES):
        raw = outs[:, L.OT.seat_acc + a] if a < 3 else outs[:, L.OT.alpha + a - 3]
        ref = naive.iso_filter_stream(C.sos(C.AXIS_WEIGHTING[ax], fs), raw)
        got = outs[:, L.OT.iso_aw + a]
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)))
        # the per-call accumulators (one substep per call here): mean square, fourth power, peak
        np.testing.assert_allclose(outs[:, L.OT.iso_ms + a], ref ** 2, rtol=1e-9, atol=1e-12 * np.max(ref ** 2))
        np.testing.assert_allclose(outs[:, L.OT.iso_q4 + a], ref ** 4 * sim.dt, rtol=1e-9,
                                   atol=1e-12 * np.max(ref ** 4 * sim.dt))
        np.testing.assert_allclose(outs[:, L.OT.iso_peak + a], np.abs(ref), rtol=1e-9,
                                   atol=1e-9 * np.max(np.abs(ref)))


# ---- pure pursuit --------------------------------------------------------------------------------------
def _random_path(rng, closed):
    n = int(rng.integers(3, 30))
    if closed:
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        rad = rng.uniform(8, 14, n)
        return np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    steps = rng.uniform(1.0, 5.0, (n, 1)) * np.column_stack([np.cos(np.cumsum(rng.normal(0, 0.4, n))),
                                                            np.sin(np.cumsum(rng.normal(0, 0.4, n)))])
    return np.cumsum(steps, axis=0)


def _seg_dist2(p, path, k, closed):
    n = len(path)
    return naive._closest_on_segment(p, path[k], path[(k + 1) % n])[1]


@pytest.mark.parametrize("closed", [False, True])
def test_pursuit_batch_matches_pure_pursuit_from_the_definition(closed):
    from tracked_env.sim import layout as L
    from tracked_env.sim.driver import pursuit_batch
    rng = np.random.default_rng(41 + closed)
    n_env, n_slots = 24, 4
    paths = [_random_path(rng, closed) for _ in range(n_slots)]
    off = np.cumsum([0] + [len(p) for p in paths[:-1]]).astype(np.int64)
    plen = np.array([len(p) for p in paths], dtype=np.int64)
    allp = np.ascontiguousarray(np.concatenate(paths))
    pclosed = np.full(n_slots, closed)
    lookahead = float(rng.uniform(3, 6))
    max_rate = 0.8
    for trial in range(10):
        state = np.zeros((n_env, L.N_STATE))
        out = np.zeros((n_env, L.N_OUT))
        slot = rng.integers(0, n_slots, n_env).astype(np.int64)
        index = np.zeros(n_env, dtype=np.int64)
        for e in range(n_env):
            p = paths[slot[e]]
            k = int(rng.integers(0, len(p) - 1))
            base = p[k] + rng.uniform(0, 1) * (p[k + 1] - p[k])
            state[e, L.ST.pos:L.ST.pos + 2] = base + rng.normal(0, 0.3 * lookahead / 2, 2)
            yaw = rng.uniform(-np.pi, np.pi)
            # a general orientation: the heading is the yaw of the ZYX angles
            quat = Rotation.from_euler("ZYX", [yaw, rng.normal(0, 0.1), rng.normal(0, 0.1)]).as_quat()
            state[e, L.ST.quat:L.ST.quat + 4] = [quat[3], quat[0], quat[1], quat[2]]
            out[e, L.OT.forward_speed] = rng.normal(0, 4)
            index[e] = max(0, k - int(rng.integers(0, 3)))
        start = index.copy()
        cmd = np.zeros((n_env, L.N_CMD))
        envs = np.arange(n_env, dtype=np.int64)[rng.random(n_env) < 0.8]
        pursuit_batch(state, out, slot, allp, off, plen, pclosed, index, lookahead, max_rate, envs, cmd)
        for e in range(n_env):
            if e not in envs:
                assert cmd[e, L.CM.yaw_rate] == 0.0 and index[e] == start[e]
                continue
            p = paths[slot[e]]
            qw, qx, qy, qz = state[e, L.ST.quat:L.ST.quat + 4]
            yaw = Rotation.from_quat([qx, qy, qz, qw]).as_euler("ZYX")[0]
            x, y = state[e, L.ST.pos], state[e, L.ST.pos + 1]
            w, k, d2 = naive.pure_pursuit(x, y, yaw, abs(out[e, L.OT.forward_speed]) + 0.5, p, start[e], lookahead, closed)
            assert cmd[e, L.CM.yaw_rate] == pytest.approx(np.clip(w, -max_rate, max_rate), rel=1e-9, abs=1e-12)
            # the nearest segment: the same distance (a tie at a shared vertex may pick either segment)
            assert _seg_dist2(np.array([x, y]), p, index[e], closed) == pytest.approx(d2, rel=1e-9, abs=1e-12)


def test_pursuit_aims_at_the_end_of_an_open_path_near_its_end():
    from tracked_env.sim.driver import pure_pursuit
    path = np.array([[0.0, 0.0], [10.0, 0.0], [12.0, 1.0]])
    for x, y, yaw in ((11.0, -0.5, 0.3), (11.5, 0.2, -1.0), (10.5, 1.5, 2.0)):
        w, k = pure_pursuit(x, y, yaw, 2.0, path, 0, 5.0, False)
        wr, kr, _ = naive.pure_pursuit(x, y, yaw, 2.0, path, 0, 5.0, False)
        assert w == pytest.approx(wr, rel=1e-12) and k == kr
