"""Cost of the soil memory's grid: speed and tile memory of the vector env per ``memory_refine``.

    cd /tmp && PYTHONPATH=/path/to/repo python /path/to/repo/benchmarks/memory_grid.py [--n 64] [--steps 500]
        [--refine 1 4] [--rounds 2]

A ``TrackedVehicle-v0`` vector env of ``--n`` vehicles on the sandy loam preset (old ruts, multi-pass),
passive (zero actions), ``--steps`` control steps (20 ms each) after the reset, per memory grid in
``--refine`` (nodes per 5 cm elevation cell), alternating the grids ``--rounds`` times so that drift of a
shared machine hits each alike.  Prints per run: env-steps/s, µs per vehicle-substep, the tiles the vehicles
hold (mean), the vehicles' pools allocated [MB] and the process's peak RSS [MB] (ru_maxrss: the largest so
far, so read it for the first run of each grid only as an upper bound); then the medians.  NUMBA_NUM_THREADS
sets the threads.  The comfort each grid gives is benchmarks/convergence.py --memory-refine K's.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import tracked_env  # noqa: E402,F401


def run(n: int, steps: int, k: int) -> dict:
    envs = gym.make_vec("TrackedVehicle-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        terrain="sandy_loam", episode_seconds=steps * 0.02 + 5.0, memory_refine=k)
    envs.reset(seed=0)
    a = np.zeros(envs.action_space.shape, np.float32)
    envs.step(a)                                   # compiled and warm
    t0 = time.perf_counter()
    for _ in range(steps):
        envs.step(a)
    wall = time.perf_counter() - t0
    sim = envs.unwrapped.batch.sim
    n_sub = envs.unwrapped.cfg.n_sub
    res = {"k": k, "steps_per_s": n * steps / wall, "us_per_vehicle_substep": 1e6 * wall / (n * steps * n_sub),
           "tiles_mean": float(np.mean(sim.tcount)), "pools_mb": (sim.trut.nbytes + sim.tpmax.nbytes) / 1e6,
           "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3}
    envs.close()
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--refine", type=int, nargs="+", default=[1, 4])
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args(argv)
    if a.n < 1 or a.steps < 1 or a.rounds < 1 or any(not 1 <= k <= 8 for k in a.refine):
        ap.error("--n, --steps, --rounds >= 1; --refine values in [1, 8]")
    print(f"# memory grid cost: N = {a.n}, {a.steps} steps, threads {os.environ.get('NUMBA_NUM_THREADS', 'all')}, "
          f"load {os.getloadavg()[0]:.1f}\n")
    print("| memory_refine | env-steps/s | µs per vehicle-substep | tiles per vehicle | pools [MB] | peak RSS [MB] |")
    print("|---:|---:|---:|---:|---:|---:|")
    runs = []
    for r in range(a.rounds):
        for k in (a.refine if r % 2 == 0 else a.refine[::-1]):
            x = run(a.n, a.steps, k)
            runs.append(x)
            print(f"| {k} | {x['steps_per_s']:.0f} | {x['us_per_vehicle_substep']:.1f} | {x['tiles_mean']:.0f} | "
                  f"{x['pools_mb']:.0f} | {x['maxrss_mb']:.0f} |", flush=True)
    print("\nmedians:")
    for k in a.refine:
        xs = [x for x in runs if x["k"] == k]
        print(f"- memory_refine {k}: {statistics.median(x['us_per_vehicle_substep'] for x in xs):.1f} µs per "
              f"vehicle-substep, {statistics.median(x['tiles_mean'] for x in xs):.0f} tiles per vehicle "
              f"({statistics.median(x['tiles_mean'] for x in xs) * 8192 / 1e6:.1f} MB)")
    print(f"(load {os.getloadavg()[0]:.1f} at the end)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
