"""Soil memory: Wong's unload/reload line k_u = k_0 + A_u z_u and the repetitive-shear memory.

Closed-form checks of a load-unload-reload cycle against Wong's equations (Theory of Ground Vehicles,
Sec. 2.5: unloading from (z_u, p_u) along p = p_u - k_u (z_u - z), k_u = k_0 + A_u z_u, reloading along the
same line, then the virgin curve), the stiffness the kernel derives from the stored rut against the exact
root, the pressure law's continuity / monotonicity / derivative (the span Newton needs them), the shear
memory's law (Holm's accumulation with a ramp), and ``contact.node_forces``' multi-pass writes and shear
against the slow reference ``naive.node_forces``.
"""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import naive
from terrains import SOILS
from tracked_env.params import VehicleParams, pack_soil
from tracked_env.sim import contact, hull
from tracked_env.sim import soil as K
from tracked_env.sim.layout import NO_RECORD, N_NODE_ROWS, N_NODES, N_OUT, N_STATE, N_WORK, NR, OT, ST, W
from tracked_env.sim.state import TILE, MultiPassState, no_shared_tiles

B = 0.3
MEMORY_SOILS = [k for k, s in SOILS.items() if not s.rigid and s.A_u > 0]


def _law(sp, b=B):
    return sp.n, sp.k_eq(b), sp.k_unload, sp.A_u


# =========================================================================================================
# 1. Wong's cycle, closed form
# =========================================================================================================
@pytest.mark.parametrize("name", MEMORY_SOILS)
def test_load_unload_reload_cycle_follows_wongs_lines(name):
    n, keq, k0, au = _law(SOILS[name])
    prev_ku = 0.0
    for z_u in (0.01, 0.03, 0.06, 0.10):
        p_u = keq * z_u ** n                                   # loaded on the virgin curve to z_u
        ku_w = k0 + au * z_u                                   # Wong: k_u = k_0 + A_u z_u
        z_r = K.plastic_sinkage(z_u, p_u, k0, k0, au)
        assert z_r == pytest.approx(z_u - p_u / ku_w, rel=1e-14)   # the line's zero: the plastic sinkage
        assert 0.0 < z_r < z_u
        ku = K.reload_stiffness(z_r, n, keq, k0, au)           # what the kernel derives from the stored rut
        assert ku == pytest.approx(ku_w, rel=1e-4)
        assert ku > prev_ku                                    # a deeper rut unloads along a stiffer line
        prev_ku = ku
        # unloading / reloading: the straight line through (z_u, p_u) with slope k_u, elastic (no yield)
        for z in np.linspace(z_r, z_u, 41)[1:-1]:
            p, dp, yl = K.soil_pressure(z, z_r, n, keq, ku, False)
            assert p == pytest.approx(p_u - ku_w * (z_u - z), rel=2e-4, abs=2e-4 * p_u)
            assert dp == ku and not yl
        # the line gives p_u back at z_u, and the soil yields on the virgin curve beyond it
        assert K.soil_pressure(z_u, z_r, n, keq, ku, False)[0] == pytest.approx(p_u, rel=2e-4)
        for z in (1.02 * z_u, 1.2 * z_u):
            p, dp, yl = K.soil_pressure(z, z_r, n, keq, ku, False)
            assert yl and p == pytest.approx(keq * z ** n, rel=1e-14)
            # ... and the new rut is that of Wong's line through the new, deeper z_u
            z_r2 = K.plastic_sinkage(z, p, ku, k0, au)
            assert z_r2 == pytest.approx(z - p / (k0 + au * z), rel=1e-14) and z_r2 > z_r
        # above the rut nothing (the surface is the plastic rut: no spring-back of the surface)
        assert K.soil_pressure(0.999 * z_r, z_r, n, keq, ku, False)[0] == 0.0


