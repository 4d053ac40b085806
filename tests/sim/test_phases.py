"""The substep's phase kernels against the slow references of ``tests/naive.py`` (issue 11, item 7).

Each phase kernel is called from Python on one vehicle's flat arrays (parameters packed by
``pack_vehicle``, state / outputs / work buffer / node block indexed through ``sim.layout``) with
randomised inputs; each reference is written from VehicleParams' fields and the phase docstrings.
Tolerances are at rounding level relative to the size of the terms unless a comment says why.
"""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import naive
from tracked_env.params import PA, SoilParams, VehicleParams, pack_soil, pack_vehicle
from tracked_env.sim import contact, driver, hull, running_gear, track
from tracked_env.sim.layout import CM, NO_RECORD, N_CMD, N_NODE_ROWS, N_NODES, N_OUT, N_STATE, N_WORK, NR, OT, ST, W
from tracked_env.sim.state import MultiPassState, no_shared_tiles

RTOL = 1e-12


def _close(got, ref, scale, rtol=RTOL):
    got, ref, scale = np.asarray(got, float), np.asarray(ref, float), np.asarray(scale, float)
    err = np.abs(got - ref)
    bound = rtol * (np.abs(scale) + 1e-300)
    assert np.all(err <= bound), (np.max(err / bound), got, ref)


def _random_vehicle(rng):
    """Reference vehicle with the per-station and actuator parameters drawn at random (index bugs show)."""
    return VehicleParams(
        actuator_force_max=float(rng.uniform(500.0, 9000.0)),
        actuator_bandwidth=float(rng.uniform(2.0, 40.0)),
        damper_stations=tuple(float(v) for v in rng.integers(0, 2, 4)),
        torsion_rate=tuple(rng.uniform(1000.0, 3000.0, 4)),
        torsion_preload=tuple(rng.uniform(900.0, 1800.0, 4)),
        arm_length=float(rng.uniform(0.25, 0.35)),
        arm_angle_static=float(rng.uniform(0.3, 0.7)),
        tensioner_angle=float(rng.uniform(0.2, 0.9)),
        tensioner_stiffness=float(rng.uniform(1e5, 2e5)),
        mass_road_wheel=float(rng.uniform(30.0, 60.0)),
        mass_rear_wheel=float(rng.uniform(60.0, 90.0)))


def _arrays():
    return np.zeros(N_STATE), np.zeros(N_CMD), np.zeros(N_WORK), np.zeros(N_OUT)


# =========================================================================================================
# 1. running gear
# =========================================================================================================
def test_running_gear_matches_the_reference_within_and_beyond_the_stops():
    rng = np.random.default_rng(101)
    dt = 1e-3
    n_damped = n_stop = n_sat = n_extrap = 0
    for trial in range(40):
        vp = _random_vehicle(rng)
        prm = pack_vehicle(vp, dt)
        st, cmd, wk, out = _arrays()
        q = np.zeros(10)
        qd = np.zeros(10)
        for s in range(2):
            q[5 * s:5 * s + 4] = vp.arm_angle_static + rng.uniform(-0.7, 0.7, 4)   # strokes beyond both stops
            q[5 * s + 4] = rng.uniform(-0.12, 0.12)                                 # tensioner beyond its travel
            qd[5 * s:5 * s + 4] = rng.uniform(-12.0, 12.0, 4)                      # up to 3.6 m/s of stroke rate
            qd[5 * s + 4] = rng.uniform(-3.0, 3.0)
        act0 = rng.uniform(-1, 1, 8) * vp.actuator_force_max
        a_cmd = rng.uniform(-2.5, 2.5, 8)
        st[ST.q:ST.q + 10] = q
        st[ST.qd:ST.qd + 10] = qd
        st[ST.act_force:ST.act_force + 8] = act0
        cmd[CM.act:CM.act + 8] = a_cmd
        fw0 = rng.normal(size=30) * 1e3                  # Fw is added to, the rest written
        wk[W.Fw:W.Fw + 30] = fw0
        stops, power = running_gear.running_gear(prm, st, cmd, dt, wk, out)
        ref = naive.running_gear(vp, q, qd, act0, a_cmd, dt)
        L = vp.arm_length
        _close(wk[W.cx:W.cx + 10], ref["c"][:, 0], 10.0)
        _close(wk[W.cz:W.cz + 10], ref["c"][:, 1], 10.0)
        _close(wk[W.dx:W.dx + 10], ref["dc"][:, 0], L)
        _close(wk[W.dz:W.dz + 10], ref["dc"][:, 1], L)
        _close(wk[W.ddx:W.ddx + 10], ref["ddc"][:, 0], L)
        _close(wk[W.ddz:W.ddz + 10], ref["ddc"][:, 1], L)
        _close(out[OT.stroke:OT.stroke + 10], ref["stroke"], 1.0)
        _close(out[OT.stroke_rate:OT.stroke_rate + 10], ref["stroke_rate"], np.abs(qd) + 1e-12)
        _close(st[ST.act_force:ST.act_force + 8], ref["act"], vp.actuator_force_max)
        _close(wk[W.Q:W.Q + 10], ref["Q"], ref["Q_scale"])
        fw = fw0.reshape(10, 3).copy()
        fw[:, 2] -= ref["weight"]
        _close(wk[W.Fw:W.Fw + 30], fw.ravel(), np.abs(fw0) + 1e3)
        _close(stops, ref["stops"], ref["stops"] + 1.0)
        _close(power, ref["power"], ref["power"] + 1e-6)
        # the other outputs and the work buffer beyond the written fields stay untouched
        assert not np.any(out[:OT.stroke]) and not np.any(out[OT.stroke_rate + 10:])
        n_damped += int(np.sum(np.asarray(vp.damper_stations) > 0.5))
        n_stop += int(ref["stops"] > 0)
        n_sat += int(np.sum(np.abs(a_cmd) > 1))
        n_extrap += int(np.sum(np.abs(ref["stroke_rate"][[0, 1, 2, 3, 5, 6, 7, 8]]) > 2.0))
    assert n_damped > 20 and n_stop > 20 and n_sat > 50 and n_extrap > 20   # every branch exercised


