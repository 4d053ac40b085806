"""The environment logic for N vehicles at once: what the single env and the vector envs share.

``EnvConfig`` (``tracked_env.config``) holds the validated constructor arguments.  ``VehicleBatch`` owns one ``Simulator`` with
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

The parts it composes live beside it: the observation layout and its
kernels in ``tracked_env.observation``, the reward terms in ``tracked_env.reward``, the episode metrics in
``tracked_env.comfort``.  ``_Batched`` is what the two vector envs add on top of a batch (per-sub-env seeds
and generators, resets, autoreset of finished sub-envs).
"""
from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from tracked_env.comfort import EpisodeAccumulator
from tracked_env.config import EnvConfig, check_action, check_int, check_seed
from tracked_env.observation import (OBS_LIMIT, PREVIEW_FIELD, base_observation, finite_clipped32, obs_layout,
                                     preview_batch)
from tracked_env.reward import F_DIVERGED, FLAGS, TERMS, reward_terms
from tracked_env.sim.simulator import Simulator, TerrainBank
from tracked_env.params import PA
from tracked_env.sim import layout as L
from tracked_env.sim.driver import pursuit_batch

SETTLE_S = 0.5          # [s] of zero actuator force after placing a vehicle (not part of the episode)
RESET_KEYS = ("keep_ruts", "preset", "terrain")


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
        self.cmd[:, L.CM.speed] = cfg.target_speed
        self.last_action = np.zeros((self.n, L.N_ACT))
        self.steps = np.zeros(self.n, dtype=np.int64)
        self.path_index = np.zeros(self.n, dtype=np.int64)
        self.acc = EpisodeAccumulator(self.n, cfg.control_dt, cfg.comfort_at)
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
        self._flags = np.zeros((len(FLAGS), self.n), dtype=np.bool_)
        self._obs = np.zeros((self.n, cfg.n_obs))
        self._layout = obs_layout(cfg)
        self.lookahead = max(3.0, 1.0 * cfg.target_speed)
        self._all = np.arange(self.n)                     # every vehicle (the steering's index array)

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
            bank = TerrainBank(self.n_slots, terrain.shape, max(8, terrain.soil_table.shape[0]), terrain.memory_shape)
            bank.load(k, terrain)
            self.sim = Simulator(bank, self.cfg.vehicle, n_envs=self.n, dt=self.cfg.sim_dt,
                                 soil_functions=self.cfg.soil_functions)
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
        self.cmd[idx, L.CM.speed] = self.cfg.target_speed
        self.last_action[idx] = 0.0
        self.steps[idx] = 0
        self.path_index[idx] = 0
        self.acc.clear(idx)
        self._steer(idx)
        n_settle = int(round(SETTLE_S / self.cfg.sim_dt))
        if len(envs) == self.n:
            self.sim.step(self.cmd, n_settle)
        else:
            self.sim.step(self.cmd, n_settle, envs=idx)

    # step ---------------------------------------------------------------------------------------------
    def _steer(self, idx: np.ndarray | None = None) -> None:
        s = self.sim
        if idx is None:
            idx = self._all
        pursuit_batch(s.state, s.out, self.slot_of, self._paths, self._path_off, self._path_len,
                      self._path_closed, self.path_index, self.lookahead, 1.0, idx, self.cmd)

    def step(self, actions: np.ndarray):
        """One control step of every vehicle with checked actions (n, 8) in [-1, 1].

        Returns reward (n,), terminated (n,), truncated (n,), terms {name: (n,)}, flags {name: (n,) bool}
        (arrays owned by the batch: valid until the next step)."""
        cfg, s = self.cfg, self.sim
        self.cmd[:, L.CMD['act']] = actions          # fractions of each vehicle's limit: the kernel scales
        self._steer()
        s.step(self.cmd, cfg.n_sub, checked=True)      # checked actions, pursuit commands, the batch's modes
        out = s.out
        reward_terms(out, actions, self._w, cfg.tilt_limit, cfg.max_steps, self.steps, self._terms, self._reward,
                     self._term, self._trunc, self._flags)
        self.last_action[...] = actions
        self.acc.add(out[:, L.OUT['iso_ms']], out[:, L.OUT['iso_q4']], out[:, L.OT.euler],
                     out[:, L.OT.euler + 1], out[:, L.OT.act_energy], self._flags[F_DIVERGED])
        terms = {k: self._terms[:, j] for j, k in enumerate(TERMS)}
        flags = {k: self._flags[j] for j, k in enumerate(FLAGS)}
        return self._reward, self._term, self._trunc, terms, flags

    # observation ----------------------------------------------------------------------------------------
    def observe(self, rngs: list | None = None) -> np.ndarray:
        """(n, n_obs) float32, scaled as in the table of ``tracked_env.env``; ``rngs`` per vehicle for the
        observation noise (None entries: no noise for that vehicle)."""
        cfg, s = self.cfg, self.sim
        st, out = s.state, s.out
        o = self._obs
        base_observation(st, out, s.params[:, PA.f_act_max], o)    # each vehicle's own actuator limit
        lay = self._layout
        if cfg.preview:
            b = s.bank
            p = s.params                                # each vehicle's own geometry (set_vehicle)
            preview_batch(st, out, p[:, PA.ground_z], p[:, PA.wheel_static], p[:, PA.gauge], cfg.preview_points,
                          cfg.preview_step_m, s.slot, b.elev, b.gv, s.tmap, s.trut, b.btmap, b.btrut, self._preview)
            o[:, lay["preview"]] = self._preview / PREVIEW_FIELD[2]
        if cfg.previous_action:
            o[:, lay["previous_action"]] = self.last_action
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
            "iso_ms": out[:, L.OUT['iso_ms']].copy(),
            "iso_q4": out[:, L.OUT['iso_q4']].copy(),
            "roll": out[:, L.OT.euler].copy(), "pitch": out[:, L.OT.euler + 1].copy(),
            "actuator_energy": out[:, L.OT.act_energy].copy(), "stop_impulse": out[:, L.OT.stop_impulse].copy(),
            "forward_speed": out[:, L.OT.forward_speed].copy(), "x": st[:, L.ST.pos].copy(), "y": st[:, L.ST.pos + 1].copy(),
            # the track's span equilibria of this control step: largest residual [N], whether every solve met
            # the simulator's tolerance (a miss is also status bit STATUS_UNCONVERGED)
            "span_residual": out[:, L.OT.span_residual].copy(),
            "span_converged": out[:, L.OT.span_unconverged] == 0.0,
        }

    def info_row(self, e: int) -> dict:
        """``info_arrays`` of vehicle ``e`` as the single env reports them (arrays for the ISO fields, floats
        for the rest; ``span_converged`` as 1.0 / 0.0), without building the batch's arrays first (the
        single env calls this every step; tests/env/test_env.py checks it against ``info_arrays``)."""
        out, st = self.sim.out[e], self.sim.state[e]
        return {
            "iso_ms": out[L.OUT['iso_ms']].copy(), "iso_q4": out[L.OUT['iso_q4']].copy(),
            "roll": float(out[L.OT.euler]), "pitch": float(out[L.OT.euler + 1]),
            "actuator_energy": float(out[L.OT.act_energy]), "stop_impulse": float(out[L.OT.stop_impulse]),
            "forward_speed": float(out[L.OT.forward_speed]), "x": float(st[L.ST.pos]), "y": float(st[L.ST.pos + 1]),
            "span_residual": float(out[L.OT.span_residual]),
            "span_converged": float(out[L.OT.span_unconverged] == 0.0),
        }