def test_wongs_table_values_and_what_is_assumed():
    """LETE sand's A_u is Wong's 503,000 kN/m^4; sandy loam takes Upland sandy loam's 1,343,000 kN/m^4; k_0
    is the 5e7 Pa/m floor; at a 5 cm rut sandy loam's line is k_0 + A_u z_u ~ 1.2e8 Pa/m."""
    assert SOILS["lete_sand"].A_u == 5.03e8 and SOILS["dry_sand"].A_u == 5.03e8
    assert SOILS["sandy_loam"].A_u == 1.343e9 and SOILS["clayey_soil"].A_u == 1.343e9
    assert SOILS["snow"].A_u == 0.0 and SOILS["rigid"].A_u == 0.0
    sl = SOILS["sandy_loam"]
    z_u = 0.05
    z_r = K.plastic_sinkage(z_u, sl.k_eq(B) * z_u ** sl.n, sl.k_unload, sl.k_unload, sl.A_u)
    assert K.reload_stiffness(z_r, sl.n, sl.k_eq(B), sl.k_unload, sl.A_u) == pytest.approx(1.1715e8, rel=1e-4)
    # A_u = 0 is the former constant line
    assert K.reload_stiffness(0.04, 0.7, 1.5e6, 5e7, 0.0) == 5e7


def test_reload_stiffness_against_the_exact_root_and_the_reference_rule():
    rng = np.random.default_rng(51)
    for name in MEMORY_SOILS:
        n, keq, k0, au = _law(SOILS[name])
        for rut in np.geomspace(0.005, 0.15, 30):
            z_u = naive.wong_peak_sinkage(rut, n, keq, k0, au)
            exact = k0 + au * z_u
            got = K.reload_stiffness(rut, n, keq, k0, au)
            assert got == pytest.approx(exact, rel=1e-4), (name, rut)
            assert got == pytest.approx(naive.reload_stiffness(rut, n, keq, k0, au), rel=1e-14)
    # any soil and rut: finite, >= k_0 (the law stays well posed for the span solver)
    for _ in range(2000):
        n, keq = rng.uniform(0.05, 3.0), 10 ** rng.uniform(2, 9)
        k0, au, rut = 10 ** rng.uniform(3, 9), 10 ** rng.uniform(5, 11), 10 ** rng.uniform(-9, 0)
        got = K.reload_stiffness(rut, n, keq, k0, au)
        assert math.isfinite(got) and got >= k0
        assert got == pytest.approx(naive.reload_stiffness(rut, n, keq, k0, au), rel=1e-12)
    assert K.reload_stiffness(0.0, 0.7, 1.5e6, 5e7, 1e9) == 5e7


# =========================================================================================================
# 2. the pressure law the span Newton solves with
# =========================================================================================================
def _states(rng, count):
    """(rut, n, keq, ku): stored states from loading cycles on the named soils, and arbitrary ones (an
    interpolated rut next to a deeper one, another track width, a scattered k_eq)."""
    out = []
    for name in MEMORY_SOILS:
        n, keq, k0, au = _law(SOILS[name])
        for z_u in (0.004, 0.02, 0.05, 0.12):
            rut = max(0.0, K.plastic_sinkage(z_u, keq * z_u ** n, k0, k0, au))
            out.append((rut, n, keq, K.reload_stiffness(rut, n, keq, k0, au)))
    for _ in range(count):
        n, keq = rng.uniform(0.3, 1.8), 10 ** rng.uniform(5, 7)
        k0, au, rut = 10 ** rng.uniform(6.5, 8), 10 ** rng.uniform(7, 9.5), rng.uniform(0.0, 0.1)
        out.append((rut, n, keq, K.reload_stiffness(rut, n, keq, k0, au)))
    return out


