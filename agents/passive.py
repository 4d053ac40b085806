"""Passive suspension: zero actuator force (torsion bars and dampers alone)."""
from __future__ import annotations

import numpy as np

from agents.base import as_batch


class PassiveController:
    name = "passive"

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o, single = as_batch(obs)
        a = np.zeros((o.shape[0], 8), dtype=np.float32)
        return (a[0] if single else a), state
