"""``TrackedVehicle-v0``: active suspension of a tracked vehicle on randomised deformable terrain.

A thin adapter over ``tracked_env.sim``: the action is scaled to the 8 actuator force commands, the kernel
runs ``control_dt / sim_dt`` substeps (actuator lag, ISO 2631-1 weighting of the seat accelerations and
everything else at the simulator rate), then the observation is built, the reward terms are weighted and
summed, and termination is decided.  A pure-pursuit driver follows the terrain's course at the target speed;
the agent controls only the suspension.

Observation (float32, all scaled to roughly [-1, 1], clipped to [-10, 10]; the fields by name in
``tracked_env.observation.OBS``, this table is checked against its ``OBS_FIELDS``):

| index | quantity | unit | scaling |
|---|---|---|---|
| 0 | `hull_vz`: hull vertical velocity (world z) | m/s | / 1 |
| 1 | `roll`: roll angle (ZYX Euler angles) | rad | / 0.2 |
| 2 | `pitch`: pitch angle (ZYX Euler angles) | rad | / 0.2 |
| 3 | `roll_rate`: roll rate (body x) | rad/s | / 1 |
| 4 | `pitch_rate`: pitch rate (body y) | rad/s | / 1 |
| 5..7 | `seat_acc`: seat acceleration x, y, z (hull frame, no gravity) | m/s^2 | / 5 |
| 8 | `forward_speed`: forward speed | m/s | / 10 |
| 9..18 | `stroke`: wheel strokes, left wheels 1-5 then right (+ bump) | m | / 0.1 |
| 19..28 | `stroke_rate`: wheel stroke rates | m/s | / 0.5 |
| 29..36 | `actuator_force`: actuator forces, left stations 1-4 then right | N | / force limit |
| 37.. | `preview`: (preview=True) terrain height ahead of the left then the right track above the hull's ground line, `preview_points` points `preview_step_m` apart | m | / 0.2 |
| .. | `previous_action`: (previous_action=True) the previous action | - | / 1 |

Action: ``Box(-1, 1, (8,))``, times the actuator force limit [N], positive pushes the wheel down (hull up);
values outside the box are clipped; NaN or inf raise ValueError.

Reward: the sum of the named terms in ``info["reward_terms"]`` (each already multiplied by its weight,
``reward_weights`` overrides the defaults in ``DEFAULT_REWARD_WEIGHTS``; the terms in ``tracked_env.reward``):
``seat_vertical`` -Wk-weighted seat z acceleration squared (mean over the step) [(m/s^2)^2];
``seat_horizontal`` -Wd-weighted x and y, squared; ``roll_acc`` / ``pitch_acc`` -We-weighted angular
accelerations squared (weights 0.63^2 and 0.40^2: ISO 2631-1's comfort factors, so these four terms make
-a_v^2); ``roll_angle`` / ``pitch_angle`` -angle squared [rad^2]; ``effort`` -mean squared action;
``bump_stop`` -stop impulse per step [kN s].

Comfort point (``comfort_point``): ``"floor"`` weights the seat point's own vertical acceleration (the
seat base on the hull), ``"cushion"`` the occupant interface behind the seat cushion's transmissibility
(``VehicleParams.seat_cushion``, its ``seat_cushion_frequency`` and ``seat_cushion_damping``); None (default):
the vehicle's own setting, the floor by default.  It changes the z axis of ``info["iso_ms"]`` / ``iso_q4``, the
``seat_vertical`` term and the episode metrics' z and a_v, not the physics nor the observation (the
``seat_acc`` sensor stays on the floor); ``info["comfort_point"]`` and the episode metrics' ``comfort_point``
say which.

Termination: roll or pitch beyond ``tilt_limit`` (rollover), leaving the terrain map, or a diverged
simulation (``info["diverged"] = True``; the observation stays finite).  Truncation: ``episode_seconds``.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tracked_env.batch import VehicleBatch
from tracked_env.config import EnvConfig, check_action, check_seed
from tracked_env.observation import N_BASE_OBS, OBS, OBS_LIMIT
from tracked_env.params import VehicleParams
from tracked_env.reward import DEFAULT_REWARD_WEIGHTS, TERMS

__all__ = ["DEFAULT_REWARD_WEIGHTS", "N_BASE_OBS", "OBS", "OBS_LIMIT", "TERMS", "TrackedVehicleEnv"]


class TrackedVehicleEnv(gym.Env):
    """See the module docstring for the spaces and the reward.  The vehicle is a batch of one
    (``tracked_env.batch.VehicleBatch``), through the same kernels and the same code as each sub-env of
    ``tracked_env.vector``."""

    # render_fps is the control rate (a frame per step): the instance's metadata carries its own control_dt
    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, terrain: Any = "mixed_offroad", target_speed: float = 5.0, episode_seconds: float = 30.0,
                 control_dt: float = 0.02, sim_dt: float = 2e-3, actuator_force_max: float | None = None,
                 actuator_bandwidth: float | None = None, reward_weights: dict | None = None,
                 obs_noise: float = 0.0, preview: bool = False, preview_points: int = 10,
                 preview_step_m: float = 0.5, previous_action: bool = False, tilt_limit: float = 0.8,
                 vehicle: VehicleParams | None = None, split: str = "train", terrain_seed: int = 0,
                 render_mode: str | None = None, episodes_per_terrain: int = 1, comfort_point: str | None = None,
                 soil_functions: str = "lut", memory_refine: int | None = None):
        super().__init__()
        cfg = EnvConfig("TrackedVehicleEnv", terrain=terrain, target_speed=target_speed,
                        episode_seconds=episode_seconds, control_dt=control_dt, sim_dt=sim_dt,
                        actuator_force_max=actuator_force_max, actuator_bandwidth=actuator_bandwidth,
                        reward_weights=reward_weights, obs_noise=obs_noise, preview=preview,
                        preview_points=preview_points, preview_step_m=preview_step_m,
                        previous_action=previous_action, tilt_limit=tilt_limit, vehicle=vehicle, split=split,
                        terrain_seed=terrain_seed, comfort_point=comfort_point, soil_functions=soil_functions,
                        memory_refine=memory_refine)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"TrackedVehicleEnv.render_mode = {render_mode!r}; valid: {self.metadata['render_modes']}")
        self.cfg = cfg
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / cfg.control_dt}
        for name in ("target_speed", "episode_seconds", "control_dt", "sim_dt", "n_sub", "obs_noise",
                     "tilt_limit", "preview", "preview_points", "preview_step_m", "previous_action", "vehicle",
                     "reward_weights", "max_steps"):
            setattr(self, name, getattr(cfg, name))
        self.observation_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, (cfg.n_obs,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (8,), dtype=np.float32)
        # episodes_per_terrain > 1: a drawn terrain serves that many episodes (fresh soil each time unless
        # keep_ruts), which saves its generation (0.2-0.6 s) on all but the first
        self.batch = VehicleBatch(cfg, 1, episodes_per_terrain=episodes_per_terrain)

    @property
    def sim(self):
        return self.batch.sim

    @property
    def terrain(self):
        return self.batch.terrain_of(0)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = self.batch.check_options(options)
        super().reset(seed=check_seed(seed))
        self.batch.reset([0], [self.np_random], options)
        return self._observation(), self._info(None)

    def step(self, action):
        if self.batch.sim is None or self.batch.slot_of[0] < 0:
            raise RuntimeError("TrackedVehicleEnv.step called before reset")
        a = check_action(action, None)
        reward, term, trunc, terms, flags = self.batch.step(a[None, :])
        info = self._info({k: float(v[0]) for k, v in terms.items()})
        info.update({k: bool(v[0]) for k, v in flags.items()})
        return self._observation(), float(reward[0]), bool(term[0]), bool(trunc[0]), info

    def _observation(self) -> np.ndarray:
        return self.batch.observe([self.np_random])[0]

    def _info(self, terms: dict | None) -> dict:
        info = self.batch.info_row(0)
        info["reward_terms"] = dict(terms) if terms is not None else {k: 0.0 for k in TERMS}
        info["dt"] = self.control_dt
        info["comfort_point"] = self.cfg.comfort_at       # where iso_ms / iso_q4 z are measured
        return info

    def render(self):
        if self.render_mode != "rgb_array" or self.batch.sim is None:
            return None
        from tracked_env.render import frame
        return frame(self.sim, self.terrain, self.vehicle)

    def close(self):
        pass
