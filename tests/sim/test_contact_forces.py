"""``contact.node_forces`` against the slow reference ``naive.node_forces`` (issue 11, item 7).

The kernel is called directly on copies of its arguments, with node blocks taken from the simulator's own
substep (sandy loam and rigid ground, forward, reverse and turning at 2-5 m/s) and with randomised blocks
(mixed rigid / soft nodes, gaps, nodes off the map, yielding nodes, a nearly full tile pool).  Every output
is compared: the side's shear displacement and ps_prev, the wheel and hull forces, the contact sums, the
thrust / normal drag / ground force, and the multi-pass tiles against a dict-based pool.  Everything the
kernel must not touch is compared bitwise.  Tolerance 1e-10 relative to the sum of the magnitudes of the
terms of each accumulated quantity (float64 rounding of ~30 terms is ~1e-15 of that).
"""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import naive
from terrains import Terrain
from tracked_env.params import PA, VehicleParams, pack_vehicle
from tracked_env.sim import contact, hull, hull_frame, running_gear, track
from tracked_env.sim.layout import (NODE, NR, OUT, N_NODE_ROWS, N_NODES, N_OUT, N_STATE, N_WHEELS, N_WORK, OT, ST,
                                    W)
from tracked_env.sim.simulator import Simulator
from tracked_env.sim.state import MultiPassState, TILE, no_shared_tiles
from tracked_env.sim.step import V_UNLOAD

RTOL = 1e-10
STATUS_STATE_FULL = 4


def _close(got, ref, scale, rtol=RTOL, what=""):
    got, ref, scale = np.asarray(got, float), np.asarray(ref, float), np.asarray(scale, float)
    err = np.abs(got - ref)
    bound = rtol * (np.abs(scale) + 1e-300)
    assert np.all(err <= bound), (what, float(np.max(err / bound)), got, ref)


def _node_dicts(nodes):
    return [{f: float(nodes[NODE[f].start, n]) for f in NODE} for n in range(N_NODES)]


def _pool_of(tmap, trut, tpmax, tcount, shape):
    """A ``naive.TilePool`` holding the tiled state (tiles in slot order, every stored value)."""
    pool = naive.TilePool(trut.shape[0])
    slots = {int(tmap[ti, tj]): (ti, tj) for ti, tj in zip(*np.nonzero(tmap >= 0))}
    assert sorted(slots) == list(range(int(tcount[0])))
    for s in range(int(tcount[0])):
        ti, tj = slots[s]
        pool.tiles.append((ti, tj))
        for a in range(TILE):
            for c in range(TILE):
                i, j = ti * TILE + a, tj * TILE + c
                if i < shape[0] and j < shape[1] and (trut[s, a, c] != 0 or tpmax[s, a, c] != 0):
                    pool.nodes[(i, j)] = [float(trut[s, a, c]), float(tpmax[s, a, c])]
    return pool


def _shared(a, tmap):
    """(bmap, bshear) of a case: the simulator slot's shared old ruts, or none."""
    if "bmap" in a:
        return a["bmap"], a["bshear"]
    bm, _, bs = no_shared_tiles(tmap.shape)
    return bm, bs


