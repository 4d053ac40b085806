"""Bitwise trajectory digests: a refactor that claims to change no result must leave these unchanged.

Each case rolls out the env (a single env through ``gymnasium.make`` and a 64-vehicle vector env through
``gymnasium.make_vec``) on one preset with observation noise, pseudo-random actions, ruts kept across some
resets and autoresets, and hashes (SHA-256) every observation, reward, reward term and flag, and at the end
the simulator's full state, outputs and multi-pass pools.

The digests were recorded before the restructure of issue 11 (commit e577b7a) and kept bitwise through it;
issue 12 (the converged track and contact, dt = 2 ms) changed the physics on purpose and re-recorded them,
on this machine kind (x86_64, numpy 2.4, numba 0.68).  They pin behaviour, not physics: an issue that changes the physics on
purpose re-records them (``python tests/test_bitwise.py`` prints the current values) and says so.
"""
from __future__ import annotations

import hashlib
import sys

import numpy as np
import pytest

PRESETS = ("rigid_rough", "sandy_loam", "driving_area", "snow")

EXPECTED = {
    "single/rigid_rough": "6d9b12e887cdcc198a4bd9d24f29035cccdb1b07c4645508aa4d78fe91be1105",
    "single/sandy_loam": "9790430f2a2e54477ad1718f559a2c3be367512fa2154c4bf8a39202e9def28d",
    "single/driving_area": "de9ab854830a5f9356eae753081bddaa66d34087d2f0bfc884fe47f1f49dc175",
    "single/snow": "52771d22b9b65bcf0c5ccbba65b77bacdef3525a56649c71861d2d6188606549",
    "vector/rigid_rough": "4a3f0d1dd6bfba47eb4314081327549bf7d64db05a2a16a22d396d3ed7de655c",
    "vector/sandy_loam": "693b8daa052d67a156ad28648a4e0379373b681ee19062426eead3a365fa12e1",
    "vector/driving_area": "037c32c5da5110cf93ff17227435191c1471844dfd774d10843bca471258468f",
    "vector/snow": "07e008f4a5a78751c39e00973e303e6ccbe39b55a63ebc459c419a709e62fe11",
    "simulator/sandy_loam": "c59d7fbae4702c08734edf349998a0de4d104d63df8ed97cc16cba07d1aeeb24",
    "simulator/rigid_obstacles": "1993227f11361d7f63847f7e66de8e14e476f63ed2e1c57a5ebcfecc2aa83d6b",
}


def _feed(h, *arrays) -> None:
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(str(a.dtype).encode())
        h.update(a.tobytes())


def _feed_sim(h, sim) -> None:
    n = int(sim.tcount.max()) if sim.tcount.size else 0
    _feed(h, sim.state, sim.out, sim.tmap, sim.tcount, sim.trut[:, :n], sim.tpmax[:, :n])


def single_digest(preset: str, n_steps: int = 120) -> str:
    import gymnasium as gym

    import tracked_env  # noqa: F401

    env = gym.make("TrackedVehicle-v0", terrain=preset, episode_seconds=1.0, obs_noise=0.02,
                   terrain_seed=3, preview=True, previous_action=True)
    rng = np.random.default_rng(11)
    h = hashlib.sha256()
    obs, info = env.reset(seed=5)
    _feed(h, obs)
    n_resets = 0
    for t in range(n_steps):
        a = rng.uniform(-1.2, 1.2, 8)
        obs, r, term, trunc, info = env.step(a)
        _feed(h, obs, np.float64(r), np.array([term, trunc]),
              np.array([info["reward_terms"][k] for k in sorted(info["reward_terms"])]))
        if term or trunc:
            n_resets += 1
            obs, info = env.reset(options={"keep_ruts": n_resets % 2 == 1})
            _feed(h, obs)
    _feed_sim(h, env.unwrapped.sim)
    env.close()
    return h.hexdigest()


def vector_digest(preset: str, n_steps: int = 70) -> str:
    import gymnasium as gym

    import tracked_env  # noqa: F401

    env = gym.make_vec("TrackedVehicle-v0", num_envs=64, terrain=preset, episode_seconds=0.6, obs_noise=0.02,
                       terrain_seed=4, n_terrains=4, preview=True)
    rng = np.random.default_rng(12)
    h = hashlib.sha256()
    obs, info = env.reset(seed=7)
    _feed(h, obs)
    for t in range(n_steps):
        a = rng.uniform(-1.2, 1.2, (64, 8))
        obs, r, term, trunc, info = env.step(a)
        _feed(h, obs, r, term, trunc, *[info["reward_terms"][k] for k in sorted(info["reward_terms"])])
    _feed_sim(h, env.unwrapped.batch.sim)
    env.close()
    return h.hexdigest()


def simulator_digest(preset: str) -> str:
    """The driver modes the env does not use (engine map, prescribed and free sprockets, dynamometer, crane),
    on three vehicles with different parameters, through ``Simulator`` directly.  Actuator commands are
    eighths of each vehicle's force limit (some beyond it): exact in newtons and as fractions of the limit."""
    from terrains import make
    from tracked_env.params import VehicleParams
    from tracked_env.sim.simulator import Simulator

    terrain = make(preset, np.random.default_rng(21))
    vps = [VehicleParams(), VehicleParams().replace(actuator_force_max=3000.0),
           VehicleParams().replace(actuator_bandwidth=5.0)]
    sim = Simulator(terrain, vps, n_envs=3, dt=1e-3)
    x0, x1, y0, y1 = terrain.bounds
    for e in range(3):
        sim.place(e, x=x0 + 6.0 + 2.0 * e, y=0.5 * (y0 + y1), speed=2.0 * e)
    h = hashlib.sha256()
    rng = np.random.default_rng(22)
    for mode, hold, lift in ((0, False, 0.0), (1, False, 0.0), (2, False, 0.0), (3, False, 0.0), (0, True, 0.0),
                             (3, False, 20000.0)):
        for e in range(3):
            sim.command(e, speed=3.0, yaw_rate=0.1 * (e - 1), mode=mode, hold=hold, sprocket_speed=8.0,
                        lift=lift, actuators=vps[e].actuator_force_max * rng.integers(-12, 13, 8) / 8.0)
        for _ in range(10):
            _feed(h, sim.step(n_substeps=20))
    _feed_sim(h, sim)
    return h.hexdigest()


CASES = [("single", p) for p in PRESETS] + [("vector", p) for p in PRESETS] + [("simulator", "sandy_loam"),
                                                                             ("simulator", "rigid_obstacles")]


def digest(kind: str, preset: str) -> str:
    return {"single": single_digest, "vector": vector_digest, "simulator": simulator_digest}[kind](preset)


@pytest.mark.parametrize("kind,preset", CASES)
def test_rollout_bitwise(kind, preset):
    assert digest(kind, preset) == EXPECTED[f"{kind}/{preset}"]


if __name__ == "__main__":
    from pathlib import Path
    sys.path[0] = str(Path(__file__).resolve().parents[1])     # the repo, not tests/ (tests/terrains)
    for kind, preset in CASES:
        print(f'    "{kind}/{preset}": "{digest(kind, preset)}",', flush=True)
    sys.exit(0)
