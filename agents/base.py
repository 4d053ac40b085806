"""The one interface every controller and SB3 model serves:

    predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)

``obs`` is one observation of ``TrackedVehicle-v0`` (shape (n_obs,)) or a batch (n, n_obs); the action
has the matching shape (8,) or (n, 8), in [-1, 1].
"""
from __future__ import annotations

from typing import Protocol

import numpy as np


class Controller(Protocol):
    name: str

    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        ...


def as_batch(obs: np.ndarray) -> tuple[np.ndarray, bool]:
    o = np.asarray(obs, dtype=np.float64)
    if o.ndim == 1:
        return o[None, :], True
    if o.ndim != 2:
        raise ValueError(f"predict: obs must have shape (n_obs,) or (n, n_obs), got {o.shape}")
    return o, False
