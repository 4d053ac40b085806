"""Drive, steering and the path-following driver."""
import math

import numpy as np
import pytest

from tracked_env.sim.simulator import Simulator
from tracked_env.sim import layout as L
from tracked_env.sim.driver import PathFollower
from terrains import Terrain


def _yaw(sim):
    return float(sim.get("euler")[2])


def test_speed_driver_reaches_the_target_on_soil_and_pavement():
    for soil in ("rigid", "sandy_loam"):
        sim = Simulator(Terrain.flat(soil, length_m=80))
        sim.place(x=5.0)
        sim.command(speed=4.0)
        sim.step(n_substeps=6000)
        assert sim.get("forward_speed")[0] == pytest.approx(4.0, rel=0.1)


def test_engine_map_limits_the_drive():
    """Mode 1 (engine map) accelerates no faster than the speed PI with the map's torque bound."""
    runs = {}
    for mode in (L.MODE_SPEED_PI, L.MODE_ENGINE):
        sim = Simulator(Terrain.flat("rigid", length_m=80))
        sim.place(x=5.0)
        sim.command(speed=10.0, mode=mode)
        sim.step(n_substeps=2000)
        runs[mode] = (sim.get("forward_speed")[0], np.abs(sim.get("drive_torque")).max())
    assert 0 < runs[L.MODE_ENGINE][0] < runs[L.MODE_SPEED_PI][0]
    assert runs[L.MODE_ENGINE][1] <= 0.5 * 0.85 * 40.0 * 320.0 + 1e-6


def test_full_acceleration_does_not_flip_the_vehicle():
    sim = Simulator(Terrain.flat("rigid", length_m=150), dt=1e-3)     # 8 s of the 150 m at 1 ms
    sim.place(x=5.0)
    sim.command(speed=15.0)
    for _ in range(80):
        sim.step(n_substeps=100)
        assert abs(sim.get("euler")[1]) < 0.35      # squat of a soft 1.2 Hz suspension at 0.5 g, no flip
    assert sim.get("forward_speed")[0] > 10.0


def test_skid_steer_turns_on_the_spot_and_yaws_left_for_positive_rate():
    sim = Simulator(Terrain.flat("rigid", length_m=30))
    sim.place(x=10.0)
    sim.command(speed=0.0, yaw_rate=0.5)
    sim.step(n_substeps=3000)
    assert _yaw(sim) > 0.3
    assert np.hypot(*(sim.get("pos")[:2] - [10.0, 0.0])) < 0.5
    assert not sim.status()["diverged"]


def test_pure_pursuit_follows_a_circle():
    R = 12.0
    th = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    path = np.stack([30 + R * np.sin(th), R - R * np.cos(th)], axis=1)   # starts at (30, 0) heading +x
    t = Terrain.flat("rigid", length_m=70, width_m=60)
    sim = Simulator(t)
    sim.place(x=30.0, y=0.0, speed=3.0)
    pf = PathFollower(path, lookahead_m=3.0, closed=True)
    err = []
    for k in range(1500):                       # 15 s at a 100 Hz control rate: more than a lap
        x, y = sim.get("pos")[:2]
        w = pf.yaw_rate(x, y, _yaw(sim), sim.get("forward_speed")[0])
        sim.command(speed=3.0, yaw_rate=w)
        sim.step(n_substeps=10)
        if k > 300:
            err.append(abs(math.hypot(x - 30.0, y - R) - R))
    assert not sim.status()["diverged"]
    assert np.mean(err) < 0.5 and np.max(err) < 1.5


def test_path_follower_bad_input():
    with pytest.raises(ValueError, match="shape"):
        PathFollower(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="lookahead"):
        PathFollower(np.zeros((3, 2)) + [[0, 0], [1, 0], [2, 0]], lookahead_m=0.0)