def test_pressure_is_continuous_nondecreasing_and_its_derivative_matches_finite_differences():
    rng = np.random.default_rng(52)
    for rut, n, keq, ku in _states(rng, 60):
        top = 2.0 * rut + 0.1
        d = np.linspace(-0.01, top, 6001)
        h = d[1] - d[0]
        p = np.array([K.soil_pressure(x, rut, n, keq, ku, False)[0] for x in d])
        dp = np.array([K.soil_pressure(x, rut, n, keq, ku, False)[1] for x in d])
        assert np.all(np.diff(p) >= 0.0)                                       # nondecreasing
        # continuous: Lipschitz with the steeper branch's slope (the line's k_u or the virgin curve's)
        assert np.all(np.diff(p) <= 1.01 * h * np.maximum(ku, np.maximum(dp[1:], dp[:-1])) + 1e-9 * p.max())
        # derivative against central differences away from the kinks (the rut, the line meeting the curve)
        eps = 1e-7
        for x in rng.uniform(rut + 1e-4, top, 40):
            pv, dv, yl = K.soil_pressure(x, rut, n, keq, ku, False)
            lo = K.soil_pressure(x - eps, rut, n, keq, ku, False)
            hi = K.soil_pressure(x + eps, rut, n, keq, ku, False)
            if lo[2] != hi[2] or lo[2] != yl:
                continue                                                        # on the kink
            assert dv == pytest.approx((hi[0] - lo[0]) / (2 * eps), rel=1e-5)
        # with the damping (contact_pressure, the span solver's pressure): nondecreasing too
        pd = [K.contact_pressure(x, rut, n, keq, ku, False, 2e5, 3e4, 1e3)[0] for x in d]
        assert np.all(np.diff(pd) >= -1e-9 * max(pd))


# =========================================================================================================
# 3. repetitive shear
# =========================================================================================================
def test_repeated_shear_accumulates_the_residual_over_a_ramp():
    r = 10.0
    assert K.repeated_shear(0.0, 0.3, r) == 0.0                 # no stress from the residual alone
    assert K.repeated_shear(0.01, 0.3, r) == pytest.approx(0.11)  # regaining it: (1 + r) j_new
    assert K.repeated_shear(0.05, 0.3, r) == pytest.approx(0.35)  # regained: Holm's j_res + j_new
    assert K.repeated_shear(0.05, 0.3, 0.0) == 0.05 and K.repeated_shear(0.05, 0.0, r) == 0.05
    j = np.linspace(0.0, 0.2, 2001)
    je = np.array([K.repeated_shear(x, 0.12, r) for x in j])
    assert np.all(np.diff(je) > 0.0) and np.max(np.abs(np.diff(je))) <= (1 + r) * (j[1] - j[0]) * (1 + 1e-12)


# =========================================================================================================
# 4. node_forces / node_soil: the multi-pass writes, the shear with memory, the stiffness, against references
# =========================================================================================================
def _geometry(rng, nodes, wk, ground_z):
    """A track line in the node block (hull x, z and half lengths; not the track module's, so that these tests
    do not follow its changes): the front run from the sprocket bottom down to the first wheel, the bottom
    run through the five wheel vertices with small sags, two nodes on the rear wheel's wrap; flat span
    normals in ``wk``."""
    x = np.concatenate([np.linspace(2.2, 1.6, 6)[:-1], np.linspace(1.6, -1.6, 21), [-1.75, -1.85]])
    z = np.concatenate([np.linspace(ground_z + 0.25, ground_z, 6)[:-1], ground_z + rng.uniform(0.0, 0.01, 21),
                        [ground_z + 0.03, ground_z + 0.1]])
    z[5:26:5] = ground_z
    seg = np.hypot(np.diff(x), np.diff(z))
    nodes[NR.x], nodes[NR.z] = x, z
    nodes[NR.hf] = np.concatenate([[0.0], 0.5 * seg])
    nodes[NR.hr] = np.concatenate([0.5 * seg, [0.0]])
    wk[W.mx:W.mx + 4] = 0.0
    wk[W.mz:W.mz + 4] = 1.0