def test_running_gear_actuator_reaches_its_clipped_command_with_the_exact_lag():
    """Held command for many steps: f = f_c + (f0 - f_c) exp(-n dt / tau), tau = 1 / (2 pi bandwidth)."""
    vp = VehicleParams(actuator_force_max=3000.0, actuator_bandwidth=5.0)
    dt = 2e-3
    prm = pack_vehicle(vp, dt)
    st, cmd, wk, out = _arrays()
    st[ST.q:ST.q + 10] = [vp.arm_angle_static] * 4 + [0.0] + [vp.arm_angle_static] * 4 + [0.0]
    cmd[CM.act:CM.act + 8] = [0.3, -0.7, 1.0, -1.0, 1.7, -4.0, 0.0, 0.999]
    fc = np.clip(cmd[CM.act:CM.act + 8], -1, 1) * 3000.0
    tau = 1.0 / (2 * math.pi * 5.0)
    for n in range(1, 201):
        wk[:] = 0.0
        running_gear.running_gear(prm, st, cmd, dt, wk, out)
        _close(st[ST.act_force:ST.act_force + 8], fc * (1.0 - math.exp(-n * dt / tau)), 3000.0, rtol=1e-11)


def test_tensioner_and_bars_give_their_preloads_at_the_design_position():
    """At the static design position (q = 0, no rate) the tensioner's generalized force is its (trimmed)
    preload and the torsion bars give theirs: no stroke, no rate, no actuator force."""
    for vp in (VehicleParams(), VehicleParams(tensioner_angle=0.2, tensioner_preload=-2500.0)):
        prm = pack_vehicle(vp)
        st, cmd, wk, out = _arrays()
        st[ST.q:ST.q + 10] = [vp.arm_angle_static] * 4 + [0.0] + [vp.arm_angle_static] * 4 + [0.0]
        running_gear.running_gear(prm, st, cmd, 1e-3, wk, out)
        ref = vp.tensioner_preload
        _close(wk[W.Q + 4], ref, ref)
        _close(wk[W.Q + 9], ref, ref)
        _close(wk[W.Q:W.Q + 4], vp.torsion_preload, vp.torsion_preload)


# =========================================================================================================
# 2./3. track geometry, tension, tension forces
# =========================================================================================================
def _track_case(rng, vp, prm, side, stretch_m=0.03):
    """Random wheel centres near the static ones (and distinct packed radii), random offsets."""
    c0 = naive.static_wheel_centres(vp)
    centres = c0 + rng.uniform(-stretch_m, stretch_m, (5, 2))
    if stretch_m > 0.1:                                # a span running forward: its normal must be flipped up
        centres[2, 0], centres[1, 0] = centres[1, 0], centres[2, 0]
    radii = prm[PA.wheel_r:PA.wheel_r + 5] * rng.uniform(0.9, 1.1, 5)
    prm = prm.copy()
    prm[PA.wheel_r:PA.wheel_r + 5] = radii            # one radius per wheel: index bugs become visible
    st = np.zeros(N_STATE)
    u_all = rng.uniform(0.0, 0.02, (2, 4, 4))
    st[ST.u:ST.u + 32] = u_all.ravel()
    wk = np.zeros(N_WORK)
    other = c0 + rng.uniform(-0.05, 0.05, (5, 2))    # the other side: must not be read
    for s in range(2):
        cc = centres if s == side else other
        wk[W.cx + 5 * s:W.cx + 5 * s + 5] = cc[:, 0]
        wk[W.cz + 5 * s:W.cz + 5 * s + 5] = cc[:, 1]
    return prm, st, wk, centres, radii, u_all[side]


def test_track_nodes_positions_half_lengths_and_tension():
    rng = np.random.default_rng(202)
    # the steel loop alone (no recoil spring): the drawn +-1..7 cm geometries are then both slack and taut
    vp = VehicleParams(track_recoil_stiffness=1e10)
    base = pack_vehicle(vp)
    seen_slack = seen_taut = 0
    for trial in range(60):
        side = trial % 2
        stretch = 0.2 if trial % 10 == 9 else 0.01 + 0.03 * (trial % 3)
        prm, st, wk, centres, radii, u = _track_case(rng, vp, base, side, stretch_m=stretch)
        nodes = np.zeros((N_NODE_ROWS, N_NODES))
        out = np.zeros(N_OUT)
        T, Tn, Sx, Sz, vx0, vz0 = track.track_nodes(prm, st, side, wk, nodes, out, 1e3)
        # the free length is the packed vehicle's (VehicleParams radii); the drawn radii move only the geometry
        ref = naive.track_loop(vp, centres, radii, u)
        _close(nodes[NR.x], ref["x"], 10.0)
        _close(nodes[NR.z], ref["z"], 10.0)
        _close(nodes[NR.hf], ref["hf"], 1.0)
        _close(nodes[NR.hr], ref["hr"], 1.0)
        _close(wk[W.mx:W.mx + 4], ref["normals"][:, 0], 1.0)
        _close(wk[W.mz:W.mz + 4], ref["normals"][:, 1], 1.0)
        _close(wk[W.ds_span:W.ds_span + 4], ref["ds"], 1.0)
        # tension = k * (difference of two ~6 m lengths): rounding 1e-13 m of length -> k * 1e-13 N
        tol_T = vp.track_stiffness * 1e-13 / RTOL
        _close([T, out[OT.tension + side]], [ref["T"]] * 2, tol_T)
        assert out[OT.tension + 1 - side] == 0.0
        _close(Tn, ref["Tn"], tol_T)
        _close([Sx, Sz], ref["bottom"], 1.0)
        _close([vx0, vz0], ref["vertex0"], 1.0)
        seen_slack += ref["T"] == 0.0
        seen_taut += ref["T"] > 100.0
    assert seen_slack > 5 and seen_taut > 5