def check_node_forces(a, shape):
    """Run the kernel on copies of the argument dict ``a`` and the reference on the same inputs; compare
    every output.  ``shape`` the terrain grid (nx, ny).  Returns (reference result, kernel status)."""
    s = a["s"]
    st, nodes, wk, out = a["st"].copy(), a["nodes"].copy(), a["wk"].copy(), a["out"].copy()
    tmap, trut, tpmax, tcount = a["tmap"].copy(), a["trut"].copy(), a["tpmax"].copy(), a["tcount"].copy()
    pos, vel, om = st[ST.pos:ST.pos + 3], st[ST.vel:ST.vel + 3], st[ST.omega:ST.omega + 3]
    if "pos" in a:
        pos, vel, om = a["pos"].copy(), a["vel"].copy(), a["om"].copy()
    status = contact.node_forces(a["R"], pos, vel, om, st, s, a["ys"], a["b"], a["dt"], a["hx"], a["hy"],
                                 a["eyhx"], a["eyhy"], a["Sx"], a["Sz"], nodes, wk, a["gv"], tmap, trut, tpmax,
                                 tcount, *_shared(a, tmap), out, 1.0)
    st0, wk0, out0 = a["st"], a["wk"], a["out"]
    pool = _pool_of(a["tmap"], a["trut"], a["tpmax"], a["tcount"], shape)
    j_old = st0[ST.j + 2 * N_NODES * s:ST.j + 2 * N_NODES * (s + 1)].reshape(N_NODES, 2)
    gv = a["gv"]
    ref = naive.node_forces(a["R"], pos, vel, om, a["ys"], a["b"], a["dt"], (a["hx"], a["hy"]),
                            (a["eyhx"], a["eyhy"]), (a["Sx"], a["Sz"]), wk0[W.v_belt + s], _node_dicts(a["nodes"]),
                            j_old, tuple(gv), pool,
                            carry_prev=st0[ST.rut_carry + N_NODES * s:ST.rut_carry + N_NODES * (s + 1)])
    # the node block is read only but for the shear along the belt (the tight side's input)
    others = np.ones(nodes.shape[0], bool)
    others[NR.fl] = False
    assert np.array_equal(nodes[others], a["nodes"][others])
    _close(nodes[NR.fl], ref["fl"], ref["scale_F"], what="fl")
    # state: the side's j, ps_prev and rut carry, nothing else
    jsl = slice(ST.j + 2 * N_NODES * s, ST.j + 2 * N_NODES * (s + 1))
    dsl = slice(ST.ps_prev + N_NODES * s, ST.ps_prev + N_NODES * (s + 1))
    csl = slice(ST.rut_carry + N_NODES * s, ST.rut_carry + N_NODES * (s + 1))
    _close(st[jsl].reshape(N_NODES, 2), ref["j"], ref["scale_j"][:, None], what="j")
    assert np.array_equal(st[dsl], ref["ps_prev"])
    np.testing.assert_allclose(st[csl], ref["rut_carry"], rtol=1e-12, atol=1e-15)
    rest = np.ones(N_STATE, bool)
    rest[jsl] = rest[dsl] = rest[csl] = False
    assert np.array_equal(st[rest], st0[rest])
    # work buffer: the side's wheel forces, the hull force / torque, the side's contact sums
    F, T = ref["scale_F"], ref["scale_T"]
    fw = slice(W.Fw + 3 * N_WHEELS * s, W.Fw + 3 * N_WHEELS * (s + 1))
    _close(wk[fw], wk0[fw] + ref["Fw"].ravel(), np.abs(wk0[fw]) + F, what="Fw")
    _close(wk[W.Fh:W.Fh + 3], wk0[W.Fh:W.Fh + 3] + ref["Fh"], np.abs(wk0[W.Fh:W.Fh + 3]) + F, what="Fh")
    _close(wk[W.Th:W.Th + 3], wk0[W.Th:W.Th + 3] + ref["Th"], np.abs(wk0[W.Th:W.Th + 3]) + T, what="Th")
    _close(wk[W.belt_force + s], wk0[W.belt_force + s] + ref["belt_force"], abs(wk0[W.belt_force + s]) + F,
           what="belt_force")
    for key in ("wsum", "sink_w"):
        i = getattr(W, key) + s
        _close(wk[i], wk0[i] + ref[key], abs(wk0[i]) + ref["wsum"], what=key)
    i = W.sink_tot + s
    _close(wk[i], wk0[i] + ref["sink_tot"], abs(wk0[i]) + ref["wsum"] * 0.2, what="sink_tot")
    assert wk[W.sink_max + s] == max(wk0[W.sink_max + s], ref["sink_max"])
    changed = np.zeros(N_WORK, bool)
    changed[fw] = True
    changed[W.Fh:W.Fh + 3] = changed[W.Th:W.Th + 3] = True
    for key in ("belt_force", "wsum", "sink_w", "sink_tot", "sink_max"):
        changed[getattr(W, key) + s] = True
    assert np.array_equal(wk[~changed], wk0[~changed])
    # outputs
    _close(out[OT.thrust + s], out0[OT.thrust + s] + ref["thrust"], abs(out0[OT.thrust + s]) + F, what="thrust")
    _close(out[OT.normal_drag + s], out0[OT.normal_drag + s] + ref["normal_drag"],
           abs(out0[OT.normal_drag + s]) + F, what="normal_drag")
    g = slice(OT.ground_force, OT.ground_force + 3)
    _close(out[g], out0[g] + ref["ground_force"], np.abs(out0[g]) + F, what="ground_force")
    changed = np.zeros(N_OUT, bool)
    changed[OT.thrust + s] = changed[OT.normal_drag + s] = True
    changed[g] = True
    assert np.array_equal(out[~changed], out0[~changed])
    # multi-pass tiles: the values (float32 of the same float64 numbers: exact), the tiles and their slots
    mp = MultiPassState(tmap[:, :], trut, tpmax, tcount, tuple(shape))
    assert int(tcount[0]) == len(pool.tiles)
    want_map = np.full(tmap.shape, -1)
    for k, (ti, tj) in enumerate(pool.tiles):
        want_map[ti, tj] = k
    assert np.array_equal(tmap, want_map)
    assert np.array_equal(mp.dense("rut"), pool.dense(shape, 0).astype(np.float32))
    assert np.array_equal(mp.dense("p_max"), pool.dense(shape, 1).astype(np.float32))
    assert status == (STATUS_STATE_FULL if ref["full"] else 0)
    return ref, status


