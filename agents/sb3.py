"""SB3 models behind the shared ``predict`` interface, with their VecNormalize statistics."""
from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from agents.base import as_batch

ALGOS = ("PPO", "SAC", "TD3")


def algo_class(name: str):
    import stable_baselines3 as sb3
    if name.upper() not in ALGOS:
        raise ValueError(f"algorithm = {name!r} is not supported; valid: {list(ALGOS)}")
    return getattr(sb3, name.upper())


class SB3Agent:
    """A trained model (``model.zip``) and its observation normaliser (``vecnormalize.pkl``), in a folder.

    SB3's own loading uses pickle for the policy's metadata and the VecNormalize statistics: load only
    models you trust (``README``, "Untrusted files")."""

    def __init__(self, folder: "str | Path", algo: str | None = None):
        folder = Path(folder)
        zp = folder / "model.zip"
        if not zp.exists():
            raise ValueError(f"model file {str(zp)!r} does not exist")
        meta = folder / "algo.txt"
        algo = algo or (meta.read_text().strip() if meta.exists() else None)
        if algo is None:
            raise ValueError(f"{str(folder)!r}: no algo.txt; pass the algorithm name")
        cls = algo_class(algo)
        try:
            self.model = cls.load(str(zp), device="cpu")
        except Exception as e:
            raise ValueError(f"model file {str(zp)!r} could not be loaded ({type(e).__name__}: {e})") from None
        self.obs_rms = None
        vn = folder / "vecnormalize.pkl"
        if vn.exists():
            try:
                with open(vn, "rb") as f:
                    v = pickle.load(f)
            except Exception as e:
                raise ValueError(f"normaliser {str(vn)!r} could not be loaded ({type(e).__name__}: {e})") from None
            self.obs_rms, self.clip_obs, self.epsilon = v.obs_rms, v.clip_obs, v.epsilon
        self.name = f"sb3_{algo.lower()}"

    def normalize(self, o: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return o
        return np.clip((o - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon), -self.clip_obs,
                       self.clip_obs)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o, single = as_batch(obs)
        a, state = self.model.predict(self.normalize(o).astype(np.float32), state=state,
                                      episode_start=episode_start, deterministic=deterministic)
        a = np.clip(a, -1, 1).astype(np.float32)
        return (a[0] if single else a), state
