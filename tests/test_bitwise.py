"""Bitwise trajectory digests: a refactor that claims to change no result must leave these unchanged.

Each case rolls out the env (a single env through ``gymnasium.make`` and a 64-vehicle vector env through
``gymnasium.make_vec``) on one preset with observation noise, pseudo-random actions, ruts kept across some
resets and autoresets, and hashes (SHA-256) every observation, reward, reward term and flag, and at the end
the simulator's full state, outputs and multi-pass pools.

The digests were recorded before the restructure of issue 11 (commit e577b7a) and kept bitwise through it;
issue 12 (the converged track and contact, dt = 2 ms) and issue 13 (the ride calibration, Wong's soil
memory, the 2.12 m contact, the stiffer first bar) and issue 14 (the carried rut, the multi-pass write along each node's path, the soil memory's own grid (default: the
elevation grid); the state vector gained ``rut_carry``; then each node's own ground velocity for the carry
and the write, the record kept where the soil was under the track (NO_RECORD elsewhere, also on pavement:
the rigid digests changed too), the footprint write at rest, the rut's exit write and the sideways record write) changed the physics on purpose and
re-recorded them, on this machine kind (x86_64, numpy 2.4, numba 0.68).  They pin behaviour, not physics: an issue that changes the physics on
purpose re-records them (``python tests/test_bitwise.py`` prints the current values) and says so.

Issue 14 made the lookup tables the default soil functions (``soil_functions="lut"``, tracked_env/sim/lut.py):
the digests below are those of the exact (libm) path, which every case here selects explicitly, so they stay
the recorded ones; ``python tests/test_bitwise.py --lut`` prints the digests of the default (table) path.
Issue 14 (item 7) shares a terrain's old ruts read-only between the vehicles on it instead of copying them
into every vehicle's pool; the pools are hashed as ``Simulator.merged_pools`` lays them out (one pool per
vehicle holding both, the former layout), so the recorded digests stand unchanged.
"""
from __future__ import annotations

import hashlib
import sys

SOIL_FUNCTIONS = "exact"      # the path the digests pin (``--lut`` on the command line: the default path)

import numpy as np
import pytest

PRESETS = ("rigid_rough", "sandy_loam", "driving_area", "snow")

EXPECTED = {
    "single/rigid_rough": "de6feab30b714d2bb910436d42fc692aae96ec8f02d76590ac8c722f4b4e4241",
    "single/sandy_loam": "33b3728300d98f61d3b03d34a1d03f34a7f7573b32711dc6887e0d2620687456",
    "single/driving_area": "c7f34a1ab46f54ec03dcb2f0d4471c13c7ce8bafcf14ccb52ea2f04e4a047faa",
    "single/snow": "6fb6ee268e94006cd564421e8ea826cd99b43e17bbecac429c0350f1bbaa49fc",
    "vector/rigid_rough": "c35e0acd14e9342ca6eb2269364b1e994b1e4899d67d1214c0d76990389bacd9",
    "vector/sandy_loam": "54fad4e90d002742fc67df55abbc42e8822960ddc87ff6be3122c1593517286a",
    "vector/driving_area": "ee27f9a9e1102bc2c5f0222b3149d1d7f0cd32f28a4fdb1b7759631f9ada95c8",
    "vector/snow": "f5d01a1441ada3630ed5e5096069fe437f1d987978bd4c7680e1f8f83f9be903",
    "simulator/sandy_loam": "5a29ef873bdb835b43dd8eacb2d940a24a1c1fd21e6de38c8cb4fd24e5e0f64c",
    "simulator/rigid_obstacles": "3609dffa7dac645d5d065af4f5e1f6ff35f63f83b41406c996c1da6ebf2c1376",
}


def _feed(h, *arrays) -> None:
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(str(a.dtype).encode())
        h.update(a.tobytes())


def _feed_sim(h, sim) -> None:
    # the multi-pass state as one pool per vehicle holding its terrain's old ruts and its own tiles (the
    # layout before the bank shared the old ruts: the same bytes as then)
    tmap, tcount, trut, tshear = sim.merged_pools()
    _feed(h, sim.state, sim.out, tmap, tcount, trut, tshear)


def single_digest(preset: str, n_steps: int = 120) -> str:
    import gymnasium as gym

    import tracked_env  # noqa: F401

    env = gym.make("TrackedVehicle-v0", terrain=preset, episode_seconds=1.0, obs_noise=0.02,
                   terrain_seed=3, preview=True, previous_action=True, soil_functions=SOIL_FUNCTIONS)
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
                       terrain_seed=4, n_terrains=4, preview=True, soil_functions=SOIL_FUNCTIONS)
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
    sim = Simulator(terrain, vps, n_envs=3, dt=1e-3, soil_functions=SOIL_FUNCTIONS)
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
    if "--lut" in sys.argv[1:]:
        SOIL_FUNCTIONS = "lut"
    print(f"# soil_functions = {SOIL_FUNCTIONS!r}")
    for kind, preset in CASES:
        d = digest(kind, preset)
        same = "unchanged" if d == EXPECTED[f"{kind}/{preset}"] else "CHANGED"
        print(f'    "{kind}/{preset}": "{d}",  # {same}', flush=True)
    sys.exit(0)
