"""Vector envs: the batch of N is N single envs (bitwise), autoreset modes, seeding, SB3's VecEnv contract."""
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import terrains
import tracked_env  # noqa: F401  (registers the env)
from tracked_env.env import TrackedVehicleEnv
from tracked_env.vector import TrackedVectorEnv
from tracked_env.wrappers import EpisodeMetrics


def _vec(n, **kw):
    kw.setdefault("terrain", "sandy_loam")
    return gym.make_vec("TrackedVehicle-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)


def _actions(rng, n, steps):
    return rng.uniform(-1.0, 1.0, (steps, n, 8)).astype(np.float32)


def test_make_vec_uses_the_vector_entry_point_and_declares_its_autoreset_mode():
    envs = _vec(3, episode_seconds=1.0)
    assert isinstance(envs, TrackedVectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.observation_space.shape == (3, 37) and envs.action_space.shape == (3, 8)
    assert envs.single_observation_space.shape == (37,)
    o, info = envs.reset(seed=0)
    assert o.shape == (3, 37) and o.dtype == np.float32 and envs.observation_space.contains(o)
    same = _vec(3, episode_seconds=1.0, autoreset_mode="same_step")
    assert same.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    with pytest.raises(ValueError, match="autoreset_mode"):
        _vec(2, autoreset_mode="sometimes")


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_sub_env_i_is_the_single_env_seeded_seed_plus_i_across_autoresets(mode):
    """Same terrain draws, same noise, same kernels: bitwise equal observations and rewards, also after the
    vector env reset a sub-env by itself."""
    n, steps, seed = 3, 70, 11
    kw = dict(terrain="sandy_loam", episode_seconds=0.6, obs_noise=0.05, previous_action=True)
    envs = _vec(n, autoreset_mode=mode, **kw)
    singles = [TrackedVehicleEnv(**kw) for _ in range(n)]
    acts = _actions(np.random.default_rng(0), n, steps)
    o, _ = envs.reset(seed=seed)
    so = [s.reset(seed=seed + i)[0] for i, s in enumerate(singles)]
    assert np.array_equal(o, np.stack(so))
    pending = [False] * n                            # next_step: this sub-env resets at the next step
    n_done = 0
    for t in range(steps):
        o, r, term, trunc, info = envs.step(acts[t])
        for i, s in enumerate(singles):
            if pending[i]:
                oi, _ = s.reset()
                ri, te, tr = 0.0, False, False
                pending[i] = False
            else:
                oi, ri, te, tr, si = s.step(acts[t, i])
                if te or tr:
                    n_done += 1
                    if mode == "same_step":
                        assert np.array_equal(info["final_obs"][i], oi)
                        oi, _ = s.reset()
                    else:
                        pending[i] = True
                    assert info["_episode_metrics"][i]
            assert np.array_equal(o[i], oi), (t, i)
            assert r[i] == ri and term[i] == te and trunc[i] == tr
    assert n_done >= 2 * n


def test_a_vehicle_runs_the_same_alone_and_in_a_batch_of_64():
    t = terrains.make("sandy_loam", np.random.default_rng(3), length_m=60.0)
    acts = _actions(np.random.default_rng(1), 64, 60)
    envs = _vec(64, terrain=t, episode_seconds=5.0)
    single = TrackedVehicleEnv(terrain=t, episode_seconds=5.0)
    envs.reset(seed=0)
    single.reset(seed=0)
    e = 37
    for k in range(60):
        o, r, *_ = envs.step(acts[k])
        so, sr, *_ = single.step(acts[k, e])
        assert np.array_equal(o[e], so) and r[e] == sr
    assert np.array_equal(envs.batch.sim.state[e], single.sim.state[0])
    assert np.array_equal(envs.batch.sim.state_of(e).dense(), single.sim.state_of(0).dense())
    # every vehicle has its own ruts on the shared terrain: different actions, different soil memory
    assert not np.array_equal(envs.batch.sim.state_of(0).dense(), envs.batch.sim.state_of(1).dense())


def test_disabled_autoreset_and_reset_mask():
    envs = _vec(3, terrain="flat_rigid", episode_seconds=0.2, autoreset_mode="disabled")
    envs.reset(seed=0)
    for _ in range(10):
        o, r, term, trunc, info = envs.step(np.zeros((3, 8), np.float32))
    assert trunc.all()
    o_more, r_more, _, trunc_more, _ = envs.step(np.zeros((3, 8), np.float32))     # not reset by itself
    assert trunc_more.all() and np.all(r_more != 0)
    mask = np.array([True, False, True])
    before = envs.batch.sim.state[1].copy()
    o2, _ = envs.reset(options={"reset_mask": mask})
    assert np.array_equal(envs.batch.sim.state[1], before)
    assert np.all(envs.batch.steps[mask] == 0) and envs.batch.steps[1] == 11
    with pytest.raises(ValueError, match="reset_mask"):
        envs.reset(options={"reset_mask": np.array([1, 0, 1])})


def test_seeding_per_sub_env():
    a, b = _vec(3, episode_seconds=1.0), _vec(3, episode_seconds=1.0)
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=[5, 6, 7])
    assert np.array_equal(oa, ob)
    assert not np.array_equal(oa[0], oa[1])                    # different sub-envs draw different terrains
    oc, _ = b.reset(seed=5)
    assert np.array_equal(oa, oc)
    with pytest.raises(ValueError, match="seeds"):
        a.reset(seed=[1, 2])


def test_episode_metrics_and_reward_terms_as_the_single_env():
    kw = dict(terrain="rigid_rough", episode_seconds=1.0)
    envs = _vec(2, **kw)
    single = EpisodeMetrics(TrackedVehicleEnv(**kw))
    envs.reset(seed=3)
    single.reset(seed=4)
    acts = _actions(np.random.default_rng(2), 2, 50)
    for k in range(50):
        o, r, term, trunc, info = envs.step(acts[k])
        so, sr, ste, stt, sinfo = single.step(acts[k, 1])
        terms = {name: info["reward_terms"][name][1] for name in sinfo["reward_terms"]}
        assert terms == sinfo["reward_terms"]
        assert math.isclose(sum(terms.values()), r[1], rel_tol=1e-12, abs_tol=1e-12)
    assert trunc.all() and info["_episode_metrics"].all()
    got = {k: v[1] for k, v in info["episode_metrics"].items() if not k.startswith("_")}
    want = sinfo["episode_metrics"]
    assert set(got) == set(want)
    for k, v in want.items():
        if isinstance(v, str):
            assert got[k] == v
        else:
            assert math.isclose(got[k], v, rel_tol=1e-9), k


def test_reset_options_and_bad_input():
    t = terrains.Terrain.flat("sandy_loam", length_m=40)
    envs = _vec(2, episode_seconds=1.0)
    envs.reset(seed=0, options={"terrain": t})
    assert all(envs.batch.terrain_of(e) is t for e in range(2))
    with pytest.raises(ValueError, match="unknown key"):
        envs.reset(options={"keep_rust": True})
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros(8, np.float32))
    with pytest.raises(ValueError, match="non-finite"):
        envs.step(np.full((2, 8), np.nan, np.float32))
    with pytest.raises(ValueError, match="num_envs"):
        _vec(0)
    with pytest.raises(ValueError, match="n_terrains"):
        _vec(2, n_terrains=0)


