"""``EnvConfig``: a frozen dataclass whose numeric fields carry unit and range, validated once."""
import dataclasses
import math

import gymnasium as gym
import pytest

import tracked_env  # noqa: F401  (registers the env)
from tracked_env.config import EnvConfig
from tracked_env.params import VehicleParams, describe


def test_frozen_with_derived_values_and_replace():
    cfg = EnvConfig(terrain="flat_rigid", episode_seconds=1.0, control_dt=0.02, sim_dt=1e-3, preview=True,
                    preview_points=4, previous_action=True, actuator_force_max=3000.0)
    assert (cfg.n_sub, cfg.max_steps, cfg.n_obs) == (20, 50, 37 + 8 + 8)
    assert cfg.vehicle.actuator_force_max == 3000.0 and cfg.fixed_terrain is None and len(cfg.samplers) == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.max_steps = 3
    capped = dataclasses.replace(cfg, max_episode_steps=7)
    assert capped.max_steps == 7 and cfg.max_steps == 50
    assert capped.vehicle == cfg.vehicle and capped.reward_weights == cfg.reward_weights
    assert dataclasses.replace(cfg, max_episode_steps=10 ** 6).max_steps == 50
    assert cfg.replace(episode_seconds=2.0).max_steps == 100


def test_numeric_fields_carry_unit_and_range_and_describe_prints_them():
    units = {f.name: f.metadata["unit"] for f in dataclasses.fields(EnvConfig) if "unit" in f.metadata}
    assert units["target_speed"] == "m/s" and units["sim_dt"] == "s" and units["tilt_limit"] == "rad"
    text = describe(EnvConfig(terrain="flat_rigid"))
    assert "target_speed" in text and "[0, 20]" in text


@pytest.mark.parametrize("kw, words", [
    (dict(target_speed=21.0), ["TrackedVehicleEnv.target_speed", "[0.0, 20.0]"]),
    (dict(control_dt=5e-4), ["control_dt", "[0.002, 1.0]"]),        # at least sim_dt (2 ms)
    (dict(preview_points=2.0), ["preview_points", "integer in [1, 100]"]),
    (dict(actuator_force_max=math.nan), ["actuator_force_max"]),
    (dict(max_episode_steps=0), ["max_episode_steps", "[1, 1000000000]"]),
    (dict(vehicle=VehicleParams(), actuator_bandwidth=0.01), ["actuator_bandwidth", "range"]),
])
def test_bad_values_name_the_field_and_the_range(kw, words):
    with pytest.raises(ValueError) as e:
        EnvConfig(terrain="flat_rigid", **kw)
    for w in words:
        assert w in str(e.value)


def test_owner_names_the_class_and_the_vector_env_caps_the_episode():
    with pytest.raises(ValueError, match="TrackedVectorEnv.target_speed"):
        gym.make_vec("TrackedVehicle-v0", num_envs=2, vectorization_mode="vector_entry_point", target_speed=-1.0)
    from tracked_env.vector import TrackedVectorEnv
    venv = TrackedVectorEnv(2, terrain="flat_rigid", episode_seconds=1.0, max_episode_steps=5)
    assert venv.cfg.max_steps == 5 and venv.cfg.owner == "TrackedVectorEnv"
    with pytest.raises(ValueError, match="max_episode_steps"):
        TrackedVectorEnv(2, terrain="flat_rigid", max_episode_steps=0)
