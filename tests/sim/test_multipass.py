"""Multi-pass soil: ruts persist, compacted soil sinks less, harder wheels deepen the rut, no spring-back of the
surface; Wong's unload/reload line stiffens with the rut (k_u = k_0 + A_u z_u) and the soil keeps the shear
displacement of the passes before (Holm's accumulation).

The passes: the reference vehicle drives 8 s at 2 m/s from x = 3 m along the same straight line on flat sandy
loam; ruts are averaged over x = 8..14 m (the steady part of the run: the start transient of the placement
is over, and every wheel has rolled over it) along the left track's centre line.
"""
import dataclasses

import numpy as np
import pytest

from tracked_env.params import PA, VehicleParams
from tracked_env.sim.layout import OT
from tracked_env.sim.simulator import Simulator
from tracked_env.sim import soil as K
from terrains import SOILS, Terrain

S = SOILS["sandy_loam"]
B = VehicleParams().track_width
KEQ = S.k_eq(B)
WINDOW = (8.0, 14.0)
Y = 0.5 * VehicleParams().track_gauge


def _load_unload(p_target, rut):
    """Press a soil node quasi-statically to p_target and release it; returns (max sinkage, new rut)."""
    deltas = np.linspace(0, 0.2, 4001)
    z_max = rut
    ku = K.reload_stiffness(rut, S.n, KEQ, S.k_unload, S.A_u)
    for d in deltas:
        p, _, yl = K.soil_pressure(d, rut, S.n, KEQ, ku, False)
        if p >= p_target:
            z_max = d
            if yl:
                rut = max(rut, K.plastic_sinkage(d, p, ku, S.k_unload, S.A_u))
            break
    return z_max, rut


def test_second_pass_sinks_less_and_harder_wheel_deepens():
    z1, rut1 = _load_unload(60e3, 0.0)
    z2, rut2 = _load_unload(60e3, rut1)            # same load again: elastic reload only
    ku1 = K.reload_stiffness(rut1, S.n, KEQ, S.k_unload, S.A_u)
    assert rut1 > 0
    assert z2 <= z1 + 1e-4                          # the second pass goes no deeper than the first
    assert z2 - rut1 == pytest.approx(60e3 / ku1, abs=1e-4)   # its sinkage is the elastic reload
    assert ku1 == pytest.approx(S.k_unload + S.A_u * z1, rel=2e-3)   # along Wong's line through z_u
    assert rut2 == pytest.approx(rut1, abs=1e-8)    # ... and no plastic sinkage (k_u from the rut: 4e-5)
    z3, rut3 = _load_unload(30e3, rut1)            # a lighter wheel leaves the rut as it is
    assert rut3 == rut1
    z4, rut4 = _load_unload(120e3, rut1)           # a harder wheel deepens it
    assert rut4 > rut1


def _drive(terrain, x0=3.0, seconds=3.0, speed=2.0, vehicle=None, record=False, towed=False):
    """Drive (or, towed, hold the hull at ``speed`` with free sprockets) along +x; returns the simulator, the
    ruts after every 0.05 s (record) and the mean compaction resistance (normal drag, both sides) and
    dynamometer force while the hull's CG is over the window shifted by 2.5 m (the middle of the track)."""
    sim = Simulator(terrain, vehicle)
    sim.place(x=x0, speed=speed)
    if towed:
        sim.command(speed=speed, mode=3, hold=True)
    else:
        sim.command(speed=speed)
    ruts, drag, hold, xs = [], [], [], []
    for _ in range(int(seconds / 0.05)):
        out = sim.step(n_substeps=50)
        if record:
            ruts.append(terrain.state.dense().copy())
        xs.append(sim.state[0, 0])
        drag.append(out[0, OT.normal_drag] + out[0, OT.normal_drag + 1])
        hold.append(out[0, OT.hold_force])
    assert not sim.status()["diverged"]
    xs = np.array(xs)
    m = (xs > WINDOW[0] + 2.5) & (xs < WINDOW[1] + 2.5)
    return sim, ruts, (float(np.mean(np.array(drag)[m])) if m.any() else None,
                       float(np.mean(np.array(hold)[m])) if m.any() else None)


def _rut(terrain):
    return float(np.mean([terrain.rut_at(x, Y) for x in np.arange(WINDOW[0], WINDOW[1], 0.1)]))


