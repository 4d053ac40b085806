"""The environment logic for N vehicles at once: what the single env and the vector envs share.

``EnvConfig`` validates the constructor arguments once.  ``VehicleBatch`` owns one ``Simulator`` with
``n_envs`` vehicles on a ``TerrainBank`` of ``n_terrains`` slots, and does, for any subset of vehicles,
what an env does: reset (choose a terrain, place the vehicle, settle it), step (scale actions, steer, run
the kernel, build observations, weight the reward terms, decide termination) and the per-episode ISO 2631-1
metrics.  Everything per step is numpy over the batch or one numba call; no Python loop over vehicles
except where a vehicle resets.

Terrain scheduling (vehicles that do not share a fixed terrain): every slot holds one terrain draw; a
resetting vehicle joins a slot that has started fewer than ``episodes_per_terrain`` episodes (chosen with
that vehicle's random generator); when every slot is used up, the first slot no vehicle drives on any more
gets a fresh draw.  A single env (one vehicle, one slot, one episode per terrain) thus draws a new terrain
every episode, and a batch of 256 vehicles on 16 slots draws one terrain per 16 episodes instead of one per
episode (terrain generation costs ~0.2-0.6 s; the kernel ~0.2 ms per vehicle and control step).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from tracked_env.comfort import AXES, K_COMFORT, comfort_category
from tracked_env.params import VehicleParams
from tracked_env.sim import Simulator, TerrainBank
from tracked_env.sim import layout as L
from tracked_env.sim.driver import pursuit_batch
from tracked_env.jit import njit
from tracked_env.sim.soil import bilinear, grid_cell
from tracked_env.sim.state import tile_bilinear

DEFAULT_REWARD_WEIGHTS = {
    "seat_vertical": 1.0, "seat_horizontal": 1.0, "roll_acc": 0.63 ** 2, "pitch_acc": 0.40 ** 2,
    "roll_angle": 1.0, "pitch_angle": 1.0, "effort": 0.01, "bump_stop": 0.1,
}
TERMS = tuple(DEFAULT_REWARD_WEIGHTS)
N_BASE_OBS = 37
OBS_LIMIT = 10.0
SETTLE_S = 0.5          # [s] of zero actuator force after placing a vehicle (not part of the episode)
RESET_KEYS = ("keep_ruts", "preset", "terrain")


def check_number(owner: str, name: str, v: Any, lo: float, hi: float, lo_open: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
        raise ValueError(f"{owner}.{name} = {v!r} must be a finite number in [{lo}, {hi}]")
    if v < lo or v > hi or (lo_open and v == lo):
        raise ValueError(f"{owner}.{name} = {v!r} is outside the valid range "
                         f"{'(' if lo_open else '['}{lo}, {hi}]")
    return float(v)


def check_int(owner: str, name: str, v: Any, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
        raise ValueError(f"{owner}.{name} = {v!r} must be an integer in [{lo}, {hi}]")
    return int(v)


class EnvConfig:
    """The validated arguments of ``TrackedVehicleEnv`` (see its docstring); ``owner`` names the class in
    error messages."""

    def __init__(self, owner: str = "TrackedVehicleEnv", terrain: Any = "mixed_offroad", target_speed: float = 5.0,
                 episode_seconds: float = 30.0, control_dt: float = 0.02, sim_dt: float = 1e-3,
                 actuator_force_max: float | None = None, actuator_bandwidth: float | None = None,
                 reward_weights: dict | None = None, obs_noise: float = 0.0, preview: bool = False,
                 preview_points: int = 10, preview_step_m: float = 0.5, previous_action: bool = False,
                 tilt_limit: float = 0.8, vehicle: VehicleParams | None = None, split: str = "train",
                 terrain_seed: int = 0):
        from terrains import PRESETS, Terrain, TerrainConfig, TerrainSampler
        o = owner
        self.owner = owner
        self.target_speed = check_number(o, "target_speed", target_speed, 0.0, 20.0)
        self.episode_seconds = check_number(o, "episode_seconds", episode_seconds, 0.1, 3600.0)
        self.sim_dt = check_number(o, "sim_dt", sim_dt, 1e-4, 3e-3)
        self.control_dt = check_number(o, "control_dt", control_dt, self.sim_dt, 1.0)
        n_sub = self.control_dt / self.sim_dt
        if abs(n_sub - round(n_sub)) > 1e-6:
            raise ValueError(f"{o}.control_dt = {control_dt} must be a whole multiple of sim_dt = {sim_dt}")
        self.n_sub = int(round(n_sub))
        self.obs_noise = check_number(o, "obs_noise", obs_noise, 0.0, 1.0)
        self.tilt_limit = check_number(o, "tilt_limit", tilt_limit, 0.05, 1.5)
        for name, v in (("preview", preview), ("previous_action", previous_action)):
            if not isinstance(v, (bool, np.bool_)):
                raise ValueError(f"{o}.{name} = {v!r} must be a bool")
        self.preview = bool(preview)
        self.previous_action = bool(previous_action)
        self.preview_points = check_int(o, "preview_points", preview_points, 1, 100)
        self.preview_step_m = check_number(o, "preview_step_m", preview_step_m, 0.05, 10.0)
        vp = vehicle if vehicle is not None else VehicleParams()
        if not isinstance(vp, VehicleParams):
            raise ValueError(f"{o}.vehicle must be VehicleParams, got {type(vp).__name__}")
        changes = {}
        if actuator_force_max is not None:
            changes["actuator_force_max"] = check_number(o, "actuator_force_max", actuator_force_max, 0.0, 1e5,
                                                         lo_open=True)
        if actuator_bandwidth is not None:
            changes["actuator_bandwidth"] = check_number(o, "actuator_bandwidth", actuator_bandwidth, 0.1, 1e3)
        self.vehicle = vp.replace(**changes) if changes else vp
        self.reward_weights = dict(DEFAULT_REWARD_WEIGHTS)
        if reward_weights is not None:
            if not isinstance(reward_weights, dict):
                raise ValueError(f"{o}.reward_weights must be a dict of term -> weight, got "
                                 f"{type(reward_weights).__name__}")
            unknown = sorted(set(reward_weights) - set(DEFAULT_REWARD_WEIGHTS))
            if unknown:
                raise ValueError(f"{o}.reward_weights: unknown term(s) {unknown}; valid: {sorted(TERMS)}")
            for k, v in reward_weights.items():
                self.reward_weights[k] = check_number(o, f"reward_weights[{k!r}]", v, 0.0, 1e6)
        if split not in ("train", "test"):
            raise ValueError(f"{o}.split = {split!r}; valid: 'train', 'test'")
        self.split = split
        self.terrain_seed = check_int(o, "terrain_seed", terrain_seed, 0, 2 ** 63 - 1)
        if isinstance(terrain, Terrain):
            self.fixed_terrain, self.samplers = terrain, []
        elif isinstance(terrain, TerrainSampler):
            self.fixed_terrain, self.samplers = None, [terrain]
        elif isinstance(terrain, (str, TerrainConfig)) or (isinstance(terrain, (list, tuple)) and terrain):
            names = list(terrain) if isinstance(terrain, (list, tuple)) else [terrain]
            for nm in names:
                if isinstance(nm, str) and nm not in PRESETS:
                    raise ValueError(f"{o}.terrain = {nm!r} is not a preset; valid: {sorted(PRESETS)}")
                if not isinstance(nm, (str, TerrainConfig)):
                    raise ValueError(f"{o}.terrain list entries must be preset names or TerrainConfig, got "
                                     f"{type(nm).__name__}")
            self.fixed_terrain = None
            # one seed stream per preset of the list; each episode picks a preset with the env's generator
            self.samplers = [TerrainSampler(nm, seed=self.terrain_seed, split=split) for nm in names]
        else:
            raise ValueError(f"{o}.terrain must be a preset name, a list of them, a TerrainConfig, a TerrainSampler "
                             f"or a Terrain, got {type(terrain).__name__}")
        self.max_steps = int(math.ceil(self.episode_seconds / self.control_dt - 1e-9))
        self.n_obs = N_BASE_OBS + (2 * self.preview_points if self.preview else 0) + \
            (8 if self.previous_action else 0)


def check_seed(seed: Any, what: str = "reset seed") -> int | None:
    """None or an integer in [0, 2**63 - 1] (ValueError otherwise)."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2 ** 63:
        raise ValueError(f"{what} = {seed!r} must be None or an integer in [0, 2**63 - 1]")
    return int(seed)