def test_track_tension_at_the_static_design_position_is_the_static_tension():
    """No offsets, wheels at their static centres: the loop is the design loop, T = track_tension_static less
    the loop's stiffness (steel and recoil spring in series) times the trimmed length offset."""
    for vp in (VehicleParams(track_length_offset=0.0), VehicleParams(),
               VehicleParams(track_tension_static=3000.0, track_stiffness=5e5, track_recoil_stiffness=2e5,
                             track_length_offset=-1e-3)):
        k = 1.0 / (1.0 / vp.track_stiffness + 1.0 / vp.track_recoil_stiffness)
        prm = pack_vehicle(vp)
        st, _, wk, out = _arrays()
        c0 = naive.static_wheel_centres(vp)
        for s in range(2):
            wk[W.cx + 5 * s:W.cx + 5 * s + 5] = c0[:, 0]
            wk[W.cz + 5 * s:W.cz + 5 * s + 5] = c0[:, 1]
        nodes = np.zeros((N_NODE_ROWS, N_NODES))
        T = track.track_nodes(prm, st, 1, wk, nodes, out, 1e3)[0]
        assert T == pytest.approx(vp.track_tension_static - k * vp.track_length_offset, abs=vp.track_stiffness * 1e-13)
        # the recoil damper acts on the loop's length rate: a loop 0.1 mm shorter a substep (1 ms) ago
        st[ST.loop_len + 1] -= 1e-4
        T2 = track.track_nodes(prm, st, 1, wk, nodes, out, 1e3)[0]
        assert T2 - T == pytest.approx(vp.track_recoil_damping * 0.1, rel=1e-9)
        assert naive.track_loop_static(vp) == pytest.approx(
            naive.track_loop(vp, c0, [vp.wheel_radius] * 4 + [vp.rear_wheel_radius], np.zeros((4, 4)))["length"],
            rel=1e-15)


def test_track_tension_forces_per_wheel_on_the_hull_and_momentum():
    rng = np.random.default_rng(303)
    vp = VehicleParams(track_tight_side=1.0)
    base = pack_vehicle(vp)
    spr = np.array([vp.sprocket_x, vp.sprocket_z])
    for trial in range(40):
        side = trial % 2
        prm, st, wk, centres, radii, u = _track_case(rng, vp, base, side)
        nodes = np.zeros((N_NODE_ROWS, N_NODES))
        out = np.zeros(N_OUT)
        _, _, Sx, Sz, vx0, vz0 = track.track_nodes(prm, st, side, wk, nodes, out, 1e3)
        ref_geo = naive.track_loop(vp, centres, radii, u)
        X = np.stack([ref_geo["x"], ref_geo["z"]], axis=1)
        T = float(rng.uniform(0.0, 3e4))
        R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        ys = (0.5 if side == 0 else -0.5) * vp.track_gauge
        fw0 = rng.normal(size=30) * 1e3
        fh0 = rng.normal(size=3) * 1e3
        th0 = rng.normal(size=3) * 1e3
        wk[W.Fw:W.Fw + 30] = fw0
        wk[W.Fh:W.Fh + 3] = fh0
        wk[W.Th:W.Th + 3] = th0
        wk[W.run_z:W.run_z + 10] = 0.0
        # the ground's shear along the belt (the tight side): none, driving, braking, random
        fl = [np.zeros(N_NODES), -np.full(N_NODES, 400.0), np.full(N_NODES, 250.0),
              rng.normal(size=N_NODES) * 800.0][trial % 4]
        nodes[NR.fl] = fl
        track.track_tension_forces(prm, st, side, T, np.ascontiguousarray(R), nodes, wk, out, Sx, Sz, vx0, vz0, ys)
        Fw, Fh, Th, run_z = naive.tension_forces(T, X, centres, spr, R, ys, fl)
        _, t_seg, _ = naive.segment_tensions(T, X, centres, spr, fl)
        for k in range(4):      # each span's mean tension less the loop's, for the next substep's catenary
            want = t_seg[5 * (k + 1):5 * (k + 2)].mean() - T
            assert st[ST.span_dT + side * 4 + k] == pytest.approx(want, abs=1e-9 * (T + 1e4))
        scale = 3 * T + 1.0
        fw = wk[W.Fw:W.Fw + 30].reshape(10, 3) - fw0.reshape(10, 3)
        _close(fw[5 * side:5 * side + 5], Fw, scale, rtol=1e-11)   # 1e3 N pre-fill: 1e-13 of it is 1e-10 N
        assert np.all(fw[5 * (1 - side):5 * (1 - side) + 5] == 0.0)
        _close(wk[W.Fh:W.Fh + 3] - fh0, Fh, scale, rtol=1e-11)
        _close(wk[W.Th:W.Th + 3] - th0, Th, 3 * scale, rtol=1e-11)
        rz = wk[W.run_z:W.run_z + 10]
        _close(rz[5 * side:5 * side + 5], run_z, scale)
        assert np.all(rz[5 * (1 - side):5 * (1 - side) + 5] == 0.0)
        # momentum: every tension pair cancels over the wheels and the hull; only the front run's own shear
        # is left (the tension changes along it between the wheel and the sprocket, no body in between takes
        # it), along the run toward the wheel
        total = fw[5 * side:5 * side + 5].sum(axis=0) + (wk[W.Fh:W.Fh + 3] - fh0)
        run = X[5] - X[0]
        front = R @ np.array([run[0], 0.0, run[1]]) / np.linalg.norm(run) * fl[:5].sum()
        scale += np.abs(fl).sum()
        assert np.all(np.abs(total - front) <= 1e-11 * scale), (total, front)
        assert np.all(np.abs(Fw.sum(axis=0) + Fh - front) <= 1e-11 * scale)       # the reference as well
        # the belt's torque on the sprocket is the tension difference of the runs: the shear along the belt
        t_spr, _, t_top = naive.segment_tensions(T, X, centres, spr, fl)
        assert min(t_spr, t_top, t_seg.min()) >= -1e-9 * scale
        assert t_spr - t_top == pytest.approx(fl.sum(), abs=1e-9 * scale)


