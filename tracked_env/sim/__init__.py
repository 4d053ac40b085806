"""The simulator: numba kernels on flat arrays (batch first) and a thin Python owner of those arrays.

No Gymnasium in here.  ``Simulator`` validates its inputs once, packs the parameters, and calls
``step.step_batch`` (``step_serial`` for a batch of one) with preallocated arrays.
"""
from __future__ import annotations

import math

import numpy as np

from tracked_env.params import N_PARAMS, VehicleParams, pack_vehicle
from tracked_env.sim import layout
from tracked_env.sim.layout import (C_MODE, C_SPEED, C_SPROCKET, N_CMD, N_OUT, N_STATE, O, S,
                                    STATUS_DIVERGED, STATUS_OFF_MAP)
from tracked_env.sim.step import step_batch, step_serial

DT_DEFAULT = 1e-3  # [s]; see README "Integration": stable on rigid pavement and on the softest soil
CHUNK = 200        # substeps per kernel call at most: the tile pools are checked (and grown) between calls


def initial_state(vp: VehicleParams, x: float, y: float, z_ground: float, yaw: float = 0.0,
                  speed: float = 0.0, drop: float = 0.0) -> np.ndarray:
    """State of a vehicle standing (or rolling at ``speed``) with its static track line at ``z_ground``."""
    st = np.zeros(N_STATE)
    st[S["pos"]] = [x, y, z_ground - vp.ground_z + drop]
    st[S["quat"]] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    st[S["vel"]] = [speed * math.cos(yaw), speed * math.sin(yaw), 0.0]
    q = np.zeros(10)
    q[0:4] = vp.arm_angle_static
    q[5:9] = vp.arm_angle_static
    st[S["q"]] = q
    st[S["sprocket_speed"]] = speed / vp.sprocket_radius
    return st


def _check_finite(name: str, arr: np.ndarray) -> None:
    if not np.all(np.isfinite(arr)):
        idx = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name} has a non-finite value {arr[tuple(idx)]!r} at index {tuple(idx)}; "
                         "commands must be finite numbers")