# =========================================================================================================
# node blocks from the simulator's own substep
# =========================================================================================================
def substep_cases(sim):
    """The arguments of ``node_forces`` for both sides in the next substep of vehicle 0, built by running
    the phases of ``step.vehicle_substeps`` in its order (after side 0 the real kernels advance it)."""
    e = 0
    prm, st, cmd, dt = sim.params[e], sim.state[e].copy(), sim.cmd[e].copy(), sim.dt
    bk = sim.bank
    k = sim.slot[e]
    elev, sidx, sscale, table, gv = bk.elev[k], bk.soil_index[k], bk.soil_scale[k], bk.soil_table[k], bk.gv[k]
    tmap, trut, tpmax = sim.tmap[e].copy(), sim.trut[e].copy(), sim.tpmax[e].copy()
    tcount = sim.tcount[e:e + 1].copy()
    bmap, brut, bshear = bk.btmap[k], bk.btrut, bk.btshear     # the slot's shared old ruts
    wk = np.zeros(N_WORK)
    out = np.zeros(N_OUT)
    R = np.zeros((3, 3))
    hull_frame.quat_to_rot(st[ST.quat:ST.quat + 4], R)
    hx, hy, eyhx, eyhy = hull.heading(R)
    running_gear.running_gear(prm, st, cmd, dt, wk, out)
    for s in range(2):
        wk[W.v_belt + s] = st[ST.sprocket_speed + s] * prm[PA.sprocket_r]
    pos, vel = st[ST.pos:ST.pos + 3], st[ST.vel:ST.vel + 3]
    vfw = vel[0] * hx + vel[1] * hy
    beta = min(abs(vfw) / V_UNLOAD, 1.0)
    b = prm[PA.b]
    nodes = np.zeros((N_NODE_ROWS, N_NODES))
    cases = []
    for s in range(2):
        ys = 0.5 * prm[PA.gauge] * (1 if s == 0 else -1)
        T, Tn, Sx, Sz, vx0, vz0 = track.track_nodes(prm, st, s, wk, nodes, out, 1.0 / dt)
        contact.node_soil(R, pos, st, s, ys, b, dt, nodes, wk, elev, sidx, sscale, table, gv, tmap, trut, bmap,
                          brut)
        contact.bearing_fractions(nodes, vfw, beta, prm[PA.shoe_half])
        track.track_spans(st, s, Tn, b, nodes, dt, sim.span_tol, sim.span_iter, wk, out, R, ys)
        cases.append(dict(R=R.copy(), st=st.copy(), s=s, ys=ys, b=b, dt=dt, hx=hx, hy=hy, eyhx=eyhx, eyhy=eyhy,
                          Sx=Sx, Sz=Sz, nodes=nodes.copy(), wk=wk.copy(), out=out.copy(), gv=gv, tmap=tmap.copy(),
                          trut=trut.copy(), tpmax=tpmax.copy(), tcount=tcount.copy(), bmap=bmap, bshear=bshear))
        contact.node_forces(R, st[ST.pos:ST.pos + 3], st[ST.vel:ST.vel + 3], st[ST.omega:ST.omega + 3], st, s,
                            ys, b, dt, hx, hy, eyhx, eyhy, Sx, Sz, nodes, wk, gv, tmap, trut, tpmax, tcount, bmap,
                            bshear, out, prm[PA.tight])
        track.track_tension_forces(prm, st, s, T, R, nodes, wk, out, Sx, Sz, vx0, vz0, ys)
        contact.contact_summary(s, wk, out)
    # the replica is the simulator's substep: its contact outputs agree bitwise with one real substep
    sim.step(None, 1)
    for f in ("ground_force", "thrust", "normal_drag", "contact_length", "sinkage_mean", "sinkage_max"):
        assert np.array_equal(sim.get(f), out[OUT[f]]), f
    return cases, (int(gv[3]), int(gv[4]))