# =========================================================================================================
# 4. drive
# =========================================================================================================
def test_engine_torque_limit_against_the_map_through_the_best_gear():
    rng = np.random.default_rng(404)
    # the third map ends at a torque above zero: a gear that over-speeds the engine would extrapolate to a
    # large torque there, so skipping it matters (with the default map ending at 0 N m it cannot show)
    for vp in (VehicleParams(), VehicleParams(drive_torque_max=800.0, drivetrain_efficiency=0.7),
               VehicleParams(engine_torque=(230.0, 300.0, 320.0, 300.0, 250.0), drive_torque_max=1e5)):
        prm = pack_vehicle(vp)
        speeds = np.concatenate([np.linspace(-90.0, 90.0, 721), rng.uniform(-100, 100, 200)])
        for wl in speeds:
            wr = wl + rng.uniform(-5, 5)
            st = np.zeros(N_STATE)
            st[ST.sprocket_speed:ST.sprocket_speed + 2] = [wl, wr]
            ref = naive.engine_torque_limit(vp, wl, wr)
            got = driver.engine_torque_limit(prm, st)
            assert got == pytest.approx(ref, rel=RTOL, abs=1e-9), (wl, wr)


@pytest.mark.parametrize("mode", [0, 1, 2, 3])
def test_drive_all_modes_against_the_reference(mode):
    rng = np.random.default_rng(500 + mode)
    dt = 1e-3
    vp0 = VehicleParams()
    n_sat = n_free = 0
    for trial in range(150):
        vp = vp0.replace(driver_kp=float(rng.uniform(500, 5000)), driver_ki=float(rng.uniform(2e3, 3e4)),
                         track_internal_damping=float(rng.uniform(0, 50)))
        prm = pack_vehicle(vp, dt)
        st, cmd, wk, out = _arrays()
        w = rng.uniform(-20, 70, 2)
        integ = rng.uniform(-0.3, 0.3, 2)
        belt = rng.uniform(-2e4, 2e4, 2)
        speed = float(rng.uniform(-3, 15))
        yaw = float(rng.uniform(-1, 1))
        w_pre = float(rng.uniform(-10, 50))
        if trial % 3 == 0:                       # small errors: the PI stays within its limits
            w = np.full(2, speed / vp.sprocket_radius) + rng.uniform(-0.2, 0.2, 2)
            yaw = 0.0
            integ = rng.uniform(-0.02, 0.02, 2)
        st[ST.sprocket_speed:ST.sprocket_speed + 2] = w
        st[ST.drive_int:ST.drive_int + 2] = integ
        wk[W.belt_force:W.belt_force + 2] = belt
        th0 = rng.normal(size=3) * 100
        wk[W.Th:W.Th + 3] = th0
        cmd[CM.mode] = mode
        cmd[CM.speed] = speed
        cmd[CM.yaw_rate] = yaw
        cmd[CM.sprocket] = w_pre
        got_mode = driver.drive(prm, st, cmd, dt, wk, out)
        ref = naive.drive(vp, mode, w, integ, belt, speed, yaw, w_pre, dt)
        assert got_mode == mode
        tq_scale = vp.drive_torque_max + vp.sprocket_radius * 2e4 + 50 * 70 + vp.driver_kp * 100
        _close(out[OT.drive_torque:OT.drive_torque + 2], ref["tq"], tq_scale)
        _close(wk[W.wdot:W.wdot + 2], ref["wdot"], tq_scale / ref["J"])
        _close(st[ST.drive_int:ST.drive_int + 2], ref["integ"], 1.0)
        _close(st[ST.sprocket_speed:ST.sprocket_speed + 2], ref["w"], 100.0)
        _close(wk[W.Th:W.Th + 3] - th0, [0.0, ref["pitch"], 0.0], 2 * tq_scale)
        n_sat += int(np.any(ref["integ"] != integ) and np.any(ref["integ"] == integ))
        n_free += int(np.all(ref["integ"] != integ))
    if mode in (0, 1):
        assert n_sat > 5 and n_free > 5            # saturated and unsaturated sides both seen


# =========================================================================================================
# 5. hull: loads, integration, outputs, heading
# =========================================================================================================
def test_hull_loads_drag_and_crane_without_the_dynamometer():
    rng = np.random.default_rng(606)
    for trial in range(50):
        vp = VehicleParams(drag_area=float(rng.uniform(0, 6)), air_density=float(rng.uniform(0.5, 1.5)))
        prm = pack_vehicle(vp)
        st, cmd, wk, out = _arrays()
        v = rng.uniform(-20, 20, 3)
        st[ST.vel:ST.vel + 3] = v
        cmd[CM.lift] = rng.uniform(0, 4e4)
        fh0, th0 = rng.normal(size=3) * 1e3, rng.normal(size=3) * 1e3
        wk[W.Fh:W.Fh + 3] = fh0
        wk[W.Th:W.Th + 3] = th0
        R = Rotation.random(random_state=trial).as_matrix()
        hx, hy, _, _ = naive.horizontal_heading(R)
        hull.hull_loads(prm, st, cmd, 1e-3, np.ascontiguousarray(R), hx, hy, wk, out)
        drag = -0.5 * vp.air_density * vp.drag_area * np.linalg.norm(v) * v
        ref = fh0 + drag + [0.0, 0.0, cmd[CM.lift]]
        _close(wk[W.Fh:W.Fh + 3], ref, np.abs(fh0) + np.abs(drag) + cmd[CM.lift])
        assert np.all(wk[W.Th:W.Th + 3] == th0) and st[ST.hold_int] == 0.0 and out[OT.hold_force] == 0.0


