"""Terrain generation time and multi-pass state memory.

    python benchmarks/terrain_gen.py

Prints a table and one JSON line: generation time of every preset (median of 3 draws), the size of the
shared base grids, and the memory of one vehicle's multi-pass state after a 200 m run on sandy loam and a
lap of the driving area.
"""
from __future__ import annotations

import json
import math
import time

import numpy as np


def main() -> None:
    import terrains
    from terrains import PRESETS, make
    from tracked_env.sim.simulator import Simulator
    from tracked_env.sim.driver import PathFollower

    rows = []
    for name in PRESETS:
        ts = []
        for s in range(3):
            t0 = time.perf_counter()
            t = make(name, np.random.default_rng(s))
            ts.append(time.perf_counter() - t0)
        rows.append({"preset": name, "shape": list(t.shape), "gen_s": float(np.median(ts)),
                     "base_mb": t.nbytes / 1e6})
    iso = []
    for s in range(3):
        t0 = time.perf_counter()
        terrains.iso8608("C", 200.0, 20.0, 0.05, np.random.default_rng(s))
        iso.append(time.perf_counter() - t0)

    # one vehicle, 200 m straight on sandy loam
    t = terrains.Terrain.flat("sandy_loam", length_m=230, width_m=20)
    sim = Simulator(t)
    sim.place(x=5.0, speed=5.0)
    sim.command(speed=5.0)
    sim.step(n_substeps=40000)
    straight = {"distance_m": float(sim.get("pos")[0] - 5.0), "tiles": t.state.tiles_used,
                "state_mb": t.state.nbytes / 1e6, "dense_equivalent_mb": 2 * 4 * t.shape[0] * t.shape[1] / 1e6}
    # a lap of the driving area's figure of eight
    t = make("driving_area", np.random.default_rng(0))
    sim = Simulator(t)
    x, y, yaw = terrains.start_pose(t)
    sim.place(x=x, y=y, yaw=yaw, speed=4.0)
    pf = PathFollower(t.course, lookahead_m=5.0, closed=True)
    dist = 0.0
    last = sim.get("pos")[:2]
    while dist < 250.0:
        px, py = sim.get("pos")[:2]
        sim.command(speed=4.0, yaw_rate=pf.yaw_rate(px, py, sim.get("euler")[2], sim.get("forward_speed")[0]))
        sim.step(n_substeps=10)
        p = sim.get("pos")[:2]
        dist += math.hypot(*(p - last))
        last = p
    lap = {"distance_m": dist, "tiles": t.state.tiles_used, "state_mb": t.state.nbytes / 1e6}

    print(f"{'preset':16s} {'nodes':>14s} {'gen [s]':>8s} {'base grids [MB]':>16s}")
    for r in rows:
        print(f"{r['preset']:16s} {r['shape'][0]:>6d} x {r['shape'][1]:<6d} {r['gen_s']:8.2f} {r['base_mb']:16.1f}")
    print(f"iso8608('C', 200 m x 20 m, 5 cm): {np.median(iso):.2f} s")
    print(f"multi-pass state after {straight['distance_m']:.0f} m straight on sandy loam: {straight['tiles']} tiles, "
          f"{straight['state_mb']:.2f} MB (a dense grid pair would be {straight['dense_equivalent_mb']:.1f} MB)")
    print(f"multi-pass state after {lap['distance_m']:.0f} m on the driving area's loop: {lap['tiles']} tiles, "
          f"{lap['state_mb']:.2f} MB")
    print(json.dumps({"presets": rows, "iso8608_200x20_s": float(np.median(iso)), "straight_200m": straight,
                      "driving_area_lap": lap}))


if __name__ == "__main__":
    main()
