"""The soil memory is converged in the step and in its grid: seat comfort on multi-pass sandy loam.

The ride on soft soil depends on how the rut each node leaves is remembered.  Three things made it move with
dt and with the memory grid before (``benchmarks/convergence.py --memory-refine K``; the README's
convergence section):

- a node read back only a bilinear blend of the rut it had written at the nearest grid node, so it reloaded
  on the virgin curve and crept deeper every substep: now every node carries the rut it stood on with the
  ground (``contact.node_soil``: ``rut_carry``);
- a memory node kept the largest of the samples written into its cell, a bias that grows with the samples
  per cell (the smaller v dt against the cell): a_v 5 % low at 0.5 ms against 2 ms on a 1.25 cm grid, 15 %
  on the 5 cm grid.  Now a yielding node writes along its path over the substep the sinkage it had at each
  memory node (``contact.write_trace``);
- the memory lived on the 5 cm elevation grid only: now it has its own grid, ``memory_refine`` nodes per
  cell (default ``MEMORY_REFINE`` = 1, the elevation grid; with the path write the comfort no longer depends
  on it: 5 cm to 6 mm within 0.3 %; the static sinkage does, the validation table).

What is asserted, passive at 5 m/s on an ISO 8608 class C strip of sandy loam (one draw, 2 s settle, 8 s
evaluated; seat a_w,z and the env's a_v weighted offline from the logged seat accelerations, the same
weighting for every run), each within 1 % of the finest run (0.5 ms on a 6 mm memory grid; measured spread
over 2 / 0.5 ms and 5 cm ... 6 mm: a_v 0.4136-0.4143, a_w,z 0.2480-0.2491):

- 2 ms on the same fine grid (the step);
- 2 ms on the default grid (the default);
- 0.5 ms on the default grid, and 2 ms on a 1.25 cm grid (``memory_refine=4``): the grid.

Without the path write the third fails (-5 %), without the carried rut the first two (a_w,z +6 %).
"""
import functools
import math

import numpy as np
import pytest

from terrains import Terrain, iso8608, start_pose
from terrains.terrain import MEMORY_REFINE
from tracked_env import comfort
from tracked_env.params import VehicleParams
from tracked_env.sim import layout as L
from tracked_env.sim.simulator import Simulator

pytestmark = pytest.mark.slow

SPEED = 5.0          # [m/s]
SETTLE_S = 2.0
SECONDS = 8.0
TOL = 0.01
AXES = ("x", "y", "z", "roll", "pitch")    # the env's a_v (comfort factors 1, 1, 1, 0.63, 0.40)


@functools.lru_cache(maxsize=None)
def _ground(memory_refine: int) -> Terrain:
    t = iso8608("C", SPEED * (SETTLE_S + SECONDS) + 25.0, 6.0, 0.05, np.random.default_rng(2631),
                soil="sandy_loam")
    return Terrain(t.elevation, t.cell_m, t.soils, soil_index=t.soil_index, origin=t.origin,
                   soil_scale=t.soil_scale, course=t.course, name=t.name, memory_refine=memory_refine)


@functools.lru_cache(maxsize=None)
def comfort_of(dt: float, memory_refine: int = MEMORY_REFINE) -> dict:
    """Seat a_w,z and a_v [m/s^2] of the passive run (straight along the strip; the speed driver)."""
    t = _ground(memory_refine)
    sim = Simulator(t, VehicleParams(), dt=dt)
    sim.reset_state(0)
    x, y, yaw = start_pose(t)
    sim.place(0, x=x, y=y, yaw=yaw, speed=SPEED)
    sim.command(0, speed=SPEED)
    n = int(round((SETTLE_S + SECONDS) / dt))
    rec = np.empty((n, 5))
    for i in range(n):
        sim.step(None, 1)
        o = sim.out[0]
        rec[i] = [o[L.OT.seat_acc], o[L.OT.seat_acc + 1], o[L.OT.seat_acc + 2], o[L.OT.alpha], o[L.OT.alpha + 1]]
    st = sim.status()
    assert not st["diverged"] and not st["off_map"], st
    fs = 1.0 / dt
    i0 = int(round(SETTLE_S / dt))
    aw = {ax: comfort.a_w(comfort.weight(rec[:, k], fs, comfort.AXIS_WEIGHTING[ax])[i0:])
          for k, ax in enumerate(AXES)}
    return {"a_wz": aw["z"], "a_v": math.sqrt(sum((comfort.K_COMFORT[ax] * aw[ax]) ** 2 for ax in AXES))}


REF = (5e-4, 8)
CASES = {"2 ms, fine grid": (2e-3, 8), "2 ms, default grid": (2e-3, MEMORY_REFINE),
         "0.5 ms, default grid": (5e-4, MEMORY_REFINE), "2 ms, 1.25 cm grid": (2e-3, 4)}


@pytest.mark.parametrize("metric", ["a_wz", "a_v"])
@pytest.mark.parametrize("case", list(CASES))
def test_within_1_percent_of_the_finest_run(case, metric):
    ref, got = comfort_of(*REF)[metric], comfort_of(*CASES[case])[metric]
    assert 0.1 < ref < 2.0                               # a class C road on soft soil, passive
    assert abs(got / ref - 1.0) <= TOL, (got, ref)
