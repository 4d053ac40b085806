"""Commands reach the kernel only through the simulator's validated entry, and the kernel scales the actuator
commands by each vehicle's own packed force limit (domain randomisation of the limit works per vehicle)."""
import math

import gymnasium as gym
import numpy as np
import pytest

import tracked_env  # noqa: F401
from terrains import Terrain
from tracked_env.observation import OBS
from tracked_env.params import PA, VehicleParams
from tracked_env.sim.layout import CMD, ST
from tracked_env.sim.simulator import Simulator


def test_the_kernel_commands_are_read_only_outside_step():
    sim = Simulator(Terrain.flat("rigid", length_m=20))
    with pytest.raises(ValueError):
        sim.cmd[0, CMD.at.speed] = 3.0          # no aliasing into the kernel's buffer
    cmd = np.zeros(sim.cmd.shape)
    cmd[0, CMD.at.speed] = 3.0
    sim.place(x=5.0)
    sim.step(cmd, 1)
    assert sim.cmd[0, CMD.at.speed] == 3.0
    cmd[0, CMD.at.mode] = 7
    with pytest.raises(ValueError, match="mode"):
        sim.step(cmd, 1)


def test_command_stores_newtons_as_fractions_of_the_vehicle_limit():
    vp = VehicleParams().replace(actuator_force_max=4000.0)
    sim = Simulator(Terrain.flat("rigid", length_m=20), vp)
    sim.command(actuators=np.full(8, 1000.0))
    np.testing.assert_array_equal(sim.cmd[0, CMD["act"]], np.full(8, 0.25))
    with pytest.raises(ValueError, match="shape"):
        sim.command(actuators=np.zeros(7))


def test_each_vehicle_scales_by_its_own_limit_and_the_lag_is_first_order():
    limits = (5000.0, 2000.0, 800.0)
    vps = [VehicleParams().replace(actuator_force_max=f, actuator_bandwidth=10.0) for f in limits]
    sim = Simulator(Terrain.flat("rigid", length_m=30), vps, n_envs=3)
    for e in range(3):
        sim.place(e, x=8.0)
    cmd = np.zeros((3, CMD.size))
    cmd[:, CMD["act"]] = np.array([0.5, -0.25, 1.7])[:, None]       # 1.7: saturates at the limit
    t = 0.05
    sim.step(cmd, int(round(t / sim.dt)))
    lag = 1.0 - math.exp(-t * 2 * math.pi * 10.0)           # first order, corner 10 Hz, from zero force
    for e, (f, a) in enumerate(zip(limits, (0.5, -0.25, 1.0))):
        np.testing.assert_allclose(sim.state[e, ST.act_force:ST.act_force + 8], a * f * lag, rtol=1e-9)


def test_set_vehicle_repacks_one_vehicle_and_the_observation_uses_its_limit():
    env = gym.make_vec("TrackedVehicle-v0", num_envs=2, terrain="flat_rigid", episode_seconds=5.0)
    env.reset(seed=0)
    sim = env.unwrapped.batch.sim
    sim.set_vehicle(1, VehicleParams().replace(actuator_force_max=2000.0))
    assert sim.params[0, PA.f_act_max] == VehicleParams().actuator_force_max
    assert sim.params[1, PA.f_act_max] == 2000.0
    for _ in range(25):
        obs, *_ = env.step(np.full((2, 8), 0.5, np.float32))
    f = sim.state[:, ST.act_force:ST.act_force + 8]
    np.testing.assert_allclose(f[1] / f[0], 2000.0 / VehicleParams().actuator_force_max, rtol=1e-6)
    # both observe the same fraction of their own limit
    np.testing.assert_allclose(obs[0, OBS["actuator_force"]], obs[1, OBS["actuator_force"]], rtol=1e-5)
    with pytest.raises(ValueError, match="env"):
        sim.set_vehicle(2, VehicleParams())
    with pytest.raises(ValueError, match="VehicleParams"):
        sim.set_vehicle(0, {"mass": 1.0})
    env.close()
