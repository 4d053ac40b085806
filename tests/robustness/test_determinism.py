"""Determinism: the same seeds give the same results in another process, with another hash seed, after a
cold numba compile and after loading the numba cache."""
import hashlib
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

ROLLOUT = r'''
import hashlib, sys
import numpy as np
import gymnasium as gym
import tracked_env
h = hashlib.sha256()
env = gym.make("TrackedVehicle-v0", terrain="mixed_offroad", episode_seconds=1.0, obs_noise=0.02, preview=True)
o, _ = env.reset(seed=7)
h.update(o.tobytes())
rng = np.random.default_rng(3)
for _ in range(60):
    o, r, te, tr, info = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
    h.update(o.tobytes()); h.update(np.float64(r).tobytes())
    if te or tr:
        o, _ = env.reset()
        h.update(o.tobytes())
venv = gym.make_vec("TrackedVehicle-v0", num_envs=3, vectorization_mode="vector_entry_point", terrain="sandy_loam",
                    episode_seconds=0.5)
o, _ = venv.reset(seed=11)
h.update(o.tobytes())
for _ in range(40):
    o, r, te, tr, info = venv.step(rng.uniform(-1, 1, (3, 8)).astype(np.float32))
    h.update(o.tobytes()); h.update(r.tobytes())
h.update(venv.batch.sim.state.tobytes())
print(h.hexdigest())
'''


def _child(env_extra: dict) -> str:
    env = dict(os.environ, **env_extra)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    p = subprocess.run([sys.executable, "-c", ROLLOUT], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    return p.stdout.strip().splitlines()[-1]


def test_same_seed_same_results_across_processes_and_numba_cache_reload(tmp_path):
    here = {}
    exec(compile(ROLLOUT.replace("print(h.hexdigest())", "result = h.hexdigest()"), "rollout", "exec"), here)
    warm = _child({"PYTHONHASHSEED": "123"})
    cache = str(tmp_path / "numba-cache")
    cold = _child({"NUMBA_CACHE_DIR": cache, "PYTHONHASHSEED": "7"})        # compiles every kernel afresh
    assert any(Path(cache).rglob("*.nbi"))                                  # and wrote the cache
    reload = _child({"NUMBA_CACHE_DIR": cache, "PYTHONHASHSEED": "99"})     # loads what it wrote
    assert here["result"] == warm == cold == reload


def test_different_seeds_differ():
    import gymnasium as gym
    import tracked_env  # noqa: F401
    outs = []
    for seed in (1, 2):
        env = gym.make("TrackedVehicle-v0", terrain="sandy_loam", episode_seconds=1.0)
        o, _ = env.reset(seed=seed)
        outs.append(hashlib.sha256(o.tobytes()).hexdigest())
    assert outs[0] != outs[1]