def check_action(a: Any, n_envs: int | None) -> np.ndarray:
    """Actions as float64, shape (8,) or (n_envs, 8), finite (ValueError otherwise), clipped to [-1, 1]."""
    want = (8,) if n_envs is None else (n_envs, 8)
    if isinstance(a, (str, bytes, dict)):
        raise ValueError(f"action must be a numeric array of shape {want}, got {type(a).__name__}")
    try:
        raw = np.asarray(a)
    except (TypeError, ValueError) as err:
        raise ValueError(f"action must be a numeric array of shape {want}: {err}") from None
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"action must hold real numbers (integer or float dtype), got dtype {raw.dtype}; "
                         f"shape {want}, values in [-1, 1]")
    arr = raw.astype(np.float64)
    if arr.shape != want:
        raise ValueError(f"action must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action has non-finite values {arr[~np.isfinite(arr)][:4]}; actions must be finite "
                         "numbers in [-1, 1]")
    return np.clip(arr, -1.0, 1.0)


@njit
def preview_batch(state, out, ground_z, x_first, gauge, n_points, step_m, slot, elev, gv, tmap, trut, result):
    """Surface height (with each vehicle's own ruts) ahead of the left and right track, relative to the
    hull's ground line, at ``n_points`` points ``step_m`` apart beyond the first road wheel [m]; 0 off the
    map.  ``result`` (n, 2 n_points)."""
    for e in range(state.shape[0]):
        k = slot[e]
        yaw = out[e, L.O_EULER + 2]
        cx = math.cos(yaw)
        sy = math.sin(yaw)
        g = 0.5 * gauge[e]
        zg = state[e, L.S_POS + 2] + ground_z[e]
        for side in range(2):
            off = g if side == 0 else -g
            for i in range(n_points):
                d = x_first[e] + (i + 1) * step_m
                px = state[e, L.S_POS] + d * cx - off * sy
                py = state[e, L.S_POS + 1] + d * sy + off * cx
                ii, jj, tx, ty = grid_cell(gv[k], px, py)
                v = 0.0
                if ii >= 0:
                    v = bilinear(elev[k], ii, jj, tx, ty) - tile_bilinear(tmap[e], trut[e], ii, jj, tx, ty) - zg
                result[e, side * n_points + i] = v


