"""Property-based: over the valid parameter ranges and arbitrary action sequences, no observation or reward is
ever NaN or infinite, and a diverged simulation ends its episode with ``info["diverged"]``."""
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from terrains import Terrain
from tracked_env.env import TrackedVehicleEnv
from tracked_env.params import SoilParams, VehicleParams

SETTINGS = settings(max_examples=80, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
STEPS = 40


def log_uniform(lo, hi):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0 ** e)


def _rollout(env, actions):
    o, _ = env.reset(seed=0)
    assert np.all(np.isfinite(o))
    for a in actions:
        o, r, term, trunc, info = env.step(a)
        assert np.all(np.isfinite(o)) and o.dtype == np.float32, o
        assert math.isfinite(r)
        assert all(math.isfinite(v) for v in info["reward_terms"].values())
        if info["diverged"]:
            assert term
        if term or trunc:
            return info
    return info


vehicles = st.builds(
    VehicleParams,
    mass_total=log_uniform(1000.0, 1e5),            # above the unsprung mass (a cross-field check)
    torsion_rate=st.tuples(*[log_uniform(10.0, 1e7)] * 4),
    stop_stiffness=log_uniform(1.0, 1e9),
    stop_e_ref=log_uniform(1e-4, 1.0),
    track_stiffness=log_uniform(1e3, 1e10),
    tensioner_stiffness=log_uniform(1e2, 1e9),
    actuator_force_max=log_uniform(1.0, 1e6),
    actuator_bandwidth=log_uniform(0.01, 1e4),
    drive_torque_max=log_uniform(1.0, 1e7),
    arm_angle_static=st.floats(-1.5, 1.5),
)


@SETTINGS
@given(vp=vehicles, seed=st.integers(0, 2 ** 31))
def test_any_valid_vehicle_any_actions_never_nan(vp, seed):
    env = TrackedVehicleEnv(terrain=Terrain.flat("sandy_loam", length_m=40), vehicle=vp, episode_seconds=2.0,
                            target_speed=5.0)
    actions = np.random.default_rng(seed).uniform(-1, 1, (STEPS, 8))
    _rollout(env, actions)


_deformable = st.builds(
    SoilParams,
    n=st.floats(0.05, 3.0),
    k_c=st.one_of(st.just(0.0), log_uniform(1.0, 1e9)),
    k_phi=log_uniform(1e2, 1e12),
    c=st.one_of(st.just(0.0), log_uniform(1.0, 1e6)),
    phi=st.floats(0.01, 1.5),
    K=log_uniform(1e-4, 1.0),
    k_unload=log_uniform(1e3, 1e12),
    damping=st.one_of(st.just(0.0), log_uniform(1.0, 1e9)),
    rigid=st.just(False),
)
_rigid = st.builds(SoilParams, n=st.just(1.0), k_phi=log_uniform(1e5, 1e12), damping=log_uniform(1.0, 1e9),
                   phi=st.floats(0.01, 1.5), rigid=st.just(True))
soils = st.one_of(_deformable, _rigid)


@SETTINGS
@given(soil=soils, speed=st.floats(0.0, 20.0))
def test_any_valid_soil_and_speed_never_nan(soil, speed):
    env = TrackedVehicleEnv(terrain=Terrain.flat(soil, length_m=60), episode_seconds=2.0, target_speed=speed)
    _rollout(env, np.zeros((STEPS, 8)))


@SETTINGS
@given(actions=arrays(np.float64, (STEPS, 8), elements=st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)),
       preset=st.sampled_from(["rigid_obstacles", "sandy_loam", "snow"]))
def test_any_action_sequence_never_nan(actions, preset):
    env = _ENVS.setdefault(preset, TrackedVehicleEnv(terrain=preset, episode_seconds=2.0, preview=True,
                                                     previous_action=True, obs_noise=0.01))
    _rollout(env, actions)


_ENVS: dict = {}


@SETTINGS
@given(bad=st.sampled_from([math.nan, math.inf, -math.inf]), k=st.integers(0, 7), step=st.integers(0, 5))
def test_non_finite_actions_always_raise_and_leave_the_env_usable(bad, k, step):
    env = _ENVS.setdefault("flat", TrackedVehicleEnv(terrain="flat_rigid", episode_seconds=2.0))
    env.reset(seed=0)
    for _ in range(step):
        env.step(np.zeros(8))
    a = np.zeros(8)
    a[k] = bad
    try:
        env.step(a)
        raise AssertionError("no error")
    except ValueError as e:
        assert "non-finite" in str(e)
    o, r, *_ = env.step(np.zeros(8))
    assert np.all(np.isfinite(o)) and math.isfinite(r)


def test_a_diverging_vehicle_is_flagged_and_ends_the_episode():
    """Parameters valid one by one but unstable together at the largest step: detected, never NaN."""
    bad = VehicleParams(stop_stiffness=1e9, stop_e_ref=1e-4, torsion_rate=(1e7,) * 4, mass_road_wheel=0.5)
    env = TrackedVehicleEnv(terrain="rigid_obstacles", vehicle=bad, sim_dt=3e-3, control_dt=0.03,
                            target_speed=12.0, tilt_limit=1.5)
    info = _rollout(env, np.random.default_rng(0).uniform(-1, 1, (2000, 8)))
    assert info["diverged"]