def _block(rng):
    """One side's node block on soil with the soil-memory rows, a grid and a pool with old ruts and
    residual shear under the track; the hull moves forward or back over the ground."""
    vp = VehicleParams()
    s = int(rng.integers(0, 2))
    b = vp.track_width
    cell = 0.05
    st = np.zeros(N_STATE)
    wk = np.zeros(N_WORK)
    nodes = np.zeros((N_NODE_ROWS, N_NODES))
    _geometry(rng, nodes, wk, -0.7)
    Sx, Sz = nodes[NR.x, 0], nodes[NR.z, 0]
    vb = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 4.0))
    wk[W.v_belt + s] = vb
    sp = SOILS["sandy_loam"]
    n_exp, keq = sp.n, sp.k_eq(b)
    for n in range(N_NODES):
        col = nodes[:, n]
        col[NR.w_front] = col[NR.w_rear] = 1.0
        col[NR.coh], col[NR.tan_phi], col[NR.k_shear] = sp.c, math.tan(sp.phi), sp.K
        d = rng.uniform(0.005, 0.06)
        rut = max(0.0, d - rng.uniform(0.0, 0.01)) if rng.random() < 0.5 else 0.0
        ku = K.reload_stiffness(rut, n_exp, keq, sp.k_unload, sp.A_u)
        col[[NR.soil, NR.rigid, NR.n_exp, NR.k_eq, NR.rut]] = [0.0, 0.0, n_exp, keq, rut]
        col[[NR.k_u, NR.k_u0, NR.a_u, NR.j_rep]] = [ku, sp.k_unload, sp.A_u, sp.shear_reload]
        p, _, yl = K.soil_pressure(d, rut, n_exp, keq, ku, False)
        if rng.random() < 0.15:
            p, yl = 0.0, False                                 # a gap
        col[NR.delta], col[NR.p], col[NR.ps], col[NR.yld] = d, p, p, 1.0 if yl else 0.0
    rot = Rotation.from_euler("ZYX", [rng.uniform(-math.pi, math.pi), rng.uniform(-0.1, 0.1),
                                      rng.uniform(-0.1, 0.1)])
    R = np.ascontiguousarray(rot.as_matrix())
    hx, hy, eyhx, eyhy = hull.heading(R)
    ys = (0.5 if s == 0 else -0.5) * vp.track_gauge
    pos = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), 0.8])
    nx = ny = 160
    x0, y0 = pos[0] - 4.0, pos[1] - 4.0
    gv = np.array([x0, y0, cell, nx, ny, cell, nx, ny], float)   # the memory on the elevation grid
    X, Y = np.meshgrid(x0 + cell * np.arange(nx), y0 + cell * np.arange(ny), indexing="ij")
    old = np.where(rng.random((nx, ny)) < 0.5, rng.uniform(0.0, 0.03, (nx, ny)), 0.0)
    shear = np.where(rng.random((nx, ny)) < 0.7, rng.uniform(0.0, 0.2, (nx, ny)), 0.0)
    mp = MultiPassState.zeros((nx, ny), capacity=64)
    mp.write_dense(old, shear=shear)
    st[ST.j:ST.j + 4 * N_NODES] = rng.normal(size=4 * N_NODES) * 0.03
    vel = R @ np.array([np.sign(vb) * rng.uniform(0.3, 3.0), rng.normal() * 0.1, rng.normal() * 0.05])
    om = rng.normal(size=3) * np.array([0.05, 0.05, 0.2])
    return dict(R=R, st=st, s=s, ys=ys, b=b, dt=1e-3, hx=hx, hy=hy, eyhx=eyhx, eyhy=eyhy, Sx=Sx, Sz=Sz,
                nodes=nodes, wk=wk, gv=gv, mp=mp, pos=pos, vel=vel, om=om)


