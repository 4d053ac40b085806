"""Real-time factor of one vehicle, one thread, and the start-up cost of the numba kernels.

    python benchmarks/rtf.py [--seconds 20] [--dt 2e-3 1e-3]

Prints a table and one JSON line.  Start-up is measured in fresh subprocesses: cold (empty numba cache
directory: compilation) and warm (the cache the cold run wrote: a second process loading it).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

_CHILD = r"""
import time
t0 = time.perf_counter()
from tracked_env.sim.simulator import Simulator
from terrains import Terrain
sim = Simulator(Terrain.flat("sandy_loam", length_m=20, width_m=6))
sim.place(x=5.0)
sim.step(n_substeps=1)
print(time.perf_counter() - t0)
"""


def startup(cache_dir: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, NUMBA_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def rtf(soil: str, seconds: float, speed: float = 5.0, dt: float | None = None) -> dict:
    import numba
    numba.set_num_threads(1)
    from tracked_env.sim.simulator import Simulator
    from terrains import Terrain
    kw = {} if dt is None else {"dt": dt}
    sim = Simulator(Terrain.flat(soil, length_m=speed * seconds + 30.0, width_m=6.0), **kw)
    sim.place(x=5.0, speed=speed)
    sim.command(speed=speed)
    sim.step(n_substeps=1000)          # compile + settle
    n = int(seconds / sim.dt)
    t0 = time.perf_counter()
    k = max(1, int(round(0.01 / sim.dt)))
    for _ in range(n // k):           # one call per 10 ms, as an env at a 100 Hz control rate
        sim.step(n_substeps=k)
    n = (n // k) * k
    wall = time.perf_counter() - t0
    st = sim.status()
    return {"soil": soil, "dt": sim.dt, "sim_s": n * sim.dt, "wall_s": wall, "us_per_substep": wall / n * 1e6,
            "rtf": n * sim.dt / wall, "diverged": st["diverged"], "unconverged": st.get("unconverged", False)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per soil")
    ap.add_argument("--dt", type=float, nargs="+", default=[None],
                    help="simulator steps [s] (default: the Simulator's default)")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        cold = startup(d)
        warm = startup(d)
    rows = [rtf(s, a.seconds, dt=dt) for dt in a.dt for s in ("sandy_loam", "dry_sand", "rigid")]
    print(f"start-up, first kernel call: cold (compile) {cold:.2f} s, warm (cache load) {warm:.2f} s")
    print(f"{'soil':12s} {'dt [ms]':>8s} {'us/substep':>10s} {'RTF':>8s}")
    for r in rows:
        print(f"{r['soil']:12s} {1e3 * r['dt']:8.3g} {r['us_per_substep']:10.2f} {r['rtf']:8.1f}")
    print(json.dumps({"startup_cold_s": cold, "startup_warm_s": warm, "rows": rows}))


if __name__ == "__main__":
    main()