def test_hull_loads_dynamometer_pulls_along_the_heading_at_the_ground_line():
    """With ``hold``: the integrator advances by the speed error times dt, the force fh (out[hold_force])
    opposes the error along the heading and acts at the ground line under the CG; the yaw is damped."""
    rng = np.random.default_rng(607)
    vp = VehicleParams(drag_area=0.0)
    prm = pack_vehicle(vp)
    dt = 1e-3
    for trial in range(30):
        st, cmd, wk, out = _arrays()
        v = rng.uniform(-5, 5, 3)
        st[ST.vel:ST.vel + 3] = v
        st[ST.omega + 2] = rng.uniform(-1, 1)
        cmd[CM.hold] = 1.0
        cmd[CM.speed] = rng.uniform(-3, 3)
        R = Rotation.from_euler("ZYX", rng.uniform(-0.3, 0.3, 3) * [10, 1, 1]).as_matrix()
        hx, hy, _, _ = naive.horizontal_heading(R)
        hull.hull_loads(prm, st, cmd, dt, np.ascontiguousarray(R), hx, hy, wk, out)
        err = v[0] * hx + v[1] * hy - cmd[CM.speed]
        assert st[ST.hold_int] == pytest.approx(err * dt, rel=RTOL)
        fh = out[OT.hold_force]
        assert fh * err < 0.0
        f = fh * np.array([hx, hy, 0.0])
        _close(wk[W.Fh:W.Fh + 3], f, abs(fh))
        torque = np.cross([0.0, 0.0, vp.ground_z], R.T @ f)
        _close(wk[W.Th:W.Th + 2], torque[:2], abs(fh))
        yaw_damp = wk[W.Th + 2] - torque[2]
        assert yaw_damp * st[ST.omega + 2] < 0.0


def test_integrate_is_semi_implicit_euler_with_the_quaternion_kinematics():
    rng = np.random.default_rng(707)
    dt = 1e-3
    for trial in range(60):
        mode = trial % 4
        st = rng.normal(size=N_STATE)
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        st[ST.quat:ST.quat + 4] = quat
        st[ST.omega:ST.omega + 3] = rng.uniform(-3, 3, 3)
        st0 = st.copy()
        wk = np.zeros(N_WORK)
        qdd = rng.normal(size=10) * 100
        wdot = rng.normal(size=2) * 50
        wk[W.qdd:W.qdd + 10] = qdd
        wk[W.wdot:W.wdot + 2] = wdot
        A = rng.normal(size=3) * 5
        al = rng.normal(size=3) * 5
        R = naive.quat_matrix(*quat)
        aw = hull.integrate(st, mode, dt, wk, *A, *al, np.ascontiguousarray(R))
        g = lambda name, n: st0[getattr(ST, name):getattr(ST, name) + n]     # noqa: E731
        ref = naive.integrate(g("pos", 3), quat, g("vel", 3), g("omega", 3), g("q", 10), g("qd", 10),
                              g("sprocket_speed", 2), g("sprocket_angle", 2), A, al, qdd, wdot, R, mode, dt)
        _close(aw, ref["a_world"], 20.0)
        for name, key, n, sc in (("pos", "pos", 3, 5.0), ("vel", "vel", 3, 5.0), ("omega", "omega", 3, 5.0),
                                 ("quat", "quat", 4, 1.0), ("q", "q", 10, 5.0), ("qd", "qd", 10, 5.0),
                                 ("sprocket_speed", "w", 2, 5.0), ("sprocket_angle", "angle", 2, 5.0)):
            _close(st[getattr(ST, name):getattr(ST, name) + n], ref[key], sc)
        assert st[ST.time] == pytest.approx(st0[ST.time] + dt, rel=RTOL, abs=1e-15)
        untouched = np.ones(N_STATE, bool)
        for name, n in (("pos", 3), ("quat", 4), ("vel", 3), ("omega", 3), ("q", 10), ("qd", 10),
                        ("sprocket_speed", 2), ("sprocket_angle", 2), ("time", 1)):
            untouched[getattr(ST, name):getattr(ST, name) + n] = False
        assert np.all(st[untouched] == st0[untouched])


def test_state_outputs_euler_angles_forward_speed_and_divergence():
    rng = np.random.default_rng(808)
    for trial in range(300):
        st = np.zeros(N_STATE)
        eul = rng.uniform([-math.pi, -1.4, -math.pi], [math.pi, 1.4, math.pi])   # yaw, pitch, roll: away from
        rot = Rotation.from_euler("ZYX", eul)                                    # the gimbal lock
        x, y, z, w = rot.as_quat()
        st[ST.quat:ST.quat + 4] = [w, x, y, z]
        v = rng.uniform(-30, 30, 3)
        st[ST.vel:ST.vel + 3] = v
        st[ST.omega:ST.omega + 3] = rng.uniform(-10, 10, 3)
        R = np.zeros((3, 3))
        out = np.zeros(N_OUT)
        ok = hull.state_outputs(st, R, out)
        assert ok
        yaw, pitch, roll = rot.as_euler("ZYX")
        # asin near |pitch| = 1.4: condition 1/cos(1.4) ~ 6 on rounding 1e-16
        _close(out[OT.euler:OT.euler + 3], [roll, pitch, yaw], math.pi, rtol=1e-13)
        np.testing.assert_allclose(R, rot.as_matrix(), atol=1e-14)
        hx, hy, _, _ = naive.horizontal_heading(rot.as_matrix())
        _close(out[OT.forward_speed], v[0] * hx + v[1] * hy, 60.0)
    # divergence: non-finite state anywhere, |v| > 100 m/s, |omega| > 50 rad/s
    base = np.zeros(N_STATE)
    base[ST.quat] = 1.0
    for idx, val, ok in ((ST.vel, 99.0, True), (ST.vel + 1, 101.0, False), (ST.omega + 2, 49.0, True),
                         (ST.omega, -51.0, False), (ST.u + 3, np.nan, False), (ST.time, np.inf, False),
                         (N_STATE - 1, np.nan, False)):
        st = base.copy()
        st[idx] = val
        assert hull.state_outputs(st, np.zeros((3, 3)), np.zeros(N_OUT)) == ok, (idx, val)