def test_terrain_slots_are_shared_and_redrawn():
    envs = _vec(6, terrain="flat_rigid", episode_seconds=0.2, n_terrains=2, episodes_per_terrain=4)
    envs.reset(seed=0)
    b = envs.batch
    assert b.draws == 2 and sorted(np.bincount(b.slot_of, minlength=2)) == [2, 4]
    for _ in range(60):
        envs.step(np.zeros((6, 8), np.float32))
        assert b.occupancy.sum() == 6 and np.array_equal(np.bincount(b.slot_of, minlength=2), b.occupancy)
    assert b.draws >= 4                                          # used-up slots got fresh terrains


def test_sb3_vec_env_contract_terminal_observation_and_learn():
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

    from tracked_env.sb3_vec import TrackedVecEnv
    venv = TrackedVecEnv(3, terrain="flat_rigid", episode_seconds=0.2)
    assert isinstance(venv, VecEnv) and venv.num_envs == 3
    try:
        from stable_baselines3.common.vec_env_checker import check_vecenv   # newer SB3 releases
    except ImportError:
        check_vecenv = None
    if check_vecenv is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_vecenv(venv)
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (3, 37) and obs.dtype == np.float32
    for k in range(10):
        obs, rew, done, infos = venv.step(np.zeros((3, 8), np.float32))
        assert rew.shape == (3,) and done.dtype == bool and len(infos) == 3
    assert done.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (37,)
        assert "a_v" in info["episode_metrics"]
    assert not np.array_equal(obs[0], infos[0]["terminal_observation"])     # obs is already the reset one
    venv.seed(1)
    first = venv.reset()
    venv.seed(1)
    assert np.array_equal(venv.reset(), first)
    vn = VecNormalize(VecMonitor(TrackedVecEnv(2, terrain="flat_rigid", episode_seconds=0.5)))
    PPO("MlpPolicy", vn, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu").learn(64)
    SAC("MlpPolicy", vn, learning_starts=16, batch_size=16, seed=0, device="cpu").learn(48)


def test_single_env_reuses_a_terrain_for_episodes_per_terrain_episodes():
    env = TrackedVehicleEnv(terrain="flat_rigid", episode_seconds=0.2, episodes_per_terrain=2)
    env.reset(seed=0)
    t1 = env.terrain
    env.reset()
    assert env.terrain is t1 and env.batch.draws == 1
    env.reset()
    assert env.terrain is not t1 and env.batch.draws == 2
    with pytest.raises(ValueError, match="episodes_per_terrain"):
        TrackedVehicleEnv(terrain="flat_rigid", episodes_per_terrain=0)


def test_vector_env_renders_one_frame_per_sub_env():
    envs = _vec(2, terrain="sandy_loam", episode_seconds=1.0, render_mode="rgb_array")
    envs.reset(seed=0)
    for _ in range(30):
        envs.step(np.zeros((2, 8), np.float32))
    frames = envs.render()
    assert len(frames) == 2 and all(f.shape == (240, 640, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[1])               # two terrains, two vehicles
    single = TrackedVehicleEnv(terrain="sandy_loam", episode_seconds=1.0, render_mode="rgb_array")
    single.reset(seed=0)
    for _ in range(30):
        single.step(np.zeros(8, np.float32))
    assert np.array_equal(single.render(), frames[0])             # sub-env 0 is the single env seeded 0
    with pytest.raises(ValueError, match="render_mode"):
        _vec(2, render_mode="human")


def test_presets_of_different_sizes_share_one_padded_bank():
    envs = _vec(4, terrain=["flat_rigid", "driving_area"], episode_seconds=0.3, n_terrains=2,
                episodes_per_terrain=1)
    envs.reset(seed=1)
    shapes = set()
    for _ in range(60):
        o, r, *_ = envs.step(np.random.default_rng(0).uniform(-1, 1, (4, 8)).astype(np.float32))
        assert np.all(np.isfinite(o)) and np.all(np.isfinite(r))
        shapes |= {envs.batch.terrain_of(e).shape for e in range(4)}
    bank = envs.batch.sim.bank
    assert len(shapes) == 2                                          # both presets were driven on
    assert bank.shape == tuple(max(s[i] for s in shapes) for i in range(2))
    assert not any(envs.batch.sim.status(e)["off_map"] for e in range(4))
