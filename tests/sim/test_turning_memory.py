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
    (1.0, 0.5, 0.0, 1e-3),            # a 2 m radius turn: the outer track's nodes move 1.4 m/s, the inner's 0.6
    (0.4, 0.5, 0.0, 1e-3),            # the inner track's nodes nearly at rest over the ground
    (0.3, 0.5, 0.0, 5e-3),            # ... and just backwards
    (0.2, 0.5, 0.0, 1e-3),            # the inner track's nodes move backwards over the ground
    (2.0, 1.0, 0.0, 1e-3),            # tight and fast
    (0.0, 0.5, 0.0, 1e-3),            # pivot: the tracks run in opposite directions
    (2.0, 0.0, math.pi / 4, 0.0),     # straight, diagonal to the grid
    (-2.0, 0.0, 0.5, 0.0),            # reversing
])
def test_every_memory_node_a_track_swept_holds_a_rut(speed, yaw_rate, yaw0, holes):
    """The rut of a 4.2 t vehicle on sandy loam is 20-50 mm; a hole is a memory node no write reached.
    Before the fix (the hull's speed for both tracks) 16 / 34 / 72 % of the outer or backward-running track's
    band were holes at 1 / 0.2 / 0 m/s; before the sideways record write (only yielding nodes and the exit
    node wrote) 5-9 % at 0.4 and 2 m/s (soil carried sideways past the written width under nodes that stand
    on its record), and without the exit write 0.2-0.8 % straight (stretches no node yielded over).  Turning,
    0.1 % allowed (0.5 % at 0.3 m/s, where the inner track's nodes crawl: 0.32 % measured): the inner edge
    of a swept annulus lies under the track's middle, whose nodes hardly move sideways."""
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


def test_a_standing_track_leaves_its_whole_footprint_in_the_memory():
    """Standing, a yielding node writes over its own length of track (half way to each neighbour): the
    footprint from the first to the last road wheel is whole in the grid, not a comb of the nodes' points
    (a point write left a third of it empty, median 2 mm against 7.5)."""
    t = Terrain.flat("sandy_loam", length_m=20.0, width_m=6.0)
    vp = VehicleParams()
    sim = Simulator(t, vp)
    sim.place(0, x=8.0)
    sim.command(0)
    sim.step(n_substeps=int(round(2.0 / sim.dt)))
    rut = sim.state_of(0).dense("rut")
    mc = t.memory_cell_m
    x0, y0 = t.origin
    xc = float(sim.get("pos")[0])
    xs = np.arange(xc + vp.rear_wheel_x + 0.05, xc + vp.road_wheel_x[0] - 0.05, 0.5 * mc)
    for ys in (0.5 * vp.track_gauge, -0.5 * vp.track_gauge):
        for m in np.linspace(-0.5 * vp.track_width + mc, 0.5 * vp.track_width - mc, 5):
            i = np.floor((xs - x0) / mc + 0.5).astype(int)
            j = int(math.floor((ys + m - y0) / mc + 0.5))
            v = rut[i, j]
            assert np.all(v > 0.0), (ys, m, np.mean(v <= 0.0))
            assert np.median(v) > 0.004, (ys, m, np.median(v))


def test_a_track_entering_an_old_rut_deeper_than_its_own_runs_at_its_bottom():
    """An old 60 mm rut (a terrain's own) along both track lines from x = 12 m; the vehicle comes from fresh
    soil, where it runs about 40 mm deep, at 2 m/s.  In the rut it rests on compacted soil at the rut's
    bottom: its mean sinkage below the original surface is above 60 mm.  The soil comes under the track at
    its front, where the track is above the original surface: a node there must not keep a record (it would
    hold the fresh soil's, and the nodes behind it, standing on records, would never read the old rut)."""
    length, width, cell = 40.0, 6.0, 0.05
    nx, ny = int(round(length / cell)) + 1, int(round(width / cell)) + 1
    base = Terrain.flat("sandy_loam", length_m=length, width_m=width, cell_m=cell)
    x = base.origin[0] + cell * np.arange(nx)
    y = base.origin[1] + cell * np.arange(ny)
    vp = VehicleParams()
    in_lines = np.zeros(ny, bool)
    for ys in (0.5 * vp.track_gauge, -0.5 * vp.track_gauge):
        in_lines |= np.abs(y - ys) <= 0.5 * vp.track_width + 0.1
    rut = np.where((x[:, None] >= 12.0) & in_lines[None, :], 0.06, 0.0)
    t = Terrain(np.zeros((nx, ny)), cell, base.soils, origin=base.origin, base_rut=rut)
    sim = Simulator(t, vp)
    sim.place(0, x=5.0, speed=2.0)
    sim.command(0, speed=2.0)
    n = int(round(CONTROL / sim.dt))
    fresh, old = [], []
    while float(sim.get("pos")[0]) < 22.0:
        sim.step(n_substeps=n)
        xc = float(sim.get("pos")[0])
        s = float(np.mean(sim.get("sinkage_mean")))
        if 7.0 < xc < 10.0:
            fresh.append(s)
        elif xc > 16.0:
            old.append(s)
    assert not any(sim.status(0).values()), sim.status(0)
    assert 0.02 < np.mean(fresh) < 0.05, np.mean(fresh)
    assert np.mean(old) > 0.06, (np.mean(fresh), np.mean(old))