def test_heading_is_the_horizontal_projection_of_the_body_axes():
    rng = np.random.default_rng(909)
    for trial in range(200):
        R = Rotation.from_euler("ZYX", rng.uniform([-math.pi, -1.5, -math.pi], [math.pi, 1.5, math.pi])).as_matrix()
        got = hull.heading(np.ascontiguousarray(R))
        _close(got, naive.horizontal_heading(R), 1.0, rtol=1e-13)   # 1/cos(1.5) ~ 14 on rounding 1e-16


# =========================================================================================================
# 6. contact: soil at the nodes, bearing fractions
# =========================================================================================================
SOILS = [SoilParams(n=0.8, k_c=3e4, k_phi=1.5e6, c=2e3, phi=0.5, K=0.02, k_unload=5e7, damping=1e5),
         SoilParams(n=1.1, k_c=5e3, k_phi=8e5, c=500.0, phi=0.4, K=0.03, k_unload=2e7, damping=3e5),
         SoilParams(n=1.0, k_c=0.0, k_phi=5e7, c=0.0, phi=0.7, K=0.01, k_unload=5e7, damping=2e4, rigid=True)]


def _terrain(rng, nx=81, ny=61, cell=0.1):
    x0, y0 = -4.0, -3.0
    X, Y = np.meshgrid(x0 + cell * np.arange(nx), y0 + cell * np.arange(ny), indexing="ij")
    elev = 0.03 * np.sin(2.3 * X) * np.cos(1.7 * Y) + 0.01 * rng.normal(size=(nx, ny))
    # multiples of 2^-16 m: exact in float32, and so are their differences (the kernel's gradient subtracts
    # the float32 node values in float32; with arbitrary float32 values that costs 1e-7 relative, see report)
    elev = (np.round(elev * 2.0 ** 16) / 2.0 ** 16).astype(np.float32)
    soil_index = rng.integers(0, len(SOILS), (nx, ny)).astype(np.int8)
    soil_scale = rng.uniform(0.7, 1.3, (nx, ny)).astype(np.float32)
    table = np.zeros((8, len(pack_soil(SOILS[0]))))
    for k, sp in enumerate(SOILS):
        table[k] = pack_soil(sp)
    # the soil memory on a grid twice as fine as the elevation's (the terrains' memory grid)
    mx, my = 2 * nx - 1, 2 * ny - 1
    rut = np.maximum(0.0, 0.03 * rng.normal(size=(mx, my)))
    mp = MultiPassState.zeros((mx, my), capacity=128)
    mp.write_dense(rut, np.where(rut > 0, 1e5, 0.0))
    rut32 = mp.dense("rut").astype(np.float64)                    # the stored (float32) values
    gv = np.array([x0, y0, cell, nx, ny, cell / 2, mx, my], float)
    return elev, soil_index, soil_scale, table, gv, mp, rut32


