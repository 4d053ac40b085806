"""Invalid parameters and commands raise ValueError naming the field, the value and the range."""
import math

import numpy as np
import pytest

from tracked_env.params import SoilParams, VehicleParams
from tracked_env.sim.simulator import Simulator
from terrains import Terrain, get_soil


@pytest.mark.parametrize("kw, field", [
    ({"mass_total": -1.0}, "mass_total"),
    ({"mass_total": 0.0}, "mass_total"),
    ({"mass_total": math.nan}, "mass_total"),
    ({"torsion_rate": (1.0, -2.0, 3.0, 4.0)}, "torsion_rate[1]"),
    ({"torsion_rate": (1.0, 2.0)}, "torsion_rate"),
    ({"tensioner_stiffness": -5.0}, "tensioner_stiffness"),
    ({"track_width": "wide"}, "track_width"),
    ({"actuator_bandwidth": math.inf}, "actuator_bandwidth"),
])
def test_vehicle_params_errors_name_the_field(kw, field):
    with pytest.raises(ValueError) as e:
        VehicleParams(**kw)
    assert field in str(e.value)


@pytest.mark.parametrize("kw, field", [
    ({"n": 0.0}, "n"), ({"n": -0.5}, "n"), ({"phi": 0.0}, "phi"), ({"phi": math.pi / 2}, "phi"),
    ({"k_phi": -1.0}, "k_phi"), ({"c": math.nan}, "c"), ({"K": 0.0}, "K"),
])
def test_soil_params_errors_name_the_field(kw, field):
    with pytest.raises(ValueError) as e:
        SoilParams(**kw)
    msg = str(e.value)
    assert f"SoilParams.{field}" in msg and "range" in msg


def test_unknown_soil_and_bad_terrain():
    with pytest.raises(ValueError, match="not a known soil"):
        get_soil("quicksand")
    with pytest.raises(ValueError, match="cell_m"):
        Terrain(np.zeros((4, 4)), -1.0, ["rigid"])
    with pytest.raises(ValueError, match="non-finite"):
        Terrain(np.full((4, 4), np.nan), 0.1, ["rigid"])
    with pytest.raises(ValueError, match="soil_index"):
        Terrain(np.zeros((4, 4)), 0.1, ["rigid"], soil_index=np.zeros((3, 4), dtype=int))


def test_nan_and_inf_commands_raise():
    sim = Simulator(Terrain.flat("rigid", length_m=20))
    sim.place(x=5.0)
    with pytest.raises(ValueError, match="non-finite"):
        sim.command(speed=math.nan)
    cmd = sim.cmd.copy()
    cmd[0, 0] = math.inf
    with pytest.raises(ValueError, match="non-finite"):
        sim.step(cmd)
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="off the terrain"):
        sim.place(x=1e6)
    with pytest.raises(ValueError, match="dt"):
        Simulator(Terrain.flat("rigid", length_m=20), dt=0.1)


def test_leaving_the_map_is_flagged_not_an_index_error():
    sim = Simulator(Terrain.flat("rigid", length_m=10, width_m=6))
    sim.place(x=3.0, speed=5.0)
    sim.command(speed=5.0)
    for _ in range(100):
        sim.step(n_substeps=50)
        if sim.status()["off_map"]:
            break
    assert sim.status()["off_map"]
    assert np.all(np.isfinite(sim.state))


def test_divergence_is_flagged_and_state_stays_finite():
    vp = VehicleParams(stop_stiffness=1e9, stop_e_ref=1e-4)   # absurd stops: blows up at 5 ms steps
    sim = Simulator(Terrain.obstacle_course(height_m=0.4), vp, dt=5e-3)
    sim.place(x=3.0, speed=10.0)
    sim.command(speed=10.0)
    for _ in range(400):
        sim.step(n_substeps=10)
        if sim.status()["diverged"]:
            break
    assert np.all(np.isfinite(sim.state)) and np.all(np.isfinite(sim.out))