class _Batched:
    """What the two vector envs (``tracked_env.vector.TrackedVectorEnv``, ``tracked_env.sb3_vec.TrackedVecEnv``)
    share: the batch, one random generator per sub-env, reset and step."""

    def _setup(self, owner: str, num_envs: int, n_terrains, episodes_per_terrain, max_episode_steps,
               env_kwargs: dict) -> None:
        self.cfg = EnvConfig(owner, max_episode_steps=max_episode_steps, **env_kwargs)
        self.batch = VehicleBatch(self.cfg, num_envs, n_terrains, episodes_per_terrain)
        self.n = self.batch.n
        self.single_obs_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, (self.cfg.n_obs,), dtype=np.float32)
        self.single_act_space = spaces.Box(-1.0, 1.0, (8,), dtype=np.float32)
        self.rngs: list[np.random.Generator] | None = None
        self.seeds: list[int | None] = [None] * self.n

    def _seed_list(self, seed) -> list:
        if seed is None:
            return [None] * self.n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            check_seed(seed)
            return [int(seed) + i for i in range(self.n)]
        if not isinstance(seed, (list, tuple, np.ndarray)):
            raise ValueError(f"reset seed = {seed!r} must be None, an integer >= 0 or a list of num_envs of them")
        seeds = [check_seed(s, "reset seed[i]") for s in seed]
        if len(seeds) != self.n:
            raise ValueError(f"reset seed: a list of {len(seeds)} seeds for num_envs = {self.n}")
        return seeds

    def _reset_envs(self, idx: np.ndarray, seeds: list, options: dict | None) -> None:
        if self.rngs is None:
            self.rngs = [seeding.np_random(None)[0] for _ in range(self.n)]
        for e in idx:
            if seeds[e] is not None:
                self.rngs[e], self.seeds[e] = seeding.np_random(int(seeds[e]))
        self.batch.reset(idx, [self.rngs[e] for e in idx], options)

    def _reset_finished(self, obs: np.ndarray, done: np.ndarray) -> None:
        """Same-step autoreset: reset the sub-envs in ``done`` and put their first observations into ``obs``."""
        idx = np.flatnonzero(done)
        self.batch.reset(idx, [self.rngs[e] for e in idx], None)
        fresh = self.batch.observe([self.rngs[e] if done[e] else None for e in range(self.n)])
        obs[idx] = fresh[idx]

    def _step_arrays(self, actions, autoreset: np.ndarray | None):
        """Step every vehicle; the sub-envs flagged in ``autoreset`` are reset instead (NEXT_STEP)."""
        if self.batch.sim is None or self.rngs is None:
            raise RuntimeError(f"{self.cfg.owner}.step called before reset")
        a = check_action(actions, self.n)
        reward, term, trunc, terms, flags = self.batch.step(a)
        # copies: the batch's arrays are overwritten by the next step
        reward, term, trunc = reward.copy(), term.copy(), trunc.copy()
        terms = {k: v.copy() for k, v in terms.items()}
        flags = {k: v.copy() for k, v in flags.items()}
        if autoreset is not None and autoreset.any():
            idx = np.flatnonzero(autoreset)
            self.batch.reset(idx, [self.rngs[e] for e in idx], None)
            reward[idx] = 0.0
            term[idx] = False
            trunc[idx] = False
            for v in terms.values():
                v[idx] = 0.0
            for v in flags.values():
                v[idx] = False
        return reward, term, trunc, terms, flags
