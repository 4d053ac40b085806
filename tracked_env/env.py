"""``TrackedVehicle-v0``: active suspension of a tracked vehicle on randomised deformable terrain.

A thin adapter over ``tracked_env.sim``: the action is scaled to the 8 actuator force commands, the kernel
runs ``control_dt / sim_dt`` substeps (actuator lag, ISO 2631-1 weighting of the seat accelerations and
everything else at the simulator rate), then the observation is built, the reward terms are weighted and
summed, and termination is decided.  A pure-pursuit driver follows the terrain's course at the target speed;
the agent controls only the suspension.

Observation (float32, all scaled to roughly [-1, 1], clipped to [-10, 10]):

| index | quantity | unit | scaling |
|---|---|---|---|
| 0 | hull vertical velocity (world z) | m/s | / 1 |
| 1, 2 | roll, pitch | rad | / 0.2 |
| 3, 4 | roll rate, pitch rate (body) | rad/s | / 1 |
| 5, 6, 7 | seat acceleration x, y, z (hull frame, no gravity) | m/s^2 | / 5 |
| 8 | forward speed | m/s | / 10 |
| 9..18 | wheel strokes, left wheels 1-5 then right (+ bump) | m | / 0.1 |
| 19..28 | wheel stroke rates | m/s | / 0.5 |
| 29..36 | actuator forces, left stations 1-4 then right | N | / force limit |
| 37.. | (preview=True) terrain height ahead of the left and right track, relative to the hull's ground line, at `preview_points` points `preview_step_m` apart | m | / 0.2 |
| .. | (previous_action=True) the previous action | - | 1 |

Action: ``Box(-1, 1, (8,))``, times the actuator force limit [N], positive pushes the wheel down (hull up);
values outside the box are clipped; NaN or inf raise ValueError.

Reward: the sum of the named terms in ``info["reward_terms"]`` (each already multiplied by its weight,
``reward_weights`` overrides the defaults in ``DEFAULT_REWARD_WEIGHTS``):
``seat_vertical`` -Wk-weighted seat z acceleration squared (mean over the step) [(m/s^2)^2];
``seat_horizontal`` -Wd-weighted x and y, squared; ``roll_acc`` / ``pitch_acc`` -We-weighted angular
accelerations squared (weights 0.63^2 and 0.40^2: ISO 2631-1's comfort factors, so these four terms make
-a_v^2); ``roll_angle`` / ``pitch_angle`` -angle squared [rad^2]; ``effort`` -mean squared action;
``bump_stop`` -stop impulse per step [kN s].

Termination: roll or pitch beyond ``tilt_limit`` (rollover), leaving the terrain map, or a diverged
simulation (``info["diverged"] = True``; the observation stays finite).  Truncation: ``episode_seconds``.
"""
from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tracked_env.params import VehicleParams
from tracked_env.sim import Simulator
from tracked_env.sim import layout as L
from tracked_env.sim.driver import PathFollower

DEFAULT_REWARD_WEIGHTS = {
    "seat_vertical": 1.0, "seat_horizontal": 1.0, "roll_acc": 0.63 ** 2, "pitch_acc": 0.40 ** 2,
    "roll_angle": 1.0, "pitch_angle": 1.0, "effort": 0.01, "bump_stop": 0.1,
}
N_BASE_OBS = 37
OBS_LIMIT = 10.0


