"""Batched scaling of the kernel: µs per vehicle-substep at N vehicles on 1 and 2 numba threads.

    python benchmarks/scaling.py [--sizes 1 16 64 256] [--threads 1 2] [--seconds 1.0] [--terrain sandy_loam]
                                 [--same-terrain] [--substeps 10] [--repeat 1]

Every (threads, N) case runs in its own subprocess with ``NUMBA_NUM_THREADS`` set (the numba cache warm).
The case builds a ``Simulator`` on a ``TerrainBank`` of ``min(N, 16)`` terrain draws (as the vector env:
vehicles round-robin over the slots; ``--same-terrain``: one draw loaded into every slot, so the terrain
grids the vehicles read fit the cache), places every vehicle at its slot's start at 5 m/s under the speed
driver, settles 0.5 s and then times blocks of ``--substeps`` substeps per kernel call (an env step calls the
kernel with 10) for ``--seconds`` simulated seconds.  Reported per case: the median block (a preemption by
another process lands in some blocks, not in the median) and the best block as µs per vehicle-substep, the
CPU time of the process over the wall time of the timed blocks (``cpu/wall``: 2.0 means both threads ran
all the time; less means they waited: for another process, or idle at the end of an unbalanced prange),
and the load average before and after (the machine may be shared: read the 2-thread figures next to it).
Speed-up = 1-thread median / 2-thread median at the same N.  Prints a table and, last, one JSON line.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _schedstat() -> dict:
    """Per thread of this process: (ns on a CPU, ns runnable but waiting for a CPU) (/proc/.../schedstat)."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/schedstat") as f:
                run, wait, _ = (int(v) for v in f.read().split())
            out[tid] = (run, wait)
        except (OSError, ValueError):
            pass
    return out


def case(n: int, terrain: str, seconds: float, same: bool, n_sub: int, chunk: int | None) -> dict:
    import numba
    import numpy as np
    from terrains import make, start_pose
    from tracked_env.sim.simulator import Simulator, TerrainBank
    slots = min(n, 16)
    draws = [make(terrain, np.random.default_rng(100 + k)) for k in range(1 if same else slots)]
    shape = (max(t.shape[0] for t in draws), max(t.shape[1] for t in draws))
    bank = TerrainBank(slots, shape, max(8, max(t.soil_table.shape[0] for t in draws)))
    for k in range(slots):
        bank.load(k, draws[k % len(draws)])
    sim = Simulator(bank, n_envs=n, dt=2e-3, soil_functions="lut")
    for e in range(n):
        sim.assign(e, e % slots)
        x, y, yaw = start_pose(bank.terrains[e % slots])
        sim.place(e, x=x, y=y, yaw=yaw, speed=5.0)
        sim.command(e, speed=5.0)
    if chunk is not None:
        numba.set_parallel_chunksize(chunk)               # 0: numba's static split; k > 0: chunks of k vehicles
    sim.step(n_substeps=250)                              # settle (and compile / load the kernel)
    blocks = max(5, int(round(seconds / (n_sub * sim.dt))))
    wall = np.zeros(blocks)
    load0 = os.getloadavg()
    s0 = _schedstat()
    c0, w0 = time.process_time(), time.perf_counter()
    for b in range(blocks):
        t = time.perf_counter()
        sim.step(n_substeps=n_sub)
        wall[b] = time.perf_counter() - t
    cpu, tot = time.process_time() - c0, time.perf_counter() - w0
    s1 = _schedstat()
    run = {t: (s1[t][0] - s0.get(t, (0, 0))[0]) * 1e-9 for t in s1}
    wait = {t: (s1[t][1] - s0.get(t, (0, 0))[1]) * 1e-9 for t in s1}
    busy = sorted((t for t in run if run[t] > 0.05 * tot), key=lambda t: -run[t])   # the threads that worked
    per = wall / (n * n_sub) * 1e6
    try:
        layer = numba.threading_layer()
    except ValueError:                                   # no parallel region ran (a batch of one is serial)
        layer = "none"
    return {"n_envs": n, "threads": int(numba.get_num_threads()), "terrain": terrain, "same_terrain": same,
            "chunksize": int(numba.get_parallel_chunksize()), "threading_layer": layer,
            "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
            "substeps_per_call": n_sub, "blocks": blocks, "us_median": float(np.median(per)),
            "us_best": float(per.min()), "us_mean": float(per.mean()), "cpu_over_wall": cpu / tot,
            "load_before": load0[0], "load_after": os.getloadavg()[0],
            # per working thread: the share of the timed wall time it ran, and waited runnable for a CPU (held
            # off by other processes); the CPU time of all threads per vehicle-substep [us]
            "thread_run_share": [run[t] / tot for t in busy], "thread_runqueue_share": [wait[t] / tot for t in busy],
            "cpu_us_per_vehicle_substep": sum(run.values()) / (blocks * n * n_sub) * 1e6,
            "pool_capacity": int(sim.trut.shape[1]), "pools_mb": (sim.trut.nbytes + sim.tpmax.nbytes) / 2 ** 20,
            "diverged": int(sum(sim.status(e)["diverged"] for e in range(n)))}