def _run_sim(soil, speed, yaw, yaw_rate=0.0, n_sub=400, x=None, cell=0.05):
    t = Terrain.flat(soil, length_m=24.0, width_m=12.0, cell_m=cell, origin=(-12.0, -6.0))
    sim = Simulator(t, dt=1e-3)      # the cases (substeps, start x) are set for 1 ms
    sim.place(0, x=0.0 if x is None else x, y=0.0, yaw=yaw, speed=speed)
    sim.command(0, speed=speed, yaw_rate=yaw_rate)
    sim.step(None, n_sub)
    assert not sim.status()["diverged"]
    return sim


SIM_CASES = [  # soil, speed [m/s], yaw [rad], yaw rate [rad/s], substeps, start x
    ("sandy_loam", 3.0, 0.6, 0.0, 400, None),
    ("sandy_loam", -3.0, -0.4, 0.0, 400, None),
    ("sandy_loam", 4.5, 0.3, 0.4, 500, None),
    ("sandy_loam", 2.0, 0.0, 0.0, 300, 10.4),      # the front of the track over the map's end
    ("sandy_loam", 14.0, 0.3, 0.0, 200, None),    # over a memory cell (1.25 cm) per 1 ms step: the swept write
    ("sandy_loam", -13.0, 0.5, 0.0, 200, None),    # the same reversing
    ("rigid", 5.0, 0.9, 0.0, 300, None),
    ("rigid", -2.5, 0.2, 0.3, 400, None),
    ("rigid", -3.0, 0.0, 0.0, 300, -10.6),         # reversing over the map's start: the rear off the map
]


@pytest.mark.parametrize("soil, speed, yaw, yaw_rate, n_sub, x", SIM_CASES)
def test_node_forces_on_the_simulators_node_blocks(soil, speed, yaw, yaw_rate, n_sub, x):
    sim = _run_sim(soil, speed, yaw, yaw_rate, n_sub, x)
    cases, shape = substep_cases(sim)
    for a in cases:
        ref, status = check_node_forces(a, shape)
        p = a["nodes"][NR.p]
        assert (p > 0).sum() >= 8 and ref["scale_F"] > 1e4            # a loaded track
        assert (a["wk"][W.v_belt + a["s"]] >= 0) == (speed >= 0)
        if soil == "sandy_loam":
            yld = (a["nodes"][NR.yld] > 0.5) & (p > 0)
            assert yld.any() and (~yld & (p > 0)).any()               # yielding and reloading nodes
            assert a["tcount"][0] > 0
        else:
            assert np.all(a["nodes"][NR.rigid] > 0.5)
        if x is not None:
            assert (a["nodes"][NR.soil] < 0).any()                    # nodes off the map
        if yaw_rate != 0.0:
            jl = a["st"][ST.j + 2 * N_NODES * a["s"] + 1:ST.j + 2 * N_NODES * (a["s"] + 1):2]
            assert np.abs(jl).max() > 1e-4                            # lateral shear displacement


