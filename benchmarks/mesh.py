"""Mesh convergence of the track's contact: points per catenary span 6 (the paper's, the default), 12 and 24.

    cd /tmp && PYTHONPATH=/path/to/repo python /path/to/repo/benchmarks/mesh.py [--points 6 12 24]
        [--soils sandy_loam clayey_soil dry_sand] [--cell 0.01] [--json FILE]

The points per span size the compiled kernels (``TRACKED_ENV_SPAN_POINTS``, see ``tracked_env.sim.layout``),
so every mesh runs in its own process (each compiles its kernels once, ~20 s).  Per soil: the static settle
(``scenarios.static_settle``: mean sinkage over the bottom run and the largest sinkage, under a wheel) and a
tow at 1 m/s with free sprockets (``scenarios.towed_resistance``: the rut left behind, the towing force and
its compaction part).  The soil's memory lives on the terrain grid: the rut under a wheel varies over a few
centimetres, so the study uses a 1 cm grid (``--cell``) for every mesh; the env's 5 cm grid is a further
approximation of its own (shown with ``--cell 0.05``).  Prints a Markdown table with the deviation of each
figure from the finest mesh.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys
from tracked_env import scenarios as sc
soils, cell = json.loads(sys.argv[1]), float(sys.argv[2])
rows = []
for soil in soils:
    st = sc.static_settle(soil, cell_m=cell)
    tw = sc.towed_resistance(soil, cell_m=cell)
    rows.append(dict(soil=soil, sink_mean=st["sinkage_m"], sink_max=st["sinkage_max_m"], rut=tw["rut_depth_m"],
                     towed=tw["resistance_n"], compaction=tw["compaction_n"],
                     diverged=tw["diverged"] or st["diverged"]))
print(json.dumps(rows))
"""

FIELDS = (("sink_mean", "static mean sinkage [mm]", 1e3), ("sink_max", "static largest sinkage [mm]", 1e3),
          ("rut", "rut, towed 1 m/s [mm]", 1e3), ("towed", "towed resistance [N]", 1.0),
          ("compaction", "its compaction part [N]", 1.0))


def run(points: int, soils: list[str], cell: float) -> list[dict]:
    env = dict(os.environ, TRACKED_ENV_SPAN_POINTS=str(points),
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-c", CHILD, json.dumps(soils), str(cell)], env=env, cwd="/tmp",
                       capture_output=True, text=True, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, nargs="+", default=[6, 12, 24])
    ap.add_argument("--soils", nargs="+", default=["sandy_loam", "clayey_soil", "dry_sand"])
    ap.add_argument("--cell", type=float, default=0.01)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    res = {p: run(p, a.soils, a.cell) for p in a.points}
    ref = res[max(a.points)]
    print(f"### Mesh convergence (terrain grid {100 * a.cell:g} cm; deviation from {max(a.points)} points)\n")
    print("| soil | figure | " + " | ".join(f"{p} points" for p in a.points) + " |")
    print("|---|---|" + "---:|" * len(a.points))
    for i, soil in enumerate(a.soils):
        for key, label, scale in FIELDS:
            cells = []
            for p in a.points:
                v, v0 = res[p][i][key], ref[i][key]
                dev = f" ({100 * (v / v0 - 1):+.1f} %)" if p != max(a.points) and v0 else ""
                cells.append(f"{scale * v:.4g}{dev}")
            print(f"| {soil} | {label} | " + " | ".join(cells) + " |")
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    if a.json:
        Path(a.json).write_text(json.dumps({str(k): v for k, v in res.items()}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
