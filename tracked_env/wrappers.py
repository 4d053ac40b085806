"""Wrappers: per-episode ISO 2631-1 metrics in ``info["episode_metrics"]``.

``EpisodeMetrics`` reads the per-step ``info`` of ``TrackedVehicleEnv`` (mean squares and fourth-power
sums of the weighted seat accelerations, computed at the simulator rate in the kernel) and, when the
episode ends (terminated or truncated), reports per axis a_w, VDV and MTVV (1 s running r.m.s., exact for
linear integration from the per-step mean squares when 1 s is a whole number of steps), the vibration total
value a_v and comfort category, pitch and roll r.m.s., and the actuator energy.  It wraps each sub-env, so
it works under any vector env (Gymnasium's or SB3's put the sub-envs' infos through).
"""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from tracked_env.comfort import AXES, K_COMFORT, comfort_category


class EpisodeMetrics(gym.Wrapper):
    def __init__(self, env: gym.Env):
        super().__init__(env)
        self._reset_acc()

    def _reset_acc(self):
        self._ms, self._q4, self._roll, self._pitch = [], np.zeros(6), [], []
        self._energy = 0.0
        self._dt = None

    def reset(self, **kw):
        self._reset_acc()
        return self.env.reset(**kw)

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self._dt = info["dt"]
        self._ms.append(np.asarray(info["iso_ms"], float))
        self._q4 += np.asarray(info["iso_q4"], float)
        self._roll.append(info["roll"])
        self._pitch.append(info["pitch"])
        self._energy += info["actuator_energy"]
        if term or trunc:
            info = dict(info)
            info["episode_metrics"] = self.metrics()
        return obs, r, term, trunc, info

    def metrics(self) -> dict:
        if not self._ms:
            return {}
        ms = np.array(self._ms)
        out = {}
        n1 = max(1, int(round(1.0 / self._dt)))
        c = np.vstack([np.zeros((1, 6)), np.cumsum(ms, axis=0)])
        for a, ax in enumerate(AXES):
            out[f"a_w_{ax}"] = float(math.sqrt(ms[:, a].mean()))
            out[f"vdv_{ax}"] = float(self._q4[a] ** 0.25)
            k = np.arange(1, len(ms) + 1)
            lo = np.maximum(k - n1, 0)
            run = np.sqrt((c[k, a] - c[lo, a]) / np.minimum(k, n1))
            out[f"mtvv_{ax}"] = float(run.max())
        out["a_v"] = float(math.sqrt(sum((K_COMFORT[ax] * out[f"a_w_{ax}"]) ** 2 for ax in AXES[:5])))
        out["comfort"] = comfort_category(out["a_v"])
        out["roll_rms_rad"] = float(np.sqrt(np.mean(np.square(self._roll))))
        out["pitch_rms_rad"] = float(np.sqrt(np.mean(np.square(self._pitch))))
        out["actuator_energy_j"] = float(self._energy)
        out["steps"] = len(ms)
        out["seconds"] = len(ms) * self._dt
        return out