# =========================================================================================================
# randomised node blocks
# =========================================================================================================
def _random_case(rng, full_pool=False):
    vp = VehicleParams()
    prm = pack_vehicle(vp)
    s = int(rng.integers(0, 2))
    b = float(rng.uniform(0.25, 0.6))
    while True:
        cell = float(rng.uniform(0.03, 0.08))
        q = 0.5 * b / cell
        if abs(q - round(q)) > 1e-6:      # not a track edge exactly on a grid node (see rut_write_points)
            break
    st = np.zeros(N_STATE)
    st[ST.u:ST.u + 32] = rng.uniform(0.0, 0.02, 32)
    wk = rng.normal(size=N_WORK) * 50.0                      # the accumulators are added to
    wk[W.sink_max:W.sink_max + 2] = rng.uniform(-0.01, 0.04, 2)
    c0 = naive.static_wheel_centres(vp)
    for side in range(2):
        cc = c0 + rng.uniform(-0.03, 0.03, (5, 2))
        wk[W.cx + 5 * side:W.cx + 5 * side + 5] = cc[:, 0]
        wk[W.cz + 5 * side:W.cz + 5 * side + 5] = cc[:, 1]
    nodes = np.zeros((N_NODE_ROWS, N_NODES))
    _, _, Sx, Sz, _, _ = track.track_nodes(prm, st, s, wk, nodes, np.zeros(N_OUT), 1e3)
    vb = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.0, 5.0))
    if rng.random() < 0.1:
        vb = 0.0
    wk[W.v_belt + s] = vb
    # soil at the nodes
    walk = list(range(N_NODES)) if vb >= 0 else list(range(N_NODES - 1, -1, -1))
    first = int(rng.integers(0, 8))                          # nodes of the walk ahead of the first contact
    for k, n in enumerate(walk):
        col = nodes[:, n]
        col[NR.soil] = float(rng.integers(0, 3))
        col[NR.w_front] = 1.0 if rng.random() < 0.5 else rng.uniform(0.0, 1.0)
        col[NR.w_rear] = 1.0 if rng.random() < 0.5 else rng.uniform(0.0, 1.0)
        col[NR.coh] = rng.uniform(0.0, 5e3)
        col[NR.tan_phi] = rng.uniform(0.3, 0.9)
        col[NR.k_shear] = rng.uniform(0.005, 0.04)
        col[NR.damp] = rng.uniform(0.0, 3e5)
        col[NR.ps_prev] = rng.uniform(0.0, 1e5)
        col[NR.pl] = rng.uniform(0.0, 1e5)
        if rng.random() < 0.1:                               # off the map (as node_soil leaves it)
            col[[NR.soil, NR.delta, NR.ddu, NR.p, NR.yld, NR.rut, NR.n_exp, NR.k_eq, NR.k_u, NR.rigid,
                 NR.damp, NR.coh, NR.tan_phi, NR.k_shear]] = [-1, -1, -1, 0, 0, 0, 1, 0, 1, 1, 0, 0, 0, 1]
            continue
        rigid = rng.random() < 0.3
        d = rng.uniform(-0.01, 0.08)
        if rigid:
            keq = rng.uniform(1e7, 1e8)
            g = rng.normal(size=3) * 0.15
            g[2] = 1.0
            g /= np.linalg.norm(g)
            col[[NR.gnx, NR.gny, NR.gnz]] = g
            col[[NR.rigid, NR.n_exp, NR.k_eq, NR.k_u]] = [1.0, 1.0, keq, keq]
            p, _, yl = naive.soil_pressure(d * 0.1, 0.0, 1.0, keq, keq, True)
        else:
            n_exp, keq, ku = rng.uniform(0.6, 1.2), rng.uniform(5e5, 3e6), rng.uniform(1e7, 8e7)
            rut = max(0.0, d - rng.uniform(0.0, 0.04)) if rng.random() < 0.5 else 0.0
            col[[NR.rigid, NR.n_exp, NR.k_eq, NR.k_u, NR.rut]] = [0.0, n_exp, keq, ku, rut]
            p, _, yl = naive.soil_pressure(d, rut, n_exp, keq, ku, False)
            p *= rng.uniform(0.9, 1.1)                       # the damping term
        if k < first or rng.random() < 0.2:
            p, yl = 0.0, False                               # unloaded: ahead of the contact, or a gap
        col[NR.delta] = d
        col[NR.p] = p
        col[NR.yld] = 1.0 if yl else 0.0
    # the hull, the grid around this side's track (its edges cut through the track), the tile pool
    rot = Rotation.from_euler("ZYX", [rng.uniform(-math.pi, math.pi), rng.uniform(-0.15, 0.15),
                                      rng.uniform(-0.15, 0.15)])
    R = np.ascontiguousarray(rot.as_matrix())
    hx, hy, eyhx, eyhy = hull.heading(R)
    ys = (0.5 if s == 0 else -0.5) * vp.track_gauge
    pos = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), 0.8])
    centre = pos + R @ np.array([0.0, ys, 0.0])
    nx, ny = int(rng.integers(70, 140)), int(rng.integers(40, 100))
    x0 = centre[0] - rng.uniform(0.3, 0.7) * nx * cell
    y0 = centre[1] - rng.uniform(0.3, 0.7) * ny * cell
    gv = np.array([x0, y0, cell, nx, ny, cell, nx, ny], float)   # the memory on the elevation grid
    mp = MultiPassState.zeros((nx, ny), capacity=64)
    old = np.zeros((nx, ny))
    i0, j0 = int(rng.integers(0, nx - 10)), int(rng.integers(0, ny - 10))
    old[i0:i0 + 10, j0:j0 + 10] = rng.uniform(0.0, 0.05, (10, 10))
    mp.write_dense(old, np.where(old > 0, rng.uniform(1e4, 1e5, (nx, ny)), 0.0))
    cap = mp.tiles_used + 1 if full_pool else 64
    tmap, trut, tpmax, tcount = mp.tile_map.copy(), mp.rut[:cap].copy(), mp.p_max[:cap].copy(), mp.count.copy()
    st[ST.j:ST.j + 4 * N_NODES] = rng.normal(size=4 * N_NODES) * 0.03
    st[ST.ps_prev:ST.ps_prev + 2 * N_NODES] = rng.uniform(0.0, 1e5, 2 * N_NODES)
    # the rut records of the substep before (where the path write starts; 0: none)
    st[ST.rut_carry:ST.rut_carry + 2 * N_NODES] = np.where(rng.random(2 * N_NODES) < 0.8,
                                                           rng.uniform(0.0, 0.06, 2 * N_NODES), 0.0)
    st[ST.pos:ST.pos + 3] = pos
    vel = R @ np.array([vb + rng.normal() * 0.5, rng.normal() * 0.3, rng.normal() * 0.1])
    om = rng.normal(size=3) * np.array([0.2, 0.2, 0.5])
    out = rng.normal(size=N_OUT) * 100.0
    a = dict(R=R, st=st, s=s, ys=ys, b=b, dt=1e-3, hx=hx, hy=hy, eyhx=eyhx, eyhy=eyhy, Sx=Sx, Sz=Sz,
             nodes=nodes, wk=wk, out=out, gv=gv, tmap=tmap, trut=trut, tpmax=tpmax, tcount=tcount,
             pos=pos, vel=vel, om=om)
    return a, (nx, ny)