def test_ruts_recorded_persist_and_never_rise():
    t = Terrain.flat("sandy_loam", length_m=40)
    _, ruts, _ = _drive(t, record=True)
    depth = [t.rut_at(x, Y) for x in np.arange(4.0, 7.5, 0.25)]
    assert min(depth) > 0.003                        # a rut along the path
    assert abs(t.rut_at(5.0, 0.0)) == 0.0            # none between the tracks
    for a, b in zip(ruts, ruts[1:]):
        assert np.all(b >= a)                        # the surface never rises back


def test_second_traversal_of_the_same_ruts_adds_less_sinkage():
    t = Terrain.flat("sandy_loam", length_m=40)
    xs = np.arange(5.0, 7.0, 0.25)
    _drive(t)
    first = np.array([t.rut_at(x, Y) for x in xs])
    kept = t.state.copy()
    _drive(t)                                        # same path, state kept
    second = np.array([t.rut_at(x, Y) for x in xs])
    assert np.all(second >= first)
    assert np.mean(second - first) < 0.5 * np.mean(first)
    # copy and reset
    assert np.all(kept.dense() >= 0)
    t.reset_state()
    assert t.state.dense().max() == 0.0 and kept.dense().max() > 0.0


def _bekker_compaction(z_before, z_after, sp=S, b=B):
    """Bekker's compaction resistance of the two tracks [N] sinking the soil from z_before to z_after [m]: the
    work per metre of travel b int p dz along the virgin curve (Wong, Theory of Ground Vehicles, Sec. 2.4:
    R_c = b k_eq z^(n+1) / (n+1) for the first pass; a pass in a rut does only the work of the new sinkage)."""
    keq = sp.k_eq(b)
    return 2.0 * b * keq * (z_after ** (sp.n + 1) - z_before ** (sp.n + 1)) / (sp.n + 1)


def test_three_passes_follow_the_multipass_trend_ruts_and_motion_resistance():
    """Pass 1, 2, 3 on flat sandy loam.  Ruts: Wong's repetitive loading (Theory of Ground Vehicles, Sec.
    2.5): a reload to the pressure of the first pass stays on the elastic line, so only load peaks above the
    first pass's add plastic sinkage: with the same vehicle at the same speed those are the pass-to-pass
    differences of the dynamic wheel loads, so each later pass adds little (under 2 % of the first pass's
    rut; measured 0.35 and 0.34 mm on 39.5 mm, 0.49 and 0.50 mm on a 1 cm grid: the increments do not
    fall further because each pass's dynamic peaks are new, not because the soil forgets), and the first pass
    makes most of the rut -- the bound z3 / z1 <= 1.4 (the first pass >= ~70 % of the rut of three passes) is the multi-pass
    figure of the compaction literature (e.g. the review of Soane et al. 1981, Soil & Tillage Research 1),
    taken from memory and not confirmed here.  Motion resistance: the sinkage-based compaction resistance
    (Bekker, the work of the new sinkage) of a pass in the rut is a small fraction of the first pass's; the
    simulated horizontal normal drag is lower in the later passes too (by little: it also holds the pitch of
    the track line and the elastic reload under every wheel, which a rut does not remove)."""
    t = Terrain.flat("sandy_loam", length_m=40)
    z, drag = [], []
    for _ in range(3):
        _, _, (d, _) = _drive(t, seconds=8.0)
        z.append(_rut(t))
        drag.append(d)
    d2, d3 = z[1] - z[0], z[2] - z[1]
    assert z[0] > 0.02                                       # a 2-5 cm rut (measured 39.5 mm)
    assert 0.0 < d2 < 0.02 * z[0] and 0.0 <= d3 < 0.02 * z[0]   # (measured 0.35, 0.34 mm)
    assert 1.0 < z[2] / z[0] <= 1.4                          # (measured 1.017)
    rc = [_bekker_compaction(0.0, z[0]), _bekker_compaction(z[0], z[1]), _bekker_compaction(z[1], z[2])]
    assert rc[1] < 0.2 * rc[0] and rc[2] < 0.2 * rc[0]       # (measured 1724, 26, 25 N)
    assert drag[1] < drag[0] and drag[2] < drag[0]           # (measured 1069, 1056, 1055 N)