def test_node_forces_writes_wongs_rut_and_the_exit_shear_and_reads_the_residual_as_the_reference():
    seen = dict(exit_write=0, yld=0, memory=0)
    for trial in range(40):
        a = _block(np.random.default_rng(600 + trial))
        mp = a["mp"]
        s = a["s"]
        tmap, trut, tpmax, tcount = mp.tile_map.copy(), mp.rut.copy(), mp.shear.copy(), mp.count.copy()
        st, nodes, wk, out = a["st"].copy(), a["nodes"].copy(), a["wk"].copy(), np.zeros(N_OUT)
        status = contact.node_forces(a["R"], a["pos"], a["vel"], a["om"], st, s, a["ys"], a["b"], a["dt"],
                                     a["hx"], a["hy"], a["eyhx"], a["eyhy"], a["Sx"], a["Sz"], nodes, wk, a["gv"],
                                     tmap, trut, tpmax, tcount, *no_shared_tiles(tmap.shape)[::2], out, 1.0)
        assert status == 0
        pool = naive.TilePool(64)
        slots = {int(mp.tile_map[ti, tj]): (int(ti), int(tj)) for ti, tj in zip(*np.nonzero(mp.tile_map >= 0))}
        pool.tiles = [slots[k] for k in range(mp.tiles_used)]
        dr, ds = mp.dense("rut"), mp.dense("shear")
        for i, j in zip(*np.nonzero((dr > 0) | (ds > 0))):
            pool.nodes[(int(i), int(j))] = [float(dr[i, j]), float(ds[i, j])]
        gv = a["gv"]
        names = {f: getattr(NR, f) for f in ("hf", "hr", "delta", "p", "ps", "yld", "soil", "k_u", "k_u0", "a_u",
                                             "rut", "rut_cr", "j_rep", "rigid", "coh", "tan_phi", "k_shear", "w_front", "w_rear",
                                             "gnx", "gny", "gnz", "x", "z")}
        nd = [{f: float(a["nodes"][r, n]) for f, r in names.items()} for n in range(N_NODES)]
        j_old = a["st"][ST.j + 2 * N_NODES * s:ST.j + 2 * N_NODES * (s + 1)].reshape(N_NODES, 2)
        ref = naive.node_forces(a["R"], a["pos"], a["vel"], a["om"], a["ys"], a["b"], a["dt"], (a["hx"], a["hy"]),
                                (a["eyhx"], a["eyhy"]), (a["Sx"], a["Sz"]), a["wk"][W.v_belt + s], nd, j_old,
                                (gv[0], gv[1], gv[2], int(gv[3]), int(gv[4])), pool)
        got = MultiPassState(tmap, trut, tpmax, tcount, mp.shape)
        shape = mp.shape
        np.testing.assert_array_equal(got.dense("rut"), pool.dense(shape, 0).astype(np.float32))
        np.testing.assert_array_equal(got.dense("shear"), pool.dense(shape, 1).astype(np.float32))
        assert out[OT.thrust + s] == pytest.approx(ref["thrust"], rel=1e-9, abs=1e-9 * ref["scale_F"])
        seen["exit_write"] += bool(np.any(got.dense("shear") > ds))
        seen["yld"] += bool(np.any(got.dense("rut") > dr))
        # the same block without the shear memory gives another thrust: the residual is read
        nodes2 = a["nodes"].copy()
        nodes2[NR.j_rep] = 0.0
        out2 = np.zeros(N_OUT)
        contact.node_forces(a["R"], a["pos"], a["vel"], a["om"], a["st"].copy(), s, a["ys"], a["b"], a["dt"],
                            a["hx"], a["hy"], a["eyhx"], a["eyhy"], a["Sx"], a["Sz"], nodes2, a["wk"].copy(), a["gv"],
                            mp.tile_map.copy(), mp.rut.copy(), mp.shear.copy(), mp.count.copy(),
                            *no_shared_tiles(mp.tile_map.shape)[::2], out2, 1.0)
        seen["memory"] += abs(out2[OT.thrust + s] - out[OT.thrust + s]) > 1e-6 * ref["scale_F"]
    assert seen["exit_write"] >= 20 and seen["yld"] >= 20 and seen["memory"] >= 20, seen