def test_node_forces_on_random_blocks_both_walks_gaps_off_map_rigid_soft_yielding():
    rng = np.random.default_rng(7011)
    seen = dict(fwd=0, bwd=0, off_after=0, gap_after=0, rigid=0, soft=0, yld=0, front=0, wrap=0, clipped=0,
                full=0, lateral=0)
    for trial in range(160):
        a, shape = _random_case(rng, full_pool=(trial % 4 == 3))
        ref, status = check_node_forces(a, shape)
        nd = a["nodes"]
        vb = a["wk"][W.v_belt + a["s"]]
        walk = list(range(N_NODES)) if vb >= 0 else list(range(N_NODES - 1, -1, -1))
        seen["fwd" if vb >= 0 else "bwd"] += 1
        loaded = [n for n in walk if nd[NR.p, n] > 0 and nd[NR.soil, n] >= 0]
        if loaded:
            after = walk[walk.index(loaded[0]) + 1:]
            seen["off_after"] += any(nd[NR.soil, n] < 0 for n in after)
            seen["gap_after"] += any(nd[NR.soil, n] >= 0 and nd[NR.p, n] <= 0 for n in after)
        seen["rigid"] += sum(nd[NR.rigid, n] > 0.5 for n in loaded)
        seen["soft"] += sum(nd[NR.rigid, n] < 0.5 for n in loaded)
        seen["front"] += sum(0 < n < 5 for n in loaded)
        seen["wrap"] += sum(n > 25 for n in loaded)
        seen["full"] += status == STATUS_STATE_FULL
        seen["lateral"] += np.abs(ref["j"][:, 1]).max() > 1e-3
        gv = a["gv"]
        for n in loaded:
            if nd[NR.yld, n] > 0.5:
                seen["yld"] += 1
                wpt = a["pos"] + a["R"] @ np.array([nd[NR.x, n], a["ys"], nd[NR.z, n]])
                pts = naive.rut_write_points(wpt[0], wpt[1], (a["eyhx"], a["eyhy"]), 0.5 * a["b"], gv[0], gv[1],
                                             gv[2], int(gv[3]), int(gv[4]))
                seen["clipped"] += len(pts) < 2 * int(0.5 * a["b"] / gv[2]) + 1
    assert all(v >= 10 for v in seen.values()), str(seen)