@njit
def acc_add(ms, q4, roll, pitch, energy, skip, ms_sum, q4_sum, ring, mtvv2, roll2, pitch2, energy_sum, steps):
    """One control step into the episode accumulators of every vehicle (``skip[e]``: a diverged step, its
    accelerations and angles count as zero)."""
    n1 = ring.shape[1]
    for e in range(ms.shape[0]):
        pos = steps[e] % n1
        steps[e] += 1
        m = min(steps[e], n1)
        for a in range(6):
            v = 0.0 if skip[e] else ms[e, a]
            ring[e, pos, a] = v
            ms_sum[e, a] += v
            q4_sum[e, a] += 0.0 if skip[e] else q4[e, a]
            run = 0.0
            for k in range(n1):
                run += ring[e, k, a]
            run /= m
            if run > mtvv2[e, a]:
                mtvv2[e, a] = run
        r = 0.0 if skip[e] else roll[e]
        p = 0.0 if skip[e] else pitch[e]
        roll2[e] += r * r
        pitch2[e] += p * p
        energy_sum[e] += energy[e]


@njit
def reward_terms(out, act, w, tilt, max_steps, steps, terms, reward, term, trunc, flags):
    """The weighted reward terms (order ``TERMS``), their sum, termination (diverged, rollover, off the map:
    ``flags`` rows) and truncation by the step limit, for every vehicle after a control step."""
    for e in range(out.shape[0]):
        ms0 = out[e, L.O_ISO_MS]
        ms1 = out[e, L.O_ISO_MS + 1]
        ms2 = out[e, L.O_ISO_MS + 2]
        roll = out[e, L.O_EULER]
        pitch = out[e, L.O_EULER + 1]
        eff = 0.0
        for j in range(act.shape[1]):
            eff += act[e, j] * act[e, j]
        eff /= act.shape[1]
        terms[e, 0] = -w[0] * ms2
        terms[e, 1] = -w[1] * (ms0 + ms1)
        terms[e, 2] = -w[2] * out[e, L.O_ISO_MS + 3]
        terms[e, 3] = -w[3] * out[e, L.O_ISO_MS + 4]
        terms[e, 4] = -w[4] * roll * roll
        terms[e, 5] = -w[5] * pitch * pitch
        terms[e, 6] = -w[6] * eff
        terms[e, 7] = -w[7] * out[e, L.O_STOP_I] / 1000.0
        status = int(out[e, L.O_STATUS])
        div = (status & L.STATUS_DIVERGED) != 0
        for j in range(8):
            if not math.isfinite(terms[e, j]):
                div = True
        r = 0.0
        for j in range(8):
            if div:
                terms[e, j] = 0.0
            r += terms[e, j]
        reward[e] = r
        off = (status & L.STATUS_OFF_MAP) != 0
        roll_over = abs(roll) > tilt or abs(pitch) > tilt
        flags[0, e] = div
        flags[1, e] = roll_over
        flags[2, e] = off
        steps[e] += 1
        term[e] = div or roll_over or off
        trunc[e] = steps[e] >= max_steps and not term[e]