def test_node_soil_takes_wongs_stiffness_of_the_rut_under_each_node_as_the_reference():
    """``contact.node_soil`` on sandy loam and LETE sand with ruts: k_u of the bilinear rut by Wong's law (a
    node above its rut: the line's stiffness at the rut's depth), k_0, A_u and the shear ratio per node, and
    the pressure on that line, against ``naive.node_soil``."""
    rng = np.random.default_rng(71)
    vp = VehicleParams()
    b = vp.track_width
    soils = [SOILS["sandy_loam"], SOILS["lete_sand"], SOILS["rigid"]]
    table = np.stack([pack_soil(sp) for sp in soils])
    nx, ny, cell, x0, y0 = 161, 81, 0.05, -4.0, -2.0
    elev = np.zeros((nx, ny), np.float32)
    sidx = (np.arange(nx)[:, None] // 20 % 2 + np.zeros((1, ny), int)).astype(np.int8)   # bands of both soils
    sidx[:8] = 2                                                                             # and pavement
    sscale = np.ones((nx, ny), np.float32)
    mp = MultiPassState.zeros((nx, ny), capacity=64)
    mp.write_dense(np.where(rng.random((nx, ny)) < 0.8, rng.uniform(0.0, 0.04, (nx, ny)), 0.0))
    rut = mp.dense("rut").astype(np.float64)
    gv = np.array([x0, y0, cell, nx, ny, cell, nx, ny], float)   # the memory on the elevation grid
    seen = dict(in_rut=0, above=0)
    for trial in range(12):
        side = trial % 2
        st = np.zeros(N_STATE)
        wk = np.zeros(N_WORK)
        nodes = np.zeros((N_NODE_ROWS, N_NODES))
        _geometry(rng, nodes, wk, -0.6)
        xz = np.stack([nodes[NR.x], nodes[NR.z]], axis=1).copy()
        normals = np.stack([wk[W.mx:W.mx + 4], wk[W.mz:W.mz + 4]], axis=1).copy()
        R = np.ascontiguousarray(Rotation.from_euler("ZYX", [rng.uniform(-0.3, 0.3), 0.0, 0.0]).as_matrix())
        pos = np.array([rng.uniform(-0.5, 0.5), 0.0, 0.6 - rng.uniform(0.0, 0.04)])
        ys = (0.5 if side == 0 else -0.5) * vp.track_gauge
        dprev = rng.uniform(0.0, 1e5, (2, N_NODES))
        st[ST.ps_prev:ST.ps_prev + 2 * N_NODES] = dprev.ravel()
        st[ST.rut_carry:ST.rut_carry + 2 * N_NODES] = NO_RECORD        # just placed: the ruts are the grid's
        wk[W.v_belt + side] = 1.0
        assert contact.node_soil(R, pos, st, side, ys, b, 1e-3, nodes, wk, elev, sidx, sscale, table, gv,
                                 mp.tile_map, mp.rut, *no_shared_tiles(mp.tile_map.shape)[:2]) == 0
        ref = naive.node_soil(R, pos, ys, xz, normals, elev.astype(np.float64), sidx, sscale, soils, rut, x0, y0,
                              cell, b, dprev[side], 1e-3, 1.0, carry=np.full(N_NODES, NO_RECORD))
        for n, r in enumerate(ref):
            col = nodes[:, n]
            for key in ("k_u", "k_u0", "a_u", "j_rep"):
                assert col[getattr(NR, key)] == pytest.approx(r[key], rel=1e-12, abs=1e-300), (key, n)
            assert col[NR.ps] == pytest.approx(r["ps"], rel=1e-9, abs=1e-6)
            if not r["rigid"] and r["rut"] > 0:
                seen["in_rut" if r["delta"] > r["rut"] else "above"] += 1
    assert seen["in_rut"] > 20 and seen["above"] > 20, seen


# =========================================================================================================
# 5. the stored state
# =========================================================================================================
def test_state_is_two_float32_pools_the_rut_and_the_residual_shear():
    mp = MultiPassState.zeros((100, 70), capacity=8)
    assert mp.rut.dtype == mp.shear.dtype == np.float32 and mp.p_max is mp.shear
    rut = np.zeros((100, 70))
    rut[40:45, 10:20] = 0.03
    sh = np.zeros((100, 70))
    sh[80:90, 40:50] = 0.2
    mp.write_dense(rut, 1e5 * rut, shear=sh)          # the pressure record is not stored
    assert mp.tiles_used == 2
    assert mp.nbytes == mp.tile_map.nbytes + 2 * 2 * TILE * TILE * 4     # 8 KiB per tile, as before
    np.testing.assert_array_equal(mp.dense("rut"), rut.astype(np.float32))
    np.testing.assert_array_equal(mp.dense("shear"), sh.astype(np.float32))
    assert mp.value(42, 12, "shear") == 0.0 and mp.value(85, 42, "shear") == pytest.approx(0.2)
    with pytest.raises(ValueError, match="which"):
        mp.dense("pressure")
    with pytest.raises(ValueError, match="shear"):
        mp.write_dense(rut, shear=-sh)
