"""The soil memory is converged in the step and in its grid: seat comfort on multi-pass sandy loam.

The ride on soft soil depends on how the rut each node leaves is remembered.  Two things made it move with dt
and with the grid before (``benchmarks/convergence.py --memory-refine K``; the README's convergence
section): a node read back only a bilinear blend of the rut it had written at the nearest grid node, so it
reloaded on the virgin curve and crept deeper every substep (a_v +5 % at 2 ms against 0.5 ms), and the 5 cm
memory grid under-resolved the ruts the rear wheels run in (a_v 10 % low at 5 cm against a 6 mm grid).
Now every node carries the rut it stood on with the ground (``contact.node_soil``: ``rut_carry``) and the
memory lives on a grid ``MEMORY_REFINE`` (4) times finer than the elevation's.

What is asserted, passive at 5 m/s on an ISO 8608 class C strip of sandy loam (one draw, 2 s settle, 8 s
evaluated; seat a_w,z and the env's a_v weighted offline from the logged seat accelerations, the same
weighting for every run).  The reference is the finest run: 0.5 ms on a memory grid twice as fine (6 mm).

- the reference is converged in the step: 2 ms on the same fine grid within 2 % (measured 1.5 / 1.3 %);
- the default (2 ms, the default memory grid) within 2 % of the reference (measured +0.9 / +1.0 %).

Both fail without the carried rut, and the second with the memory on the elevation grid
(``memory_refine=1``: a_v -10 %).  Not asserted, and measured: at 0.5 ms the default 1.25 cm grid is 5 % low
(a_v 0.389 against 0.410): a memory node keeps the largest of the samples written into it, and the more
samples per node (the smaller v dt against the cell), the more that maximum over the node's cell exceeds
the rut at the node; a step below 2 ms wants ``memory_refine=8`` (README, convergence section).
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
TOL = 0.02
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


REF = (5e-4, 2 * MEMORY_REFINE)


@pytest.mark.parametrize("metric", ["a_wz", "a_v"])
def test_the_reference_is_converged_in_the_step(metric):
    ref, coarse = comfort_of(*REF)[metric], comfort_of(2e-3, REF[1])[metric]
    assert 0.1 < ref < 2.0                               # a class C road on soft soil, passive
    assert abs(coarse / ref - 1.0) <= TOL, (coarse, ref)


@pytest.mark.parametrize("metric", ["a_wz", "a_v"])
def test_the_default_step_and_memory_grid_are_within_2_percent_of_the_reference(metric):
    default, ref = comfort_of(2e-3)[metric], comfort_of(*REF)[metric]
    assert abs(default / ref - 1.0) <= TOL, (default, ref)
