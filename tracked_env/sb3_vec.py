"""``TrackedVecEnv``: the vehicle batch of ``tracked_env.batch`` as a Stable-Baselines3 ``VecEnv``.

SB3's conventions: ``step_wait`` returns (obs, rewards, dones, infos) with one info dict per sub-env; a
finished sub-env is reset in the same step, its last observation in ``info["terminal_observation"]`` and
``info["TimeLimit.truncated"]`` telling a time limit from a termination; seeds and options set with
``seed()`` / ``set_options()`` apply at the next ``reset()``.  Each info also carries ``reward_terms`` and
the flags, and ``episode_metrics`` when the episode ended (as ``tracked_env.wrappers.EpisodeMetrics``).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from tracked_env.batch import _Batched


class TrackedVecEnv(_Batched, VecEnv):
    """``TrackedVecEnv(num_envs, n_terrains=None, episodes_per_terrain=None, **TrackedVehicleEnv arguments)``."""

    def __init__(self, num_envs: int = 1, n_terrains: int | None = None, episodes_per_terrain: int | None = None,
                 max_episode_steps: int | None = None, **env_kwargs: Any):
        self._setup("TrackedVecEnv", num_envs, n_terrains, episodes_per_terrain, max_episode_steps, env_kwargs)
        self.render_mode = None
        VecEnv.__init__(self, self.n, self.single_obs_space, self.single_act_space)
        self._actions = None

    def reset(self):
        first = self._options[0]
        if any(o != first for o in self._options):
            raise ValueError("TrackedVecEnv.set_options: the sub-envs share one batch; give every sub-env the "
                             "same options")
        options = self.batch.check_options(first)
        self._reset_envs(np.arange(self.n), list(self._seeds), options)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.n)]
        return self.batch.observe(self.rngs)

    def step_async(self, actions) -> None:
        self._actions = actions

    def step_wait(self):
        reward, term, trunc, terms, flags = self._step_arrays(self._actions, None)
        done = term | trunc
        obs = self.batch.observe(self.rngs)
        infos = []
        for e in range(self.n):
            infos.append({"reward_terms": {k: float(v[e]) for k, v in terms.items()},
                          **{k: bool(v[e]) for k, v in flags.items()},
                          "TimeLimit.truncated": bool(trunc[e] and not term[e])})
        if done.any():
            for e in np.flatnonzero(done):
                infos[e]["terminal_observation"] = obs[e].copy()
                infos[e]["episode_metrics"] = self.batch.acc.metrics(int(e))
            self._reset_finished(obs, done)
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    # the VecEnv attribute protocol: the sub-envs are rows of one batch and share its configuration
    def get_attr(self, attr_name: str, indices=None) -> list:
        if attr_name == "render_mode":
            value = None
        elif hasattr(self.cfg, attr_name):
            value = getattr(self.cfg, attr_name)
        else:
            raise AttributeError(f"TrackedVecEnv.get_attr: no attribute {attr_name!r}")
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"TrackedVecEnv.set_attr({attr_name!r}): the sub-envs share one batch; build a new "
                             "TrackedVecEnv with the changed argument")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        raise AttributeError(f"TrackedVecEnv.env_method({method_name!r}): the sub-envs are rows of one batch, "
                             "not env objects")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list:
        return [False] * len(self._get_indices(indices))

    def get_images(self):
        return [None] * self.n