# =========================================================================================================
# hand-worked cases (independent of the reference)
# =========================================================================================================
def _flat_block(n_loaded, p=5e4, delta=0.03):
    """A straight horizontal bottom run (the layout's node spacing) on soft soil, nodes ``n_loaded`` loaded."""
    nodes = np.zeros((N_NODE_ROWS, N_NODES))
    ds = 0.2
    nodes[NR.x] = 2.0 - ds * np.arange(N_NODES)
    nodes[NR.z] = -0.85
    nodes[NR.hf] = 0.5 * ds
    nodes[NR.hr] = 0.5 * ds
    nodes[NR.hf, 0] = 0.0
    nodes[NR.hr, N_NODES - 1] = 0.0
    nodes[NR.w_front] = nodes[NR.w_rear] = 1.0
    nodes[NR.k_u] = 5e7
    nodes[NR.k_shear] = 0.025
    nodes[NR.tan_phi] = 0.55
    nodes[NR.coh] = 1.7e3
    nodes[NR.delta] = -0.01
    for n in n_loaded:
        nodes[NR.p, n] = p
        nodes[NR.delta, n] = delta
    return nodes


def _call(nodes, st, wk, vel, om=np.zeros(3), s=0, b=0.3, R=np.eye(3), Sx=2.0, Sz=-0.85):
    out = np.zeros(N_OUT)
    mp = MultiPassState.zeros((4, 4), capacity=1)
    gv = np.array([100.0, 100.0, 0.05, 4, 4, 0.05, 4, 4])                 # far away: no rut writes land on it
    hx, hy, eyhx, eyhy = hull.heading(R)
    status = contact.node_forces(R, np.zeros(3), vel, om, st, s, 0.8, b, 1e-3, hx, hy, eyhx, eyhy, Sx, Sz, nodes,
                                 wk, gv, mp.tile_map, mp.rut, mp.p_max, mp.count, *no_shared_tiles(mp.tile_map.shape)[::2],
                                 out, 1.0)
    return status, out