def run_child(threads: int, args: list[str], tree: str = ROOT) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads),
               PYTHONPATH=tree + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", *args], capture_output=True,
                       text=True, env=env)
    if p.returncode != 0:
        return {"error": p.stderr.strip().splitlines()[-1] if p.stderr else "failed", "threads": threads}
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds timed per case")
    ap.add_argument("--terrain", default="sandy_loam")
    ap.add_argument("--same-terrain", action="store_true", help="one terrain draw in every slot")
    ap.add_argument("--substeps", type=int, default=10, help="substeps per kernel call")
    ap.add_argument("--repeat", type=int, default=1, help="rounds over all cases (alternating thread counts)")
    ap.add_argument("--chunksize", type=int, default=None,
                    help="numba.set_parallel_chunksize before stepping (default: the simulator's own)")
    ap.add_argument("--tree", default=ROOT,
                    help="the source tree the cases import (e.g. an export of an older commit to compare)")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        n = int(a.child[0])
        print(json.dumps(case(n, a.terrain, a.seconds, a.same_terrain, a.substeps, a.chunksize)))
        return
    extra = ["--terrain", a.terrain, "--seconds", str(a.seconds), "--substeps", str(a.substeps)]
    if a.same_terrain:
        extra.append("--same-terrain")
    if a.chunksize is not None:
        extra += ["--chunksize", str(a.chunksize)]
    run_child(1, ["1", *extra], a.tree)                  # warm the numba cache
    results = []
    for _ in range(a.repeat):
        for n in a.sizes:
            for th in a.threads:
                r = run_child(th, [str(n), *extra], a.tree)
                results.append(r)
                if "error" in r:
                    print(f"N = {n}, {th} threads: {r['error']}", flush=True)
                    continue
                print(f"N = {n:4d}, {th} thread(s): {r['us_median']:6.2f} us per vehicle-substep (median block; best "
                      f"{r['us_best']:.2f}), CPU {r['cpu_us_per_vehicle_substep']:.2f} us per vehicle-substep, "
                      f"threads ran {'/'.join(f'{v:.0%}' for v in r['thread_run_share'])} and waited for a CPU "
                      f"{'/'.join(f'{v:.0%}' for v in r['thread_runqueue_share'])} of the wall time, load "
                      f"{r['load_before']:.2f} -> {r['load_after']:.2f}", flush=True)
    print(f"{'N':>5} {'1 thread us':>12} {'2 threads us':>13} {'speed-up':>9} {'cpu/wall (2)':>13} {'load (2)':>9}")
    for n in a.sizes:
        one = [r for r in results if r.get("n_envs") == n and r.get("threads") == 1]
        two = [r for r in results if r.get("n_envs") == n and r.get("threads") == 2]
        if not one or not two:
            continue
        u1 = min(r["us_median"] for r in one)
        b2 = min(two, key=lambda r: r["us_median"])
        print(f"{n:5d} {u1:12.2f} {b2['us_median']:13.2f} {u1 / b2['us_median']:9.2f} {b2['cpu_over_wall']:13.2f} "
              f"{b2['load_before']:9.2f}")
    print(json.dumps({"benchmark": "scaling", "tree": a.tree, "results": results}))


if __name__ == "__main__":
    main()