@njit
def base_observation(state, out, fmax, o):
    """Columns 0..36 of the observation (see the table in ``tracked_env.env``)."""
    for e in range(state.shape[0]):
        o[e, 0] = state[e, L.S_VEL + 2]
        o[e, 1] = out[e, L.O_EULER] / 0.2
        o[e, 2] = out[e, L.O_EULER + 1] / 0.2
        o[e, 3] = state[e, L.S_OMEGA]
        o[e, 4] = state[e, L.S_OMEGA + 1]
        for j in range(3):
            o[e, 5 + j] = out[e, L.O_SEAT + j] / 5.0
        o[e, 8] = out[e, L.O_FWD] / 10.0
        for j in range(10):
            o[e, 9 + j] = out[e, L.O_STROKE + j] / 0.1
            o[e, 19 + j] = out[e, L.O_STROKE_RATE + j] / 0.5
        for j in range(8):
            o[e, 29 + j] = state[e, L.S_ACT + j] / fmax


@njit
def finite_clipped32(o, limit, res):
    """NaN -> 0, +-inf and beyond +-limit -> +-limit, as float32."""
    for e in range(o.shape[0]):
        for j in range(o.shape[1]):
            v = o[e, j]
            if v != v:
                v = 0.0
            elif v > limit:
                v = limit
            elif v < -limit:
                v = -limit
            res[e, j] = v