class Simulator:
    """N vehicles on one terrain, each with its own parameters and its own multi-pass soil state.

    ``terrain.state`` is vehicle 0's multi-pass state (a view), so a single vehicle's ruts are the
    terrain's ruts and can be kept, copied or reset there.
    """

    def __init__(self, terrain, vehicle: VehicleParams | list[VehicleParams] | None = None, n_envs: int = 1,
                 dt: float = DT_DEFAULT, n_newton: int = 1):
        if not (isinstance(n_envs, (int, np.integer)) and n_envs >= 1):
            raise ValueError(f"Simulator.n_envs = {n_envs!r} must be an integer >= 1")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 1e-5 <= dt <= 5e-3):
            raise ValueError(f"Simulator.dt = {dt!r} s is outside the valid range [1e-05, 0.005]")
        if not (isinstance(n_newton, (int, np.integer)) and 0 <= n_newton <= 20):
            raise ValueError(f"Simulator.n_newton = {n_newton!r} must be an integer in [0, 20]")
        if vehicle is None:
            vehicle = VehicleParams()
        vehicles = list(vehicle) if isinstance(vehicle, (list, tuple)) else [vehicle] * n_envs
        if len(vehicles) != n_envs:
            raise ValueError(f"Simulator.vehicle: {len(vehicles)} parameter sets for n_envs = {n_envs}")
        for v in vehicles:
            if not isinstance(v, VehicleParams):
                raise ValueError(f"Simulator.vehicle must be VehicleParams, got {type(v).__name__}")
        self.vehicles = vehicles
        self.terrain = terrain
        self.n_envs = int(n_envs)
        self.dt = float(dt)
        self.n_newton = int(n_newton)
        self.params = np.stack([pack_vehicle(v, self.dt) for v in vehicles])
        assert self.params.shape == (n_envs, N_PARAMS)
        self.state = np.zeros((n_envs, N_STATE))
        self.cmd = np.zeros((n_envs, N_CMD))
        self.out = np.zeros((n_envs, N_OUT))
        self._gv = terrain.grid_vector()
        self._alloc_state([terrain.state] * n_envs, max(64, terrain.state.capacity))
        self._bind_terrain_state()

    # multi-pass state ----------------------------------------------------------------------------------
    def _alloc_state(self, states, capacity: int) -> None:
        """Stack the vehicles' tiled states into the kernel's arrays (each vehicle starts from its own copy)."""
        n = self.n_envs
        ntx, nty = states[0].tile_map.shape
        self.tmap = np.full((n, ntx, nty), -1, dtype=np.int32)
        self.trut = np.zeros((n, capacity, 32, 32), dtype=np.float32)
        self.tpmax = np.zeros((n, capacity, 32, 32), dtype=np.float32)
        self.tcount = np.zeros(n, dtype=np.int64)
        self._grow_at = int(0.75 * capacity)
        for e, st in enumerate(states):
            self.state_of(e).assign(st)

    def state_of(self, env: int = 0):
        """Vehicle ``env``'s multi-pass state as a view into the kernel's arrays (valid until the pool grows)."""
        from terrains.terrain import MultiPassState
        return MultiPassState(self.tmap[env], self.trut[env], self.tpmax[env], self.tcount[env:env + 1],
                              self.terrain.shape)

    def _bind_terrain_state(self) -> None:
        self.terrain.state = self.state_of(0)

    def _grow_state(self) -> None:
        """Double the tile pools (at 75 % use, or after an overflow), keeping every vehicle's state."""
        cap = self.trut.shape[1]
        states = [self.state_of(e).copy() for e in range(self.n_envs)]
        self._alloc_state(states, 2 * cap)
        self._bind_terrain_state()

    def reset_state(self, env: int = 0) -> None:
        """Vehicle ``env``'s soil memory back to the terrain's base state."""
        self.state_of(env).assign(self.terrain.base_state)

    @property
    def state_nbytes(self) -> int:
        """Memory of the multi-pass state of all vehicles: tile maps plus the pool slots in use [bytes]."""
        return int(self.tmap.nbytes + 2 * int(self.tcount.sum()) * 32 * 32 * 4)

    # ------------------------------------------------------------------------------------------------
    def place(self, env: int = 0, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, speed: float = 0.0,
              drop: float = 0.0) -> None:
        """Put vehicle ``env`` at (x, y) with heading ``yaw``, its track line on the local surface."""
        xmin, xmax, ymin, ymax = self.terrain.bounds
        for name, v, lo, hi in (("x", x, xmin, xmax), ("y", y, ymin, ymax)):
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"Simulator.place: {name} = {v!r} m is off the terrain, valid range "
                                 f"[{lo}, {hi}]")
        zg = self.terrain.height(x, y)
        self.state[env] = initial_state(self.vehicles[env], x, y, zg, yaw, speed, drop)
        self.out[env] = 0.0

    def step(self, commands: np.ndarray | None = None, n_substeps: int = 1) -> np.ndarray:
        """Advance all vehicles by ``n_substeps * dt``; returns the output array (n_envs, N_OUT)."""
        if commands is not None:
            commands = np.asarray(commands, dtype=np.float64)
            if commands.shape != (self.n_envs, N_CMD):
                raise ValueError(f"commands must have shape ({self.n_envs}, {N_CMD}), got {commands.shape}")
            _check_finite("commands", commands)
            mode = commands[:, C_MODE]
            if np.any((mode < 0) | (mode > 3) | (mode != np.round(mode))):
                raise ValueError(f"commands[:, C_MODE] = {mode} must be 0, 1, 2 or 3")
            self.cmd[...] = commands
        fn = step_serial if self.n_envs == 1 else step_batch
        t = self.terrain
        left = int(n_substeps)
        while left > 0:
            # chunks of at most CHUNK substeps: between chunks the tile pools grow before they can fill
            k = min(left, CHUNK)
            summary = fn(self.params, self.state, self.cmd, self.dt, k, t.elevation, t.soil_index, t.soil_scale,
                         t.soil_table, self._gv, self.tmap, self.trut, self.tpmax, self.tcount, self.out,
                         self.n_newton)
            if (summary >> 3) >= self._grow_at:
                self._grow_state()
            left -= k
        return self.out

    # convenience views ---------------------------------------------------------------------------------
    def get(self, name: str, env: int = 0) -> np.ndarray:
        """An output (``layout.O``) or state (``layout.S``) field of one vehicle."""
        if name in O:
            return self.out[env, O[name]].copy()
        if name in S:
            return self.state[env, S[name]].copy()
        raise ValueError(f"unknown field {name!r}; outputs: {sorted(O)}, state: {sorted(S)}")

    def status(self, env: int = 0) -> dict[str, bool]:
        """diverged, off_map, and state_full (some multi-pass writes were dropped: should never happen)."""
        s = int(self.out[env, layout.O_STATUS])
        return {"diverged": bool(s & STATUS_DIVERGED), "off_map": bool(s & STATUS_OFF_MAP),
                "state_full": bool(s & layout.STATUS_STATE_FULL)}

    def command(self, env: int = 0, speed: float = 0.0, yaw_rate: float = 0.0, mode: int = 0,
                actuators: np.ndarray | None = None, hold: bool = False, sprocket_speed: float = 0.0,
                lift: float = 0.0) -> None:
        """Set one vehicle's command row."""
        row = np.zeros(N_CMD)
        if actuators is not None:
            row[0:8] = actuators
        row[C_SPEED] = speed
        row[layout.C_YAWRATE] = yaw_rate
        row[C_MODE] = mode
        row[layout.C_HOLD] = 1.0 if hold else 0.0
        row[C_SPROCKET] = sprocket_speed
        row[layout.C_LIFT] = lift
        _check_finite("command", row)
        if mode not in (0, 1, 2, 3):
            raise ValueError(f"command mode = {mode!r} must be 0, 1, 2 or 3")
        self.cmd[env] = row