def test_node_soil_against_the_reference_on_a_random_terrain():
    rng = np.random.default_rng(1001)
    vp = VehicleParams()
    prm = pack_vehicle(vp)
    elev, sidx, sscale, table, gv, mp, rut = _terrain(rng)
    none = MultiPassState.zeros(rut.shape, capacity=1)
    # a second state, deeper than the first in half its nodes, shallower in the other half
    mp2 = MultiPassState.zeros(rut.shape, capacity=64)
    mp2.write_dense(np.where(rng.random(rut.shape) < 0.5, rut * rng.uniform(1.0, 2.0, rut.shape), 0.5 * rut))
    rut_both = np.maximum(rut, mp2.dense("rut").astype(np.float64))
    assert np.any(rut_both > rut) and np.any((rut_both == rut) & (rut > 0))
    dt = 1e-3
    b = vp.track_width
    seen = {"rigid": 0, "soil": 0, "rut": 0, "yld": 0, "interior": 0, "above": 0}
    for trial in range(24):
        side = trial % 2
        pr, st, wk, centres, radii, u = _track_case(rng, vp, prm, side)
        nodes = np.zeros((N_NODE_ROWS, N_NODES))
        track.track_nodes(pr, st, side, wk, nodes, np.zeros(N_OUT), 1e3)
        xz = np.stack([nodes[NR.x], nodes[NR.z]], axis=1).copy()
        normals = np.stack([wk[W.mx:W.mx + 4], wk[W.mz:W.mz + 4]], axis=1).copy()
        rot = Rotation.from_euler("ZYX", [rng.uniform(-math.pi, math.pi), rng.uniform(-0.08, 0.08),
                                          rng.uniform(-0.08, 0.08)])
        R = np.ascontiguousarray(rot.as_matrix())
        pos = np.array([rng.uniform(-1, 1), rng.uniform(-0.5, 0.5), -vp.ground_z + rng.uniform(-0.04, 0.02)])
        ys = (0.5 if side == 0 else -0.5) * vp.track_gauge
        # the previous substep's pressures [Pa] (the damping's rate); a third of the nodes bore none
        dprev = np.where(rng.random((2, N_NODES)) < 0.3, 0.0, rng.uniform(0.0, 1.5e5, (2, N_NODES)))
        st[ST.ps_prev:ST.ps_prev + 2 * N_NODES] = dprev.ravel()
        v_belt = float(rng.uniform(-6.0, 6.0))
        wk[W.v_belt + side] = v_belt
        # the hull's velocity (the ground's motion under the nodes carries the rut records) and the records;
        # every fourth trial fast enough that the carry moves a whole node spacing (f = 1)
        vel = rng.uniform(-8.0, 8.0, 3) * (30.0 if trial % 4 == 0 else 1.0)
        st[ST.vel:ST.vel + 3] = vel
        # yaw, pitch and roll rates: every node moves over the ground at its own velocity (a pivot turn in
        # every fifth trial: no hull speed at all)
        if trial % 5 == 0:
            vel[:] = 0.0
            st[ST.vel:ST.vel + 3] = 0.0
        omega = rng.uniform(-1.0, 1.0, 3) * np.array([0.5, 0.5, 2.0])
        st[ST.omega:ST.omega + 3] = omega
        # rut records: most nodes have one, some none (NO_RECORD: placed, or the memory replaced)
        u_rec = rng.random((2, N_NODES))
        carry = np.where(u_rec < 0.6, rng.uniform(0.0, 0.06, (2, N_NODES)), np.where(u_rec < 0.85, 0.0, NO_RECORD))
        st[ST.rut_carry:ST.rut_carry + 2 * N_NODES] = carry.ravel()
        # the ruts in the vehicle's own pool, in the terrain slot's shared pool, or split over both (the
        # kernel reads the larger of the two per node)
        own, shared, rut_ref = (mp, none, rut) if trial % 3 == 0 else (none, mp, rut) if trial % 3 == 1 else \
            (mp2, mp, rut_both)
        status = contact.node_soil(R, pos, st, side, ys, b, dt, nodes, wk, elev, sidx, sscale, table, gv,
                                   own.tile_map, own.rut, shared.tile_map, shared.rut)
        assert status == 0
        ref = naive.node_soil(R, pos, ys, xz, normals, elev.astype(np.float64), sidx, sscale, SOILS, rut_ref,
                              gv[0], gv[1], gv[2], b, dprev[side], dt, v_belt, rut_cell=gv[5], carry=carry[side],
                              vel=vel, omega=omega)
        for n, r in enumerate(ref):
            assert r is not None
            col = nodes[:, n]
            assert col[NR.soil] == r["soil"]
            for key in ("n_exp", "rigid", "damp", "coh", "tan_phi", "k_shear", "ps_prev"):
                _close(col[getattr(NR, key)], r[key], abs(r[key]) + 1e-300)
            _close(col[NR.k_eq], r["k_eq"], r["k_eq"])     # the same float32 scale times the same modulus
            if not r["rigid"]:
                _close(col[NR.k_u], r["k_u"], r["k_u"])
            _close(col[NR.delta], r["delta"], 1.0)                   # |h|, |z| ~ 1 m
            _close(col[NR.rut], r["rut"], 0.1)
            _close(col[NR.rut_cr], r["rut_cr"], 0.1)
            seen["carried"] = seen.get("carried", 0) + (r["rut_cr"] > 0 and r["rut"] == r["rut_cr"]
                                                        and r["delta"] > 0)
            # the record kept although the grid reads deeper there (the soil was under the track)
            wpt = pos + R @ np.array([xz[n][0], ys, xz[n][1]])
            g_here = naive.bilinear_at(rut_ref, gv[0], gv[1], gv[5], wpt[0], wpt[1])
            seen["held"] = seen.get("held", 0) + (r["delta"] > 0 and not r["rigid"] and g_here > r["rut"] + 1e-6)
            seen["grid"] = seen.get("grid", 0) + (r["delta"] > 0 and not r["rigid"] and r["rut"] > r["rut_cr"] + 1e-6)
            if r["rigid"]:
                _close(col[[NR.gnx, NR.gny, NR.gnz]], [r["gnx"], r["gny"], r["gnz"]], 1.0, rtol=1e-11)
            if "ddu" in r:
                _close(col[NR.ddu], r["ddu"], 1.0, rtol=1e-11)     # gradient: node values / cell, cell 0.1
            # pressure: delta is the difference of two ~1 m numbers (abs rounding ~2e-16 m)
            p_scale = abs(r["p"]) + (abs(r["dpdd"]) + r["damp"] / dt) * 1e-4
            _close(col[NR.p], r["p"], p_scale)
            _close(col[NR.ps], r["ps"], abs(r["ps"]) + abs(r["dpdd"]) * 1e-4)
            _close(col[NR.pl], r["pl"], abs(r["ps"]) + abs(r["dpdd"]) * 1e-4)
            assert col[NR.yld] == r["yld"]
            seen["rigid"] += r["rigid"] > 0 and r["p"] > 0
            seen["soil"] += (not r["rigid"]) and r["p"] > 0
            seen["rut"] += r["rut"] > 0
            seen["yld"] += r["yld"] > 0
            seen["interior"] += "ddu" in r
            seen["above"] += r["delta"] < 0
    assert all(v > 10 for v in seen.values()), seen