class EpisodeAccumulator:
    """Per-episode ISO 2631-1 metrics for n vehicles from the per-step kernel outputs.

    Per axis a_w (r.m.s. of the whole episode), VDV (fourth-power sum at the simulator rate), MTVV (largest
    1 s running r.m.s., exact from the per-step mean squares when 1 s is a whole number of steps), a_v and
    the comfort category, pitch and roll r.m.s., actuator energy."""

    def __init__(self, n: int, dt: float):
        self.n, self.dt = n, float(dt)
        self.n1 = max(1, int(round(1.0 / self.dt)))
        self.ms_sum = np.zeros((n, 6))
        self.q4 = np.zeros((n, 6))
        self.ring = np.zeros((n, self.n1, 6))
        self.mtvv2 = np.zeros((n, 6))
        self.roll2 = np.zeros(n)
        self.pitch2 = np.zeros(n)
        self.energy = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)

    def clear(self, idx) -> None:
        for a in (self.ms_sum, self.q4, self.ring, self.mtvv2, self.roll2, self.pitch2, self.energy, self.steps):
            a[idx] = 0

    def add(self, ms, q4, roll, pitch, energy, skip=None) -> None:
        """One control step of every vehicle: mean squares (n, 6), fourth-power sums (n, 6), angles (n,),
        actuator energy (n,); ``skip`` (n,) bool: diverged steps (count as zero)."""
        if skip is None:
            skip = np.zeros(self.n, dtype=np.bool_)
        c = np.ascontiguousarray
        acc_add(c(ms, dtype=np.float64), c(q4, dtype=np.float64), c(roll, dtype=np.float64),
                c(pitch, dtype=np.float64), c(energy, dtype=np.float64), c(skip, dtype=np.bool_), self.ms_sum, self.q4, self.ring, self.mtvv2,
                self.roll2, self.pitch2, self.energy, self.steps)

    def metrics(self, e: int) -> dict:
        k = int(self.steps[e])
        if k == 0:
            return {}
        out = {}
        for a, ax in enumerate(AXES):
            out[f"a_w_{ax}"] = float(math.sqrt(self.ms_sum[e, a] / k))
            out[f"vdv_{ax}"] = float(self.q4[e, a] ** 0.25)
            out[f"mtvv_{ax}"] = float(math.sqrt(self.mtvv2[e, a]))
        out["a_v"] = float(math.sqrt(sum((K_COMFORT[ax] * out[f"a_w_{ax}"]) ** 2 for ax in AXES[:5])))
        out["comfort"] = comfort_category(out["a_v"])
        out["roll_rms_rad"] = float(math.sqrt(self.roll2[e] / k))
        out["pitch_rms_rad"] = float(math.sqrt(self.pitch2[e] / k))
        out["actuator_energy_j"] = float(self.energy[e])
        out["steps"] = k
        out["seconds"] = k * self.dt
        return out


