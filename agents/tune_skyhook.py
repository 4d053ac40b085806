"""Tune the skyhook gains on TRAINING terrains only and record how: ``python -m agents.tune_skyhook``.

Grid search: every candidate drives the same training-stream terrain draws (presets ``TRAIN``, ``EPISODES``
each, ``SECONDS`` s at 5 m/s); the objective is the mean vibration total value a_v.  The grid, the
objective of every candidate and the choice are written to ``agents/skyhook_gains.json``.
"""
from __future__ import annotations

import itertools
import json
import time

import numpy as np

from agents.skyhook import GAINS_FILE, ModalSkyhookController, SkyhookController

TRAIN = ("sandy_loam", "mixed_offroad", "driving_area")
EPISODES = 2
SECONDS = 10.0
C_SKY = (0.0, 1000.0, 2000.0, 4000.0, 8000.0, 16000.0)
C_MODAL = (0.0, 10000.0, 30000.0, 60000.0)


def objective(ctl) -> float:
    import gymnasium as gym
    import tracked_env  # noqa: F401
    from tracked_env.wrappers import EpisodeMetrics
    vals = []
    for preset in TRAIN:
        for ep in range(EPISODES):
            env = EpisodeMetrics(gym.make("TrackedVehicle-v0", terrain=preset, split="train", terrain_seed=7,
                                          episode_seconds=SECONDS))
            obs, _ = env.reset(seed=ep)
            done = False
            while not done:
                a, _ = ctl.predict(obs)
                obs, r, term, trunc, info = env.step(a)
                done = term or trunc
            vals.append(info["episode_metrics"]["a_v"])
    return float(np.mean(vals))


def main() -> None:
    t0 = time.time()
    sky = {c: objective(SkyhookController(c_sky=c)) for c in C_SKY}
    best_sky = min(sky, key=sky.get)
    modal = {}
    for ch, cp, cr in itertools.product(C_MODAL, C_MODAL, (0.0, 10000.0, 30000.0)):
        modal[(ch, cp, cr)] = objective(ModalSkyhookController(c_heave=ch, c_pitch=cp, c_roll=cr))
    best_modal = min(modal, key=modal.get)
    rec = {
        "how": (f"grid search on the training seed stream (presets {list(TRAIN)}, {EPISODES} episodes each, "
                f"{SECONDS} s at 5 m/s), objective: mean a_v [m/s^2]; {time.time() - t0:.0f} s"),
        "skyhook": {"c_sky": best_sky, "grid": {str(k): v for k, v in sky.items()}},
        "modal": {"c_heave": best_modal[0], "c_pitch": best_modal[1], "c_roll": best_modal[2],
                  "grid": {str(k): v for k, v in modal.items()}},
    }
    GAINS_FILE.write_text(json.dumps(rec, indent=1))
    print(json.dumps({k: (v if k == "how" else {kk: vv for kk, vv in v.items() if kk != "grid"})
                      for k, v in rec.items()}, indent=1))


if __name__ == "__main__":
    main()