def test_towed_compaction_resistance_falls_after_the_first_pass():
    """Towed (free sprockets, the hull held at 2 m/s by a dynamometer): the normal pressure's horizontal drag
    (compaction and the track line's inclination) of the second and third pass in the rut falls pass by pass
    (measured 1053, 1041, 1031 N).  The total towed resistance is mostly the track's internal loss (the free
    belt's shear balances c_track w / r_s, ~1240 N) and stays level within 0.1 % (measured 2315, 2316, 2316
    N; on the 1.64 m contact before issue 13's lengthening it fell, 2375, 2355, 2352 N): what the rut saves in
    compaction the other forces along the heading take back (+14 N; not investigated here)."""
    t = Terrain.flat("sandy_loam", length_m=40)
    runs = [_drive(t, seconds=8.0, towed=True)[2] for _ in range(3)]
    drag = [r[0] for r in runs]
    hold = [r[1] for r in runs]
    assert drag[0] > 0 and drag[1] < drag[0] and drag[2] < drag[1], drag
    assert hold[0] > drag[0] and max(hold[1:]) < 1.01 * hold[0], hold


def test_heavier_vehicle_deepens_the_rut_of_a_lighter_one_a_lighter_one_does_not():
    """A 4.2 t vehicle in the rut of a 3 t one and a 5.5 t vehicle in the rut of the 4.2 t one deepen it; a
    3 t vehicle following the 4.2 t one reloads along Wong's elastic line and leaves the rut as it is:
    within 0.3 mm (1 % of the rut; measured 0.0 mm)."""
    light, ref, heavy = (VehicleParams(mass_total=m) for m in (3000.0, 4200.0, 5500.0))
    for first, second, deeper in ((light, ref, True), (ref, heavy, True), (ref, light, False)):
        t = Terrain.flat("sandy_loam", length_m=40)
        _drive(t, seconds=8.0, vehicle=first)
        z1 = _rut(t)
        _drive(t, seconds=8.0, vehicle=second)
        z2 = _rut(t)
        assert z2 >= z1
        if deeper:
            assert z2 - z1 > 0.2 * z1, (first.mass_total, second.mass_total, z1, z2)
        else:
            assert z2 - z1 <= 3e-4, (z1, z2)


def _pull(terrain, slip=0.15, speed=1.5, seconds=6.0):
    """Drawbar pull at a prescribed slip: the sprockets turn for speed / (1 - slip), a dynamometer holds the
    hull at ``speed``; returns the mean pull [N] over x = 8..12.5 m."""
    sim = Simulator(terrain)
    sim.place(x=3.0, speed=speed)
    sim.command(speed=speed, mode=2, hold=True, sprocket_speed=speed / (1.0 - slip) / sim.params[0, PA.sprocket_r])
    pull, xs = [], []
    for _ in range(int(seconds / 0.05)):
        out = sim.step(n_substeps=50)
        xs.append(sim.state[0, 0])
        pull.append(-out[0, OT.hold_force])
    assert not sim.status()["diverged"]
    xs = np.array(xs)
    return float(np.mean(np.array(pull)[(xs > 8.0) & (xs < 12.5)]))


def test_the_soil_keeps_the_shear_of_a_pass_and_the_next_pass_pulls_more_at_the_same_slip():
    """Holm's multi-pass shear: the soil behind the track keeps the shear displacement of the pass (the second
    tile pool), the next pass adds its own to it, so at the same 15 % slip it develops more drawbar pull than
    the same pass without the shear memory (measured 21.5 against 19.7 kN, +9 %); the first pass is the same
    with and without (19.3 kN)."""
    mem = Terrain.flat("sandy_loam", length_m=40)
    nomem = Terrain.flat(dataclasses.replace(S, shear_reload=0.0), length_m=40)
    p1 = [_pull(t) for t in (mem, nomem)]
    sh = mem.state.dense("shear")
    assert p1[0] == pytest.approx(p1[1], rel=1e-4) and p1[1] > 5e3 and nomem.state.dense("shear").max() == 0.0
    i_on = int(round((10.0 - mem.origin[0]) / mem.memory_cell_m))      # the memory grid's node
    j_on = int(round((Y - mem.origin[1]) / mem.memory_cell_m))
    assert sh[i_on, j_on] > 0.1                       # ~ slip x contact length, behind the track
    assert sh[i_on, int(round((0.0 - mem.origin[1]) / mem.memory_cell_m))] == 0.0     # not between the tracks
    p2 = [_pull(t) for t in (mem, nomem)]
    assert p2[0] > 1.05 * p2[1]
    # a pass reads only what passes before left: driven at low slip (the belt's shear displacement a few mm,
    # where the memory would matter most), a first pass is the same with and without it
    first = []
    for sp in (S, dataclasses.replace(S, shear_reload=0.0)):
        t = Terrain.flat(sp, length_m=40)
        sim, _, _ = _drive(t, seconds=4.0)
        first.append((sim.get("thrust").sum(), sim.get("drive_torque").sum(), _rut(t)))
    np.testing.assert_allclose(first[0], first[1], rtol=1e-6)