class VehicleBatch:
    """``n_envs`` vehicles of one ``EnvConfig`` in one ``Simulator``; see the module docstring."""

    def __init__(self, cfg: EnvConfig, n_envs: int = 1, n_terrains: int | None = None,
                 episodes_per_terrain: int | None = None):
        self.cfg = cfg
        self.n = check_int(cfg.owner, "num_envs", n_envs, 1, 65536)
        if cfg.fixed_terrain is not None:
            self.n_slots, self.per_terrain = 1, 1
        else:
            self.n_slots = check_int(cfg.owner, "n_terrains", n_terrains, 1, 1024) if n_terrains is not None \
                else min(self.n, 16)
            self.per_terrain = check_int(cfg.owner, "episodes_per_terrain", episodes_per_terrain, 1, 10 ** 6) \
                if episodes_per_terrain is not None else int(math.ceil(self.n / self.n_slots))
        self.sim: Simulator | None = None
        self.slot_of = np.full(self.n, -1, dtype=np.int64)
        self.occupancy = np.zeros(self.n_slots, dtype=np.int64)
        self.uses = np.zeros(self.n_slots, dtype=np.int64)
        self.draws = 0                                     # terrains generated so far
        self.cmd = np.zeros((self.n, L.N_CMD))
        self.cmd[:, L.C_SPEED] = cfg.target_speed
        self.last_action = np.zeros((self.n, 8))
        self.steps = np.zeros(self.n, dtype=np.int64)
        self.path_index = np.zeros(self.n, dtype=np.int64)
        self.acc = EpisodeAccumulator(self.n, cfg.control_dt)
        vp = cfg.vehicle
        self._fmax = vp.actuator_force_max
        self._ground_z = np.full(self.n, vp.ground_z)
        self._x_first = np.full(self.n, vp.road_wheel_x[0])
        self._gauge = np.full(self.n, vp.track_gauge)
        self._preview = np.zeros((self.n, 2 * cfg.preview_points))
        self._paths = np.zeros((2, 2))
        self._path_off = np.zeros(self.n_slots, dtype=np.int64)
        self._path_len = np.full(self.n_slots, 2, dtype=np.int64)
        self._path_closed = np.zeros(self.n_slots, dtype=np.bool_)
        self._w = np.array([cfg.reward_weights[k] for k in TERMS])
        self._terms = np.zeros((self.n, len(TERMS)))
        self._reward = np.zeros(self.n)
        self._term = np.zeros(self.n, dtype=np.bool_)
        self._trunc = np.zeros(self.n, dtype=np.bool_)
        self._flags = np.zeros((3, self.n), dtype=np.bool_)
        self._obs = np.zeros((self.n, cfg.n_obs))
        self.lookahead = max(3.0, 1.0 * cfg.target_speed)

    # terrains ----------------------------------------------------------------------------------------
    def terrain_of(self, e: int):
        k = self.slot_of[e]
        return self.sim.bank.terrains[k] if (self.sim is not None and k >= 0) else None

    def _draw(self, rng: np.random.Generator):
        s = self.cfg.samplers
        j = int(rng.integers(len(s))) if len(s) > 1 else 0
        self.draws += 1
        return s[j].sample(int(rng.integers(2 ** 31)))

    def _load(self, k: int, terrain) -> None:
        if self.sim is None:
            bank = TerrainBank(self.n_slots, terrain.shape, max(8, terrain.soil_table.shape[0]))
            bank.load(k, terrain)
            self.sim = Simulator(bank, self.cfg.vehicle, n_envs=self.n, dt=self.cfg.sim_dt)
            self.sim.cmd = self.cmd                      # the batch writes the commands the kernel reads
        else:
            self.sim.load_terrain(k, terrain)
        self.uses[k] = 0
        self._rebuild_paths()

    def _rebuild_paths(self) -> None:
        paths, off = [], 0
        for k, t in enumerate(self.sim.bank.terrains):
            c = t.course if (t is not None and t.course is not None) else None
            if c is None:
                from terrains import start_pose
                if t is None:
                    c = np.zeros((2, 2))
                else:
                    x, y, _ = start_pose(t)
                    c = np.array([[x, y], [t.bounds[1], y]])
            c = np.ascontiguousarray(c, dtype=np.float64)
            paths.append(c)
            self._path_off[k], self._path_len[k] = off, len(c)
            self._path_closed[k] = bool(t is not None and t.course_closed)
            off += len(c)
        self._paths = np.concatenate(paths)

    def _slot_for(self, terrain) -> int:
        """The slot holding ``terrain`` (a reset option), loading it into a free slot if needed."""
        bank = self.sim.bank if self.sim is not None else None
        if bank is not None:
            for k, t in enumerate(bank.terrains):
                if t is terrain:
                    return k
        free = [k for k in range(self.n_slots) if self.occupancy[k] == 0]
        if not free:
            raise ValueError(f"{self.cfg.owner}.reset: options['terrain'] needs a terrain slot no vehicle drives "
                             f"on; all {self.n_slots} are in use (reset all sub-envs, or use more n_terrains)")
        k = free[0]
        self._load(k, terrain)
        return k

    def _pick_slot(self, rng: np.random.Generator) -> int:
        bank = self.sim.bank if self.sim is not None else None
        filled = [k for k in range(self.n_slots) if bank is not None and bank.terrains[k] is not None]
        open_ = [k for k in filled if self.uses[k] < self.per_terrain]
        if open_:
            return open_[int(rng.integers(len(open_)))] if len(open_) > 1 else open_[0]
        empty = [k for k in range(self.n_slots) if self.occupancy[k] == 0]
        if empty:
            k = empty[0]
            self._load(k, self._draw(rng))
            return k
        return int(np.argmin(self.uses))              # all slots busy and used up: the least used one

    def _choose_slot(self, rng: np.random.Generator, options: dict, keep: bool):
        """The slot a resetting vehicle goes to, and the multi-pass state it starts from (None: the slot
        terrain's base state)."""
        from terrains import make
        if "terrain" in options:
            t = options["terrain"]
            k = self._slot_for(t)
            self.uses[k] = self.per_terrain           # a terrain given by the user is not scheduled for others
            return k, (t.state if keep else None)
        if "preset" in options:
            k = self._slot_for(make(options["preset"], np.random.default_rng(rng.integers(2 ** 62))))
            self.uses[k] = self.per_terrain
            return k, None
        t = self.cfg.fixed_terrain
        if t is not None:
            if self.sim is None or self.sim.bank.terrains[0] is not t:
                self._load(0, t)
            return 0, (t.state if keep else None)
        return self._pick_slot(rng), None

    # reset --------------------------------------------------------------------------------------------
    def check_options(self, options: dict | None) -> dict:
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict (keys {list(RESET_KEYS)}), got {type(options).__name__}")
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_KEYS))
        if unknown:
            raise ValueError(f"reset options: unknown key(s) {unknown}; valid: {list(RESET_KEYS)}")
        keep = options.get("keep_ruts", False)
        if not isinstance(keep, (bool, np.bool_)):
            raise ValueError(f"reset options['keep_ruts'] = {keep!r} must be a bool")
        if "terrain" in options:
            from terrains import Terrain
            if not isinstance(options["terrain"], Terrain):
                raise ValueError(f"reset options['terrain'] must be a Terrain, got "
                                 f"{type(options['terrain']).__name__}")
        if "preset" in options:
            from terrains import PRESETS
            if options["preset"] not in PRESETS:
                raise ValueError(f"reset options['preset'] = {options['preset']!r} is not a preset; valid: "
                                 f"{sorted(PRESETS)}")
        return options

    def reset(self, envs, rngs: list, options: dict | None = None) -> None:
        """Reset the vehicles ``envs`` (indices), each with its generator ``rngs[i]``; ``options`` as for
        ``TrackedVehicleEnv.reset`` (already checked by ``check_options``)."""
        from terrains import start_pose
        options = options or {}
        keep = bool(options.get("keep_ruts", False))
        envs = [int(e) for e in envs]
        new_terrain = "terrain" in options or "preset" in options
        stay = keep and not new_terrain
        if not stay:
            # leave the slots first: vehicles that reset together can free a used-up slot for a fresh draw
            for e in envs:
                if self.slot_of[e] >= 0:
                    self.occupancy[self.slot_of[e]] -= 1
                self.slot_of[e] = -1
        for e, rng in zip(envs, rngs):
            if not (stay and self.slot_of[e] >= 0):       # else: same terrain, the ruts as this vehicle left them
                k, state = self._choose_slot(rng, options, keep)
                self.occupancy[k] += 1
                self.uses[k] += 1
                # a copy: the state may be a view of this very vehicle's arrays
                self.sim.assign(e, k, None if state is None else state.copy())
                self.slot_of[e] = k
            t = self.sim.bank.terrains[self.slot_of[e]]
            if self.n == 1:
                self.sim.bind_terrain_state(t)            # a single env's ruts are its terrain's ruts
            x, y, yaw = start_pose(t)
            self.sim.place(e, x=x, y=y, yaw=yaw, speed=self.cfg.target_speed)
        idx = np.array(envs, dtype=np.int64)
        self.cmd[idx] = 0.0
        self.cmd[idx, L.C_SPEED] = self.cfg.target_speed
        self.last_action[idx] = 0.0
        self.steps[idx] = 0
        self.path_index[idx] = 0
        self.acc.clear(idx)
        self._steer(idx)
        n_settle = int(round(SETTLE_S / self.cfg.sim_dt))
        if len(envs) == self.n:
            self.sim.step(None, n_settle)
        else:
            self.sim.step(None, n_settle, envs=idx)

    # step ---------------------------------------------------------------------------------------------
    def _steer(self, idx: np.ndarray | None = None) -> None:
        s = self.sim
        if idx is None:
            idx = np.arange(self.n)
        pursuit_batch(s.state, s.out, self.slot_of, self._paths, self._path_off, self._path_len,
                      self._path_closed, self.path_index, self.lookahead, 1.0, idx, self.cmd)

    def step(self, actions: np.ndarray):
        """One control step of every vehicle with checked actions (n, 8) in [-1, 1].

        Returns reward (n,), terminated (n,), truncated (n,), terms {name: (n,)}, flags {name: (n,) bool}
        (arrays owned by the batch: valid until the next step)."""
        cfg, s = self.cfg, self.sim
        self.cmd[:, L.C_ACT:L.C_ACT + 8] = actions * self._fmax
        self._steer()
        s.step(None, cfg.n_sub)
        out = s.out
        reward_terms(out, actions, self._w, cfg.tilt_limit, cfg.max_steps, self.steps, self._terms, self._reward,
                     self._term, self._trunc, self._flags)
        self.last_action[...] = actions
        self.acc.add(out[:, L.O_ISO_MS:L.O_ISO_MS + 6], out[:, L.O_ISO_Q4:L.O_ISO_Q4 + 6], out[:, L.O_EULER],
                     out[:, L.O_EULER + 1], out[:, L.O_ACT_E], self._flags[0])
        terms = {k: self._terms[:, j] for j, k in enumerate(TERMS)}
        flags = {"diverged": self._flags[0], "rollover": self._flags[1], "off_map": self._flags[2]}
        return self._reward, self._term, self._trunc, terms, flags

    # observation ----------------------------------------------------------------------------------------
    def observe(self, rngs: list | None = None) -> np.ndarray:
        """(n, n_obs) float32, scaled as in the table of ``tracked_env.env``; ``rngs`` per vehicle for the
        observation noise (None entries: no noise for that vehicle)."""
        cfg, s = self.cfg, self.sim
        st, out = s.state, s.out
        o = self._obs
        base_observation(st, out, self._fmax, o)
        k = N_BASE_OBS
        if cfg.preview:
            b = s.bank
            preview_batch(st, out, self._ground_z, self._x_first, self._gauge, cfg.preview_points,
                          cfg.preview_step_m, s.slot, b.elev, b.gv, s.tmap, s.trut, self._preview)
            o[:, k:k + 2 * cfg.preview_points] = self._preview / 0.2
            k += 2 * cfg.preview_points
        if cfg.previous_action:
            o[:, k:k + 8] = self.last_action
        if cfg.obs_noise > 0 and rngs is not None:
            for e, rng in enumerate(rngs):
                if rng is not None:
                    o[e] += rng.normal(0.0, cfg.obs_noise, cfg.n_obs)
        res = np.empty((self.n, cfg.n_obs), dtype=np.float32)
        finite_clipped32(o, OBS_LIMIT, res)
        return res

    def info_arrays(self) -> dict:
        """Per-vehicle step quantities as arrays (the single env takes row 0)."""
        out, st = self.sim.out, self.sim.state
        return {
            "iso_ms": out[:, L.O_ISO_MS:L.O_ISO_MS + 6].copy(),
            "iso_q4": out[:, L.O_ISO_Q4:L.O_ISO_Q4 + 6].copy(),
            "roll": out[:, L.O_EULER].copy(), "pitch": out[:, L.O_EULER + 1].copy(),
            "actuator_energy": out[:, L.O_ACT_E].copy(), "stop_impulse": out[:, L.O_STOP_I].copy(),
            "forward_speed": out[:, L.O_FWD].copy(), "x": st[:, L.S_POS].copy(), "y": st[:, L.S_POS + 1].copy(),
        }