def test_lever_rule_on_the_front_run_and_the_wheel_and_hull_shares():
    """One loaded node at a time: front-run node i (f = i/5 of the way from the sprocket bottom to the first
    vertex) sends f of its normal force to wheel 0 and 1 - f to the hull at the sprocket bottom; a vertex
    node all of it to its wheel; a wrap node to the rear wheel; an interior node to the hull at the node.
    With no shear displacement (no slip, no belt speed) the only force is p b L straight up."""
    b, p, ds = 0.3, 5e4, 0.2
    for n in range(N_NODES):
        nodes = _flat_block([n], p=p)
        st, wk = np.zeros(N_STATE), np.zeros(N_WORK)
        status, out = _call(nodes, st, wk, vel=np.zeros(3), b=b)
        L = nodes[NR.hf, n] + nodes[NR.hr, n]
        fz = p * b * L
        Fw = wk[W.Fw:W.Fw + 30].reshape(10, 3)
        want = np.zeros((10, 3))
        hull_share = 0.0
        if n < 5:
            want[0, 2] = fz * n / 5
            hull_share = fz * (1 - n / 5)
            rx = 2.0                                             # at the sprocket bottom
        elif n % 5 == 0 and n <= 25:
            want[n // 5 - 1, 2] = fz
        elif n > 25:
            want[4, 2] = fz
        else:
            hull_share = fz
            rx = nodes[NR.x, n]
        assert np.allclose(Fw, want, rtol=0, atol=1e-10 * fz), n
        assert np.allclose(wk[W.Fh:W.Fh + 3], [0, 0, hull_share], rtol=0, atol=1e-10 * fz), n
        if hull_share:
            # torque r x f, r = (rx, 0.8, -0.85), f = (0, 0, F): (0.8 F, -rx F, 0)
            assert np.allclose(wk[W.Th:W.Th + 3], [0.8 * hull_share, -rx * hull_share, 0.0], rtol=0,
                               atol=1e-10 * fz * 3), n
        assert np.allclose(out[OT.ground_force:OT.ground_force + 3], [0, 0, fz], rtol=0, atol=1e-10 * fz)
        assert out[OT.thrust] == 0.0 and abs(out[OT.normal_drag]) < 1e-10 * fz


def test_steady_shear_displacement_grows_with_the_distance_from_the_first_contact():
    """Wong: in steady slip the shear displacement at distance x behind the first contact is j = i x, i the
    slip ratio (v_belt - v) / v_belt.  A flat bottom run loaded from node 5 on, the hull at v = 1.5 m/s, the
    belt at v_b = 2 m/s (i = 0.25): the profile j_n = i x_n, x_n the belt length from node 4 (the last node
    ahead of the contact, j = 0) to node n, is the steady state of the transport (one substep leaves it
    unchanged) and substeps from j = 0 approach it; the thrust is the sum of the Janosi-Hanamoto shear of the
    nodes, all on the hull along the heading; the belt force is its opposite (the tangent runs rearward)."""
    b, p, ds, vb, v = 0.3, 5e4, 0.2, 2.0, 1.5
    loaded = list(range(5, N_NODES))
    nodes = _flat_block(loaded, p=p)
    want = np.zeros(N_NODES)
    want[5:] = (vb - v) / vb * ds * np.arange(1, N_NODES - 4)
    st = np.zeros(N_STATE)
    st[ST.j:ST.j + 2 * N_NODES:2] = want
    wk = np.zeros(N_WORK)
    wk[W.v_belt] = vb
    status, out = _call(nodes, st, wk, vel=np.array([v, 0.0, 0.0]), b=b)
    j = st[ST.j:ST.j + 2 * N_NODES].reshape(N_NODES, 2)
    assert np.allclose(j[:, 0], want, rtol=1e-12, atol=1e-15)
    assert np.all(j[:, 1] == 0.0)
    tau = (1.7e3 + p * 0.55) * (1 - np.exp(-want[5:] / 0.025))
    area = b * (nodes[NR.hf, 5:] + nodes[NR.hr, 5:])
    thrust = float(np.sum(tau * area))                       # the ground pushes the hull forward (+x)
    assert out[OT.thrust] == pytest.approx(thrust, rel=1e-12)
    # the shear along the belt: the span interiors' on the hull, the wheel vertices' and the wrap's on the wheels
    on_wheel = np.array([n % 5 == 0 or n > 25 for n in range(5, N_NODES)])
    assert wk[W.Fh] == pytest.approx(float(np.sum((tau * area)[~on_wheel])), rel=1e-12)
    assert wk[W.Fw:W.Fw + 15:3].sum() == pytest.approx(float(np.sum((tau * area)[on_wheel])), rel=1e-12)
    assert wk[W.belt_force] == pytest.approx(-thrust, rel=1e-12)
    assert status == 0
    st[:] = 0.0
    for it in range(3000):
        wk = np.zeros(N_WORK)
        wk[W.v_belt] = vb
        _call(nodes, st, wk, vel=np.array([v, 0.0, 0.0]), b=b)
    j = st[ST.j:ST.j + 2 * N_NODES:2]
    assert np.allclose(j[:12], want[:12], rtol=1e-6, atol=1e-12)   # 3 s: the front part has settled


def test_everything_the_soil_pushes_lands_on_the_wheels_or_the_hull():
    """Sum over the wheels' and the hull's force increments = the ground force increment less the front run's
    shear along the belt (that one is in the track tension: ``test_tight_side_balance`` closes the sum with
    the tension forces) (random blocks)."""
    rng = np.random.default_rng(7012)
    for trial in range(40):
        a, shape = _random_case(rng)
        s = a["s"]
        wk, out, st = a["wk"].copy(), a["out"].copy(), a["st"].copy()
        nd = a["nodes"].copy()
        contact.node_forces(a["R"], a["pos"], a["vel"], a["om"], st, s, a["ys"], a["b"], a["dt"], a["hx"], a["hy"],
                            a["eyhx"], a["eyhy"], a["Sx"], a["Sz"], nd, wk, a["gv"], a["tmap"].copy(),
                            a["trut"].copy(), a["tpmax"].copy(), a["tcount"].copy(), *_shared(a, a["tmap"]), out, 1.0)
        fw = slice(W.Fw + 15 * s, W.Fw + 15 * (s + 1))
        got = (wk[fw] - a["wk"][fw]).reshape(5, 3).sum(axis=0) + wk[W.Fh:W.Fh + 3] - a["wk"][W.Fh:W.Fh + 3]
        g = slice(OT.ground_force, OT.ground_force + 3)
        want = out[g] - a["out"][g]
        run = np.array([nd[NR.x, 5] - nd[NR.x, 0], 0.0, nd[NR.z, 5] - nd[NR.z, 0]])
        t = a["R"] @ run / np.linalg.norm(run)     # the front run's tangent (world): its nodes lie on it
        want = want - nd[NR.fl, :5].sum() * t      # the front run's shear along the belt
        scale = 1.0 + np.abs(a["wk"][fw]).max() + np.abs(a["out"][g]).max() + np.abs(want).max()
        assert np.allclose(got, want, rtol=0, atol=RTOL * scale)
