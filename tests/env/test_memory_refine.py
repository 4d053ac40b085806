"""The soil memory's grid is selectable per env (``memory_refine``).

The default is the 5 cm elevation grid (``MEMORY_REFINE`` = 1).  A finer memory grid (4: 1.25 cm) gives the
same comfort within 0.3 % (benchmarks/convergence.py --memory-refine K; tests/sim/test_memory_convergence.py
asserts 1 %) and halves the static sinkage's error on sandy loam (+11 % against the string instead of +22 %),
at 1.9 times the time per substep (benchmarks/memory_grid.py).  Here: the option reaches the terrains the
env draws, in the single and the vector env, and bad values are refused with the field's name and range.
"""
import gymnasium as gym
import numpy as np
import pytest

import tracked_env  # noqa: F401  (registers the envs)
from terrains.terrain import MEMORY_REFINE


@pytest.mark.parametrize("k", [None, 1, 4])
def test_the_env_draws_its_terrains_with_the_memory_grid_asked_for(k):
    kw = {} if k is None else {"memory_refine": k}
    env = gym.make("TrackedVehicle-v0", terrain="sandy_loam", episode_seconds=0.2, **kw)
    env.reset(seed=1)
    t = env.unwrapped.terrain
    want = MEMORY_REFINE if k is None else k
    assert t.memory_refine == want and t.memory_shape == ((t.shape[0] - 1) * want + 1, (t.shape[1] - 1) * want + 1)
    env.step(np.zeros(env.action_space.shape, np.float32))
    env.close()


def test_the_vector_env_passes_it_to_every_sub_env():
    envs = gym.make_vec("TrackedVehicle-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        terrain="sandy_loam", episode_seconds=0.2, memory_refine=2)
    envs.reset(seed=2)
    bank = envs.unwrapped.batch.sim.bank
    assert all(t is None or t.memory_refine == 2 for t in bank.terrains)
    envs.close()


@pytest.mark.parametrize("bad", [0, 9, 2.5, "4", True])
def test_a_bad_memory_grid_is_refused(bad):
    with pytest.raises(ValueError, match="memory_refine"):
        gym.make("TrackedVehicle-v0", memory_refine=bad)