def _check_number(name: str, v: Any, lo: float, hi: float, lo_open: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
        raise ValueError(f"TrackedVehicleEnv.{name} = {v!r} must be a finite number in [{lo}, {hi}]")
    if v < lo or v > hi or (lo_open and v == lo):
        raise ValueError(f"TrackedVehicleEnv.{name} = {v!r} is outside the valid range "
                         f"{'(' if lo_open else '['}{lo}, {hi}]")
    return float(v)


class TrackedVehicleEnv(gym.Env):
    """See the module docstring for the spaces and the reward."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, terrain: Any = "mixed_offroad", target_speed: float = 5.0, episode_seconds: float = 30.0,
                 control_dt: float = 0.02, sim_dt: float = 1e-3, actuator_force_max: float | None = None,
                 actuator_bandwidth: float | None = None, reward_weights: dict | None = None,
                 obs_noise: float = 0.0, preview: bool = False, preview_points: int = 10,
                 preview_step_m: float = 0.5, previous_action: bool = False, tilt_limit: float = 0.8,
                 vehicle: VehicleParams | None = None, split: str = "train", terrain_seed: int = 0,
                 render_mode: str | None = None):
        super().__init__()
        from terrains import PRESETS, Terrain, TerrainConfig, TerrainSampler
        self.target_speed = _check_number("target_speed", target_speed, 0.0, 20.0)
        self.episode_seconds = _check_number("episode_seconds", episode_seconds, 0.1, 3600.0)
        self.sim_dt = _check_number("sim_dt", sim_dt, 1e-4, 3e-3)
        self.control_dt = _check_number("control_dt", control_dt, self.sim_dt, 1.0)
        n_sub = self.control_dt / self.sim_dt
        if abs(n_sub - round(n_sub)) > 1e-6:
            raise ValueError(f"TrackedVehicleEnv.control_dt = {control_dt} must be a whole multiple of "
                             f"sim_dt = {sim_dt}")
        self.n_sub = int(round(n_sub))
        self.obs_noise = _check_number("obs_noise", obs_noise, 0.0, 1.0)
        self.tilt_limit = _check_number("tilt_limit", tilt_limit, 0.05, 1.5)
        if not isinstance(preview, bool) or not isinstance(previous_action, bool):
            raise ValueError("TrackedVehicleEnv.preview and previous_action must be bools")
        self.preview = preview
        self.previous_action = previous_action
        if isinstance(preview_points, bool) or not isinstance(preview_points, (int, np.integer)) or \
                not 1 <= preview_points <= 100:
            raise ValueError(f"TrackedVehicleEnv.preview_points = {preview_points!r} must be an integer in [1, 100]")
        self.preview_points = int(preview_points)
        self.preview_step_m = _check_number("preview_step_m", preview_step_m, 0.05, 10.0)
        vp = vehicle if vehicle is not None else VehicleParams()
        if not isinstance(vp, VehicleParams):
            raise ValueError(f"TrackedVehicleEnv.vehicle must be VehicleParams, got {type(vp).__name__}")
        changes = {}
        if actuator_force_max is not None:
            changes["actuator_force_max"] = _check_number("actuator_force_max", actuator_force_max, 0.0, 1e5,
                                                          lo_open=True)
        if actuator_bandwidth is not None:
            changes["actuator_bandwidth"] = _check_number("actuator_bandwidth", actuator_bandwidth, 0.1, 1e3)
        self.vehicle = vp.replace(**changes) if changes else vp
        self.reward_weights = dict(DEFAULT_REWARD_WEIGHTS)
        if reward_weights is not None:
            if not isinstance(reward_weights, dict):
                raise ValueError("TrackedVehicleEnv.reward_weights must be a dict of term -> weight")
            unknown = sorted(set(reward_weights) - set(DEFAULT_REWARD_WEIGHTS))
            if unknown:
                raise ValueError(f"TrackedVehicleEnv.reward_weights: unknown term(s) {unknown}; valid: "
                                 f"{sorted(DEFAULT_REWARD_WEIGHTS)}")
            for k, v in reward_weights.items():
                self.reward_weights[k] = _check_number(f"reward_weights[{k!r}]", v, 0.0, 1e6)
        if split not in ("train", "test"):
            raise ValueError(f"TrackedVehicleEnv.split = {split!r}; valid: 'train', 'test'")
        if isinstance(terrain, Terrain):
            self._fixed_terrain, self.sampler, self.samplers = terrain, None, []
        elif isinstance(terrain, TerrainSampler):
            self._fixed_terrain, self.sampler = None, terrain
            self.samplers = [terrain]
        elif isinstance(terrain, (str, TerrainConfig)) or (isinstance(terrain, (list, tuple)) and terrain):
            names = list(terrain) if isinstance(terrain, (list, tuple)) else [terrain]
            for nm in names:
                if isinstance(nm, str) and nm not in PRESETS:
                    raise ValueError(f"TrackedVehicleEnv.terrain = {nm!r} is not a preset; valid: {sorted(PRESETS)}")
                if not isinstance(nm, (str, TerrainConfig)):
                    raise ValueError(f"TrackedVehicleEnv.terrain list entries must be preset names or "
                                     f"TerrainConfig, got {type(nm).__name__}")
            self._fixed_terrain = None
            # one seed stream per preset of the list; each episode picks a preset with np_random
            self.samplers = [TerrainSampler(nm, seed=int(terrain_seed), split=split) for nm in names]
            self.sampler = self.samplers[0]
        else:
            raise ValueError("TrackedVehicleEnv.terrain must be a preset name, a TerrainConfig, a TerrainSampler "
                             f"or a Terrain, got {type(terrain).__name__}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"TrackedVehicleEnv.render_mode = {render_mode!r}; valid: {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.max_steps = int(math.ceil(self.episode_seconds / self.control_dt - 1e-9))
        n_obs = N_BASE_OBS + (2 * self.preview_points if preview else 0) + (8 if previous_action else 0)
        self.observation_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, (n_obs,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (8,), dtype=np.float32)
        self.terrain = None
        self.sim: Simulator | None = None
        self._cmd = np.zeros((1, L.N_CMD))
        self._last_action = np.zeros(8)
        self._steps = 0

    # ------------------------------------------------------------------------------------------------
    def _new_terrain(self, options: dict) -> None:
        from terrains import Terrain, make
        if "terrain" in options:
            t = options["terrain"]
            if not isinstance(t, Terrain):
                raise ValueError(f"reset options['terrain'] must be a Terrain, got {type(t).__name__}")
            self.terrain = t
        elif "preset" in options:
            self.terrain = make(options["preset"], np.random.default_rng(self.np_random.integers(2 ** 62)))
        elif self._fixed_terrain is not None:
            self.terrain = self._fixed_terrain
        else:
            k = int(self.np_random.integers(len(self.samplers))) if len(self.samplers) > 1 else 0
            self.terrain = self.samplers[k].sample(int(self.np_random.integers(2 ** 31)))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        from terrains import start_pose
        options = dict(options or {})
        unknown = sorted(set(options) - {"terrain", "preset", "keep_ruts"})
        if unknown:
            raise ValueError(f"reset options: unknown key(s) {unknown}; valid: ['keep_ruts', 'preset', 'terrain']")
        keep = options.get("keep_ruts", False)
        if not isinstance(keep, bool):
            raise ValueError(f"reset options['keep_ruts'] = {keep!r} must be a bool")
        if keep and self.terrain is not None and "terrain" not in options and "preset" not in options:
            pass                                         # same terrain, its ruts as the last episode left them
        else:
            self._new_terrain(options)
            if not keep:
                self.terrain.reset_state()
        self.sim = Simulator(self.terrain, self.vehicle, dt=self.sim_dt)
        x, y, yaw = start_pose(self.terrain)
        self.sim.place(x=x, y=y, yaw=yaw, speed=self.target_speed)
        self.follower = PathFollower(self.terrain.course, lookahead_m=max(3.0, 1.0 * self.target_speed),
                                     closed=self.terrain.course_closed)
        self._cmd[:] = 0.0
        self._cmd[0, L.C_SPEED] = self.target_speed
        self._last_action = np.zeros(8)
        self._steps = 0
        self._set_steering()
        # let the suspension settle for half a second with zero actuator force (not part of the episode)
        self.sim.step(self._cmd, n_substeps=int(0.5 / self.sim_dt))
        return self._observation(), self._info(terms=None)

    def _set_steering(self) -> None:
        s = self.sim
        px, py = s.state[0, L.S_POS], s.state[0, L.S_POS + 1]
        w = self.follower.yaw_rate(px, py, s.out[0, L.O_EULER + 2], s.out[0, L.O_FWD])
        self._cmd[0, L.C_YAWRATE] = w

    def step(self, action):
        if self.sim is None:
            raise RuntimeError("TrackedVehicleEnv.step called before reset")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (8,):
            raise ValueError(f"action must have shape (8,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action has non-finite values {a}; actions must be finite numbers in [-1, 1]")
        a = np.clip(a, -1.0, 1.0)
        fmax = self.vehicle.actuator_force_max
        self._cmd[0, L.C_ACT:L.C_ACT + 8] = a * fmax
        self._set_steering()
        self.sim.step(self._cmd, n_substeps=self.n_sub)
        self._steps += 1
        out = self.sim.out[0]
        ms = out[L.O_ISO_MS:L.O_ISO_MS + 6]
        roll, pitch = out[L.O_EULER], out[L.O_EULER + 1]
        w = self.reward_weights
        terms = {k: float(v) for k, v in {
            "seat_vertical": -w["seat_vertical"] * ms[2],
            "seat_horizontal": -w["seat_horizontal"] * (ms[0] + ms[1]),
            "roll_acc": -w["roll_acc"] * ms[3],
            "pitch_acc": -w["pitch_acc"] * ms[4],
            "roll_angle": -w["roll_angle"] * roll * roll,
            "pitch_angle": -w["pitch_angle"] * pitch * pitch,
            "effort": -w["effort"] * float(np.mean(a * a)),
            "bump_stop": -w["bump_stop"] * out[L.O_STOP_I] / 1000.0,
        }.items()}
        status = self.sim.status()
        diverged = status["diverged"]
        if diverged or not all(math.isfinite(v) for v in terms.values()):
            diverged = True
            terms = {k: 0.0 for k in terms}
        reward = float(sum(terms.values()))
        rollover = bool(abs(roll) > self.tilt_limit or abs(pitch) > self.tilt_limit)
        terminated = bool(diverged or rollover or status["off_map"])
        truncated = bool(self._steps >= self.max_steps and not terminated)
        self._last_action = a
        info = self._info(terms)
        info.update(diverged=bool(diverged), rollover=rollover, off_map=status["off_map"])
        return self._observation(), reward, terminated, truncated, info

    # ------------------------------------------------------------------------------------------------
    def _observation(self) -> np.ndarray:
        s = self.sim
        st, out = s.state[0], s.out[0]
        fmax = self.vehicle.actuator_force_max
        o = np.empty(self.observation_space.shape[0])
        o[0] = st[L.S_VEL + 2]
        o[1] = out[L.O_EULER] / 0.2
        o[2] = out[L.O_EULER + 1] / 0.2
        o[3] = st[L.S_OMEGA]
        o[4] = st[L.S_OMEGA + 1]
        o[5:8] = out[L.O_SEAT:L.O_SEAT + 3] / 5.0
        o[8] = out[L.O_FWD] / 10.0
        o[9:19] = out[L.O_STROKE:L.O_STROKE + 10] / 0.1
        o[19:29] = out[L.O_STROKE_RATE:L.O_STROKE_RATE + 10] / 0.5
        o[29:37] = st[L.S_ACT:L.S_ACT + 8] / fmax
        k = N_BASE_OBS
        if self.preview:
            o[k:k + 2 * self.preview_points] = self._preview() / 0.2
            k += 2 * self.preview_points
        if self.previous_action:
            o[k:k + 8] = self._last_action
        if self.obs_noise > 0:
            o += self.np_random.normal(0.0, self.obs_noise, o.shape)
        o = np.nan_to_num(o, nan=0.0, posinf=OBS_LIMIT, neginf=-OBS_LIMIT)
        return np.clip(o, -OBS_LIMIT, OBS_LIMIT).astype(np.float32)

    def _preview(self) -> np.ndarray:
        """Surface height (with ruts) ahead of each track, relative to the hull's ground line."""
        s, t = self.sim, self.terrain
        st = s.state[0]
        yaw = s.out[0, L.O_EULER + 2]
        cx, sy = math.cos(yaw), math.sin(yaw)
        g = self.vehicle.track_gauge / 2
        z_ground = st[L.S_POS + 2] + self.vehicle.ground_z
        out = np.zeros(2 * self.preview_points)
        x0, x1, y0, y1 = t.bounds
        for side, off in enumerate((g, -g)):
            for i in range(self.preview_points):
                d = self.vehicle.road_wheel_x[0] + (i + 1) * self.preview_step_m
                px = st[L.S_POS] + d * cx - off * sy
                py = st[L.S_POS + 1] + d * sy + off * cx
                if x0 <= px <= x1 and y0 <= py <= y1:
                    out[side * self.preview_points + i] = t.surface(px, py) - z_ground
        return out

    def _info(self, terms: dict | None) -> dict:
        out = self.sim.out[0]
        info = {
            "reward_terms": dict(terms) if terms is not None else {k: 0.0 for k in DEFAULT_REWARD_WEIGHTS},
            "iso_ms": out[L.O_ISO_MS:L.O_ISO_MS + 6].copy(),
            "iso_q4": out[L.O_ISO_Q4:L.O_ISO_Q4 + 6].copy(),
            "roll": float(out[L.O_EULER]), "pitch": float(out[L.O_EULER + 1]),
            "actuator_energy": float(out[L.O_ACT_E]), "stop_impulse": float(out[L.O_STOP_I]),
            "forward_speed": float(out[L.O_FWD]), "x": float(self.sim.state[0, L.S_POS]),
            "y": float(self.sim.state[0, L.S_POS + 1]), "dt": self.control_dt,
        }
        return info

    # ------------------------------------------------------------------------------------------------
    def render(self):
        if self.render_mode != "rgb_array" or self.sim is None:
            return None
        from tracked_env.render import frame
        return frame(self.sim, self.terrain, self.vehicle)

    def close(self):
        self.sim = None
