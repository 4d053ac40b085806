"""Extreme but valid conditions: the simulator stays finite and physical (no energy gain, no wheel through
rigid ground, the vehicle bogs down in very soft soil, drives backwards, turns on the spot)."""
import math

import numpy as np
import pytest

from terrains import Terrain
from tracked_env.params import SoilParams, VehicleParams
from tracked_env.sim.simulator import Simulator
from tracked_env.sim import layout as L

VP = VehicleParams()


def _run(sim, seconds, every=0.01):
    """Step and record (t, state row, out row) every ``every`` s; asserts finite and not diverged."""
    rec = []
    for k in range(int(round(seconds / every))):
        sim.step(n_substeps=int(round(every / sim.dt)))
        assert np.all(np.isfinite(sim.state)) and np.all(np.isfinite(sim.out))
        assert not sim.status()["diverged"], f"diverged at {k * every:.2f} s"
        rec.append((sim.state[0].copy(), sim.out[0].copy()))
    return rec


def _side_slope(slope_deg, length=70.0, width=16.0, soil="rigid"):
    """Flat up to x = 12 m, then a lateral slope growing to ``slope_deg`` by x = 30 m, constant after."""
    t = Terrain.flat(soil, length_m=length, width_m=width)
    x = t.origin[0] + t.cell_m * np.arange(t.shape[0])
    y = t.origin[1] + t.cell_m * np.arange(t.shape[1])
    ramp = np.clip((x - 12.0) / 18.0, 0.0, 1.0)
    elev = np.tan(math.radians(slope_deg) * ramp)[:, None] * y[None, :]
    return Terrain(elev, t.cell_m, [soil], origin=t.origin, name="side_slope")


def test_drop_from_one_metre_lands_bounces_lower_and_comes_to_rest():
    sim = Simulator(Terrain.flat("rigid", length_m=30))
    sim.place(x=5.0, drop=1.0)
    sim.command(speed=0.0)
    z0 = sim.state[0, L.ST.pos + 2]
    # 6 s: the landing excites the pitch mode (about 1 Hz, damping ratio about 0.12 with the converged track
    # solver; 0.33 before, when the unconverged span solve added damping), which decays by 5 s
    rec = _run(sim, 6.0)
    z = np.array([s[L.ST.pos + 2] for s, _ in rec])
    z_static = sim.state[0, L.ST.pos + 2]
    assert z_static < z0 - 0.9                                   # it fell the metre
    i_land = int(np.argmax(z < z_static + 0.05))
    assert z[i_land:].max() < z0 - 0.5                           # any bounce stays far below the drop height
    vz = np.array([s[L.ST.vel + 2] for s, _ in rec])
    assert abs(vz[-20:]).max() < 0.05                            # at rest again
    # no wheel through the pavement: the track pads (a stiff penalty) compress by centimetres at the 1 m
    # impact and by millimetres at rest
    sink = np.array([o[L.OUT["sinkage_max"]] for _, o in rec])
    assert sink.max() < 0.06 and sink[-20:].max() < 0.005


def test_free_heave_oscillation_loses_energy():
    """After a push the hull's heave amplitude decays peak by peak (dampers, no energy gain)."""
    sim = Simulator(Terrain.flat("rigid", length_m=30))
    sim.place(x=5.0)
    sim.command(speed=0.0)
    _run(sim, 1.5)
    z_rest = sim.state[0, L.ST.pos + 2]
    sim.command(speed=0.0, lift=2.0e4)                          # a 20 kN push for 0.2 s
    _run(sim, 0.2)
    sim.command(speed=0.0)
    rec = _run(sim, 3.0, every=0.005)
    dz = np.array([s[L.ST.pos + 2] for s, _ in rec]) - z_rest
    env = [abs(dz[k:k + 100]).max() for k in range(0, len(dz), 100)]      # envelope per 0.5 s
    assert env[0] > 5e-3
    # non-increasing up to 1 % of the first swing (mm-level track and pad chatter at the end)
    assert all(b <= a * 1.05 + 0.01 * env[0] for a, b in zip(env, env[1:])), env
    assert env[-1] < 0.2 * env[0]


