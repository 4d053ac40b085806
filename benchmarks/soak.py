"""Soak run: 10^6 env steps with periodic resets and the multi-pass soil state kept, then terrain redraws.

    python benchmarks/soak.py [--steps 1000000] [--n-envs 64] [--redraw-steps 200000]

Phase 1 ("ruts kept"): ``n_envs`` vehicles on one driving-area terrain (its figure-of-eight loop crosses
itself), 10 s episodes; a finished sub-env is reset with ``keep_ruts=True`` (autoreset disabled, ``reset_mask``),
so every vehicle drives its loop again and again over its own ruts and the tile pools hold everything it
ever deformed.  Phase 2 ("redraws"): the default scheduler on freshly drawn sandy-loam terrains (autoreset),
so terrain slots are regenerated and vehicles move between them.

Reports, per phase: RSS at the start (after the first reset), after the first episode length (the tile pools
have grown to what the loop needs by then) and at the end, env steps/s per episode length (each slice holds
one round of resets; a slowdown would show as a falling rate), non-finite observations or rewards (must
be 0), diverged episodes, episodes run, multi-pass tiles in use.  Prints a table and one JSON line.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from common import rss_mb



def phase(envs, steps: int, keep_ruts: bool, rng) -> dict:
    n = envs.num_envs
    envs.reset(seed=0)
    rss0, rss_max = rss_mb(), 0.0
    n_vec = steps // n
    # one slice per episode length: every slice holds the same share of resets, so its rate is comparable
    slice_len = envs.batch.cfg.max_steps
    rates, rss, bad, diverged, episodes = [], [], [], 0, 0
    bad = 0
    t_slice = time.perf_counter()
    t0 = t_slice
    for k in range(n_vec):
        a = rng.uniform(-1, 1, (n, 8)).astype(np.float32)
        o, r, term, trunc, info = envs.step(a)
        bad += int((~np.isfinite(o)).any(axis=1).sum() + (~np.isfinite(r)).sum())
        done = term | trunc
        if done.any():
            episodes += int(done.sum())
            diverged += int(info["diverged"][done].sum())
            if keep_ruts:
                envs.reset(options={"reset_mask": done, "keep_ruts": True})
        if (k + 1) % slice_len == 0:
            now = time.perf_counter()
            rates.append(slice_len * n / (now - t_slice))
            t_slice = now
            rss.append(rss_mb())
            rss_max = max(rss_max, rss[-1])
    wall = time.perf_counter() - t0
    sim = envs.batch.sim
    return {"env_steps": n_vec * n, "wall_s": wall, "steps_per_s": n_vec * n / wall,
            "steps_per_s_first_episode": rates[0], "steps_per_s_last_episode": rates[-1],
            "steps_per_s_per_episode": [round(x) for x in rates],
            "rss_start_mb": rss0, "rss_after_first_episode_mb": rss[0], "rss_end_mb": rss_mb(),
            "rss_max_mb": max(rss_max, rss_mb()), "rss_per_episode_mb": [round(x, 1) for x in rss],
            "non_finite": bad, "episodes": episodes, "diverged_episodes": diverged,
            "tiles_in_use_max": int(sim.tcount.max()), "pool_capacity": int(sim.trut.shape[1]),
            "terrain_draws": int(envs.batch.draws)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1_000_000, help="env steps of phase 1 (ruts kept)")
    ap.add_argument("--redraw-steps", type=int, default=200_000, help="env steps of phase 2 (terrain redraws)")
    ap.add_argument("--n-envs", type=int, default=64)
    a = ap.parse_args()
    import gymnasium as gym
    import terrains
    import tracked_env  # noqa: F401
    rng = np.random.default_rng(0)
    t = terrains.make("driving_area", np.random.default_rng(5))
    envs = gym.make_vec("TrackedVehicle-v0", num_envs=a.n_envs, vectorization_mode="vector_entry_point", terrain=t,
                        episode_seconds=10.0, autoreset_mode="disabled")
    r1 = phase(envs, a.steps, True, rng)
    envs2 = gym.make_vec("TrackedVehicle-v0", num_envs=a.n_envs, vectorization_mode="vector_entry_point",
                         terrain="sandy_loam", episode_seconds=10.0)
    r2 = phase(envs2, a.redraw_steps, False, rng) if a.redraw_steps > 0 else None
    print(f"{'phase':>12} {'steps':>9} {'steps/s':>8} {'first/last episode':>18} {'RSS start/1st ep/end MB':>24} "
          f"{'non-finite':>10} {'episodes':>8} {'diverged':>8} {'tiles/cap':>10} {'draws':>6}")
    for name, r in (("ruts kept", r1), ("redraws", r2)):
        if r is None:
            continue
        print(f"{name:>12} {r['env_steps']:9d} {r['steps_per_s']:8.0f} "
              f"{r['steps_per_s_first_episode']:8.0f}/{r['steps_per_s_last_episode']:<9.0f} "
              f"{r['rss_start_mb']:7.0f}/{r['rss_after_first_episode_mb']:7.0f}/{r['rss_end_mb']:7.0f}   "
              f"{r['non_finite']:10d} {r['episodes']:8d} {r['diverged_episodes']:8d} "
              f"{r['tiles_in_use_max']:5d}/{r['pool_capacity']:<4d} {r['terrain_draws']:6d}")
    print(json.dumps({"benchmark": "soak", "n_envs": a.n_envs, "ruts_kept": r1, "redraws": r2}))


if __name__ == "__main__":
    main()
