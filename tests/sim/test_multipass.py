"""Multi-pass soil: ruts persist, compacted soil sinks less, harder wheels deepen the rut, no spring-back."""
import numpy as np
import pytest

from tracked_env.params import VehicleParams
from tracked_env.sim.simulator import Simulator
from tracked_env.sim import soil as K
from terrains import SOILS, Terrain

S = SOILS["sandy_loam"]
B = 0.3
KEQ = S.k_eq(B)


def _load_unload(p_target, rut, steps=400):
    """Press a soil node quasi-statically to p_target and release it; returns (max sinkage, new rut)."""
    deltas = np.linspace(0, 0.2, 4001)
    z_max = rut
    for d in deltas:
        p, _, yl = K.soil_pressure(d, rut, S.n, KEQ, S.k_unload, False)
        if p >= p_target:
            z_max = d
            if yl:
                rut = max(rut, d - p / S.k_unload)
            break
    return z_max, rut


def test_second_pass_sinks_less_and_harder_wheel_deepens():
    z1, rut1 = _load_unload(60e3, 0.0)
    z2, rut2 = _load_unload(60e3, rut1)            # same load again: elastic reload only
    assert rut1 > 0
    assert z2 <= z1 + 1e-4                          # the second pass goes no deeper than the first
    assert z2 - rut1 == pytest.approx(60e3 / S.k_unload, abs=1e-4)   # its sinkage is the elastic reload
    assert rut2 == rut1                             # ... and no plastic sinkage
    z3, rut3 = _load_unload(30e3, rut1)            # a lighter wheel leaves the rut as it is
    assert rut3 == rut1
    z4, rut4 = _load_unload(120e3, rut1)           # a harder wheel deepens it
    assert rut4 > rut1


def _drive(terrain, x0, seconds=3.0, speed=2.0, vehicle=None):
    sim = Simulator(terrain, vehicle)
    sim.place(x=x0, speed=speed)
    sim.command(speed=speed)
    ruts = []
    for _ in range(int(seconds / 0.05)):
        sim.step(n_substeps=50)
        ruts.append(terrain.state.dense().copy())
    assert not sim.status()["diverged"]
    return sim, ruts


def test_ruts_recorded_persist_and_never_rise():
    t = Terrain.flat("sandy_loam", length_m=40)
    _, ruts = _drive(t, 3.0)
    y = 0.5 * VehicleParams().track_gauge
    depth = [t.rut_at(x, y) for x in np.arange(4.0, 7.5, 0.25)]
    assert min(depth) > 0.003                        # a rut along the path
    assert abs(t.rut_at(5.0, 0.0)) == 0.0            # none between the tracks
    for a, b in zip(ruts, ruts[1:]):
        assert np.all(b >= a)                        # the surface never rises back


def test_second_traversal_of_the_same_ruts_adds_less_sinkage():
    t = Terrain.flat("sandy_loam", length_m=40)
    y = 0.5 * VehicleParams().track_gauge
    xs = np.arange(5.0, 7.0, 0.25)
    _drive(t, 3.0)
    first = np.array([t.rut_at(x, y) for x in xs])
    kept = t.state.copy()
    _drive(t, 3.0)                                   # same path, state kept
    second = np.array([t.rut_at(x, y) for x in xs])
    assert np.all(second >= first)
    assert np.mean(second - first) < 0.5 * np.mean(first)
    # copy and reset
    assert np.all(kept.dense() >= 0)
    t.reset_state()
    assert t.state.dense().max() == 0.0 and kept.dense().max() > 0.0


def test_heavier_vehicle_deepens_the_rut_of_a_lighter_one():
    t = Terrain.flat("sandy_loam", length_m=40)
    y = 0.5 * VehicleParams().track_gauge
    xs = np.arange(5.0, 7.0, 0.25)
    light = VehicleParams(mass_total=3000.0)
    _drive(t, 3.0, vehicle=light)
    first = np.array([t.rut_at(x, y) for x in xs])
    _drive(t, 3.0)                                   # the 4.2 t vehicle over the 3 t vehicle's rut
    second = np.array([t.rut_at(x, y) for x in xs])
    assert np.mean(second - first) > 0.2 * np.mean(first)