@pytest.mark.parametrize("slope_deg", [20.0, 30.0])
def test_steep_side_slope(slope_deg):
    sim = Simulator(_side_slope(slope_deg))
    sim.place(x=5.0, y=0.0, speed=3.0)
    sim.command(speed=3.0)
    rec = _run(sim, 13.0)
    x = np.array([s[L.ST.pos] for s, _ in rec])
    roll = np.array([o[L.OT.euler] for _, o in rec])
    on_slope = x > 34.0
    assert on_slope.sum() > 50
    # lies on the slope, rolled a few degrees further by the softer downhill suspension (load transfer)
    r = abs(roll[on_slope]).mean()
    assert math.radians(slope_deg - 1) < r < math.radians(slope_deg + 6), math.degrees(r)
    sink = np.array([o[L.OUT["sinkage_max"]] for _, o in rec])
    assert sink.max() < 0.03                                       # no track through the pavement


def test_full_actuator_force_against_the_stops():
    sim = Simulator(Terrain.flat("rigid", length_m=30))
    sim.place(x=5.0)
    f = VP.actuator_force_max
    strokes = []
    for sign in (1, -1, 1, -1, 1, -1):
        sim.command(speed=0.0, actuators=[sign * f] * 8)
        rec = _run(sim, 0.6)
        strokes += [o[L.OT.stroke:L.OT.stroke + 8] for _, o in rec]
    s = np.array(strokes)
    assert s.max() < VP.bump_travel + 0.05 and s.min() > -VP.rebound_travel - 0.05   # the stops hold
    assert sim.out[0, L.OT.stop_impulse] >= 0


def test_very_soft_soil_the_vehicle_bogs_down_but_stays_finite():
    # Bekker's uniform-pressure sinkage of this mud is 0.42 m (k_phi = 1e5 Pa/m, n = 1); a softer one
    # (2e4: 2.1 m) buries the hull, which the model has no contact for (the vehicle digs itself in until
    # the divergence flag ends the run); it stayed up only while the soil damping resisted virgin sinking
    mud = SoilParams(name="very_soft_mud", n=1.0, k_c=0.0, k_phi=1.0e5, c=500.0, phi=math.radians(5), K=0.05)
    sim = Simulator(Terrain.flat(mud, length_m=40))
    sim.place(x=5.0)
    sim.command(speed=3.0)
    rec = _run(sim, 6.0)
    sink = np.array([o[L.OUT["sinkage_mean"]].mean() for _, o in rec])
    v = np.array([o[L.OT.forward_speed] for _, o in rec])
    assert sink[-1] > 0.2                                        # deep ruts: the hull ends up near the mud
    assert abs(v[-100:]).mean() < 1.5                            # bogged down: far below the 3 m/s command
    assert sim.state[0, L.ST.pos + 2] > -2.0                      # sinks, but not through the world


def test_rigid_pavement_from_standstill_to_top_speed_and_reversing():
    sim = Simulator(Terrain.flat("rigid", length_m=400, width_m=8))
    sim.place(x=5.0)
    sim.command(speed=0.0)
    rec = _run(sim, 1.0)
    assert abs(rec[-1][1][L.OT.forward_speed]) < 0.05                       # standing still at speed 0
    sim.command(speed=20.0, mode=L.MODE_ENGINE)                  # the engine map limits the top speed
    rec = _run(sim, 25.0, every=0.05)
    v = np.array([o[L.OT.forward_speed] for _, o in rec])
    top = VP.engine_speed[-1] / VP.gear_ratios[-1] * VP.sprocket_radius
    assert 5.0 < v.max() <= top * 1.05
    sim2 = Simulator(Terrain.flat("rigid", length_m=60, width_m=8), )
    sim2.place(x=40.0)
    sim2.command(speed=-3.0)
    rec = _run(sim2, 6.0)
    assert abs(rec[-1][1][L.OT.forward_speed] + 3.0) < 0.3                  # reverses at the commanded speed
    assert sim2.state[0, L.ST.pos] < 40.0 - 10.0


def test_turning_on_the_spot():
    sim = Simulator(Terrain.flat("rigid", length_m=30, width_m=20))
    sim.place(x=5.0)
    sim.command(speed=0.0, yaw_rate=0.5)
    yaw0 = 0.0
    rec = _run(sim, 4.0)
    yaw = np.unwrap(np.array([o[L.OT.euler + 2] for _, o in rec]))
    assert 0.8 < yaw[-1] - yaw0 < 2.5                             # turned (skid-steer, some slip)
    xy = np.array([s[L.ST.pos:L.ST.pos + 2] for s, _ in rec])
    assert np.hypot(*(xy[-1] - xy[0])) < 1.0                      # on the spot