def test_node_soil_keq_is_kc_over_b_plus_kphi_times_the_node_scale():
    """One soil everywhere, one scale: k_eq = (k_c / b + k_phi) * scale, the Bekker modulus of a plate of the
    track's width; at a flat surface the sinkage is exactly ground height - node z."""
    vp = VehicleParams()
    prm = pack_vehicle(vp)
    sp = SOILS[0]
    nx = ny = 101
    elev = np.full((nx, ny), 0.25, np.float32)
    sidx = np.zeros((nx, ny), np.int8)
    sscale = np.full((nx, ny), 1.25, np.float32)
    table = np.zeros((8, len(pack_soil(sp))))
    table[0] = pack_soil(sp)
    gv = np.array([-5.0, -5.0, 0.1, nx, ny, 0.1, nx, ny])
    mp = MultiPassState.zeros((nx, ny))
    st, _, wk, _ = _arrays()
    c0 = naive.static_wheel_centres(vp)
    wk[W.cx:W.cx + 5] = c0[:, 0]
    wk[W.cz:W.cz + 5] = c0[:, 1]
    nodes = np.zeros((N_NODE_ROWS, N_NODES))
    track.track_nodes(prm, st, 0, wk, nodes, np.zeros(N_OUT), 1e3)
    R = np.eye(3)
    pos = np.array([0.0, 0.0, 0.25 - vp.ground_z - 0.02])          # bottom run 2 cm deep
    contact.node_soil(R, pos, st, 0, 0.8, vp.track_width, 1e-3, nodes, wk, elev, sidx, sscale, table, gv,
                      mp.tile_map, mp.rut, *no_shared_tiles(mp.tile_map.shape)[:2])
    keq = (sp.k_c / vp.track_width + sp.k_phi) * 1.25
    assert np.allclose(nodes[NR.k_eq], keq, rtol=1e-15)
    assert np.allclose(nodes[NR.delta, 5:26], 0.02, atol=1e-15)
    assert np.allclose(nodes[NR.delta], 0.25 - (pos[2] + nodes[NR.z]), atol=1e-15)


def test_node_soil_off_the_map_is_flagged_and_carries_no_pressure():
    rng = np.random.default_rng(1002)
    vp = VehicleParams()
    prm = pack_vehicle(vp)
    elev, sidx, sscale, table, gv, mp, _ = _terrain(rng, nx=21, ny=21)
    pr, st, wk, *_ = _track_case(rng, vp, prm, 0)
    nodes = np.zeros((N_NODE_ROWS, N_NODES))
    track.track_nodes(pr, st, 0, wk, nodes, np.zeros(N_OUT), 1e3)
    pos = np.array([gv[0] + 0.3, gv[1] + 1.0, 0.85])      # the front of the vehicle on the map, the rear off it
    status = contact.node_soil(np.eye(3), pos, st, 0, 0.0, vp.track_width, 1e-3, nodes, wk, elev, sidx,
                               sscale, table, gv, mp.tile_map, mp.rut, *no_shared_tiles(mp.tile_map.shape)[:2])
    wx = pos[0] + nodes[NR.x]
    off = wx < gv[0]
    assert status == 2 and off.any() and (~off).any()
    assert np.all(nodes[NR.soil, off] == -1.0) and np.all(nodes[NR.p, off] == 0.0)
    assert np.all(nodes[NR.soil, ~off] >= 0.0)


def test_bearing_fractions_against_the_exact_mean_of_the_reload_line():
    rng = np.random.default_rng(1101)
    seen_partial = seen_gap = seen_shoe = 0
    for trial in range(300):
        nodes = np.zeros((N_NODE_ROWS, N_NODES))
        nodes[NR.delta] = rng.uniform(-0.01, 0.05, N_NODES)
        p = rng.uniform(-1e4, 2e5, N_NODES)
        p[rng.random(N_NODES) < 0.2] = 0.0
        nodes[NR.ps] = p                                             # the unloading reads the static pressure
        nodes[NR.p] = p * rng.uniform(0.5, 1.5, N_NODES)             # not the damped one
        nodes[NR.k_u] = 10 ** rng.uniform(6, 8, N_NODES)
        nodes[NR.rigid] = (rng.random(N_NODES) < 0.15).astype(float)
        nodes[NR.w_front] = nodes[NR.w_rear] = -7.0                  # overwritten everywhere
        vfw = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.0, 3.0))
        beta = float(rng.choice([0.0, 1.0, rng.uniform(0, 1)]))
        shoe_half = float(rng.choice([0.0, 0.03, 0.05]))
        nodes[NR.hf] = rng.uniform(0.0, 0.06, N_NODES)
        nodes[NR.hr] = rng.uniform(0.0, 0.06, N_NODES)
        before = nodes.copy()
        contact.bearing_fractions(nodes, vfw, beta, shoe_half)
        for n in range(N_NODES):
            down = n + 1 if vfw >= 0 else n - 1
            if 0 <= down < N_NODES:
                w = naive.bearing_fraction(p[n], before[NR.delta, n], before[NR.delta, down], before[NR.k_u, n],
                                           before[NR.rigid, n] > 0.5, beta)
                if 5 <= n <= 25 and n % 5 == 0 and w < 1.0:
                    # a wheel vertex: its downstream half is its flat shoe for the first shoe_half
                    h = before[NR.hr, n] if vfw >= 0 else before[NR.hf, n]
                    flat = min(shoe_half, h)
                    w = (flat + (h - flat) * w) / h if h > 0 else w
                    seen_shoe += shoe_half > 0
            else:
                w = 1.0
            want_front, want_rear = (1.0, w) if vfw >= 0 else (w, 1.0)
            _close([nodes[NR.w_front, n], nodes[NR.w_rear, n]], [want_front, want_rear], 1.0)
            if 0.0 < w < 1.0:
                D = 0.5 * (before[NR.delta, n] - before[NR.delta, down])
                seen_partial += 1
                seen_gap += D > p[n] / before[NR.k_u, n]
        others = [r for r in range(N_NODE_ROWS) if r not in (NR.w_front, NR.w_rear)]
        assert np.array_equal(nodes[others], before[others])
    assert seen_partial > 100 and seen_gap > 30 and seen_shoe > 10
