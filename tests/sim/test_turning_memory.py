"""The soil memory in turns, pivots, oblique and reversing runs (issue 14, review of the memory write).

The carried rut records and the path write move with each node's own ground velocity, vel + R (omega x r):
in a turn the outer track's nodes travel further than the inner's, in a pivot the two tracks run in
opposite directions and the ends of the track move sideways.  Checked by what must hold whatever the
algorithm: every memory node inside the band a track swept holds a rut (a hole would be read by a later pass
as virgin soil), the two tracks of a pivot turn leave mirror-image ruts, and the static sinkage does not
depend on the memory grid.  The bands are reconstructed from the logged CG path and heading, not from the
kernel's nodes.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from terrains import Terrain
from tracked_env.params import VehicleParams
from tracked_env.sim.simulator import Simulator

CONTROL = 0.02       # [s] between the logged CG positions


def _drive(speed, yaw_rate, yaw0=0.0, seconds=6.0, soil="sandy_loam"):
    """Stand 2 s on fresh soil, then drive at (speed, yaw_rate) for ``seconds``; the CG path, headings and
    the vehicle's dense rut grid."""
    t = Terrain.flat(soil, length_m=40.0, width_m=30.0)
    vp = VehicleParams()
    sim = Simulator(t, vp)
    n = int(round(CONTROL / sim.dt))
    sim.place(0, x=10.0, y=0.0, yaw=yaw0)
    sim.command(0)
    sim.step(n_substeps=int(round(2.0 / sim.dt)))
    sim.command(0, speed=speed, yaw_rate=yaw_rate)
    path = []
    for _ in range(int(round(seconds / CONTROL))):
        sim.step(n_substeps=n)
        path.append((sim.get("pos")[:2].copy(), float(sim.get("euler")[2])))
    assert not any(sim.status(0).values()), sim.status(0)
    return t, vp, path, sim.state_of(0).dense("rut")


def _band_values(t, vp, path, rut, side, skip=25):
    """The memory's rut at the nodes nearest points of one track's swept band: 5 lines across the inner
    part of the track's width (a memory cell in from each edge, where the written width ends), at every
    logged CG position but the first and last ``skip`` (the turn-in)."""
    mc = t.memory_cell_m
    x0, y0 = t.origin
    ys = (0.5 if side == 0 else -0.5) * vp.track_gauge
    half = 0.5 * vp.track_width - mc
    vals = []
    for p, yaw in path[skip:-skip]:
        ey = np.array([-math.sin(yaw), math.cos(yaw)])
        for m in np.linspace(-half, half, 5):
            q = p + (ys + m) * ey
            vals.append(rut[int(math.floor((q[0] - x0) / mc + 0.5)), int(math.floor((q[1] - y0) / mc + 0.5))])
    return np.array(vals)


@pytest.mark.parametrize("speed, yaw_rate, yaw0, holes", [
    (1.0, 0.5, 0.0, 5e-3),            # a 2 m radius turn: the outer track's nodes move 1.4 m/s, the inner's 0.6
    (0.2, 0.5, 0.0, 5e-3),            # the inner track's nodes move backwards over the ground
    (0.0, 0.5, 0.0, 5e-3),            # pivot: the tracks run in opposite directions
    (2.0, 0.0, math.pi / 4, 0.0),     # straight, diagonal to the grid
    (-2.0, 0.0, 0.5, 0.0),            # reversing
])
def test_every_memory_node_a_track_swept_holds_a_rut(speed, yaw_rate, yaw0, holes):
    """The rut of a 4.2 t vehicle on sandy loam is 20-50 mm; a hole is a memory node no write reached.
    Before the fix (the hull's speed for both tracks) 16 / 34 / 72 % of the outer or backward-running track's
    band were holes in the three turns, 0.4 % in the diagonal run (lines a whole cell apart).  Straight, no
    hole at all; turning, up to 0.5 %: the inner edge of a track's swept annulus lies under the middle of the
    track only, whose nodes stand on soil the track ahead already compacted (a record, no write), 0.16 % of
    the outer track's band at 1 m/s."""
    t, vp, path, rut = _drive(speed, yaw_rate, yaw0)
    for side in (0, 1):
        v = _band_values(t, vp, path, rut, side)
        assert np.mean(v <= 0.0) <= holes, (side, np.mean(v <= 0.0))
        assert np.median(v) > 0.01, (side, np.median(v))


def test_the_two_tracks_of_a_pivot_turn_leave_the_same_rut():
    """Pivoting on the spot, one track runs forwards and the other backwards over the same soil at the same
    speed: their ruts differ only by the vehicle's front-rear asymmetry, not by one track being unseen."""
    t, vp, path, rut = _drive(0.0, 0.5)
    left, right = (np.median(_band_values(t, vp, path, rut, s)) for s in (0, 1))
    assert left == pytest.approx(right, rel=0.15), (left, right)


@pytest.mark.parametrize("soil", ["sandy_loam", "clayey_soil"])
def test_static_sinkage_does_not_depend_on_the_memory_grid(soil):
    """Standing, every node sits on its own rut: the grid's blend of a node's rut with its neighbours' (a
    comb of point writes) must not reach it.  Before, the 5 cm grid's sinkage was 8 % above the 1.25 cm
    grid's (sandy loam 6.37 against 5.87 mm)."""
    from tracked_env import scenarios as sc
    coarse = sc.static_settle(soil, cell_m=0.05)["sinkage_m"]
    fine = sc.static_settle(soil, cell_m=0.0125)["sinkage_m"]
    assert coarse == pytest.approx(fine, rel=0.01), (coarse, fine)
