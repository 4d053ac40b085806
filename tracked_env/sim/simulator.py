"""The owner of the simulator's arrays: ``Simulator`` validates its inputs once, packs the parameters, and
calls ``step.step_batch`` (``step_serial`` for a batch of one) with preallocated arrays; ``TerrainBank``
holds the terrain slots the kernels read.  No Gymnasium in here.
"""
from __future__ import annotations

import math

import numpy as np

from tracked_env.params import N_PARAMS, N_SOIL_COLS, PA, VehicleParams, pack_vehicle
from tracked_env.sim.layout import (CMD, NO_RECORD, N_ACT, N_ARMS, N_OPTS, N_SIDES, N_WHEELS, N_CMD, N_OUT, N_STATE, N_WORK,
                                    N_NODES, OPT_LUT, OUT, ST,
                                    STATE, STATUS_DIVERGED, STATUS_OFF_MAP, STATUS_STATE_FULL,
                                    STATUS_UNCONVERGED)
from tracked_env.sim.state import N_GRID, TILE, MultiPassState, memory_grid_shape, tile_grid_shape
from tracked_env.sim.step import step_batch, step_serial

DT_DEFAULT = 2e-3  # [s]; README "Integration": comfort, sinkage and rut within 5 % of dt = 0.25 ms
SPAN_TOL = 1.0     # [N] largest residual of a span node's force balance (a node carries ~1 kN under a wheel)
SPAN_ITER = 30     # iteration cap of the span Newton (converged solves take 0-3; a miss is flagged)
CHUNK = 200        # substeps per kernel call at most: the tile pools are checked (and grown) between calls
# the soil's x**n and exp(-x): "exact" libm (the default here: validation runs, the physics tests, the recorded
# digests), "lut" the tables of ``sim.lut`` (relative error <= 3.0e-8 n + 1.4e-8; the envs' default, ~6 % faster)
SOIL_FUNCTIONS = ("lut", "exact")


def initial_state(vp: VehicleParams, x: float, y: float, z_ground: float, yaw: float = 0.0,
                  speed: float = 0.0, drop: float = 0.0) -> np.ndarray:
    """State of a vehicle standing (or rolling at ``speed``) with its static track line at ``z_ground``."""
    st = np.zeros(N_STATE)
    st[STATE["pos"]] = [x, y, z_ground - vp.ground_z + drop]
    st[STATE["quat"]] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    st[STATE["vel"]] = [speed * math.cos(yaw), speed * math.sin(yaw), 0.0]
    q = np.zeros((N_SIDES, N_WHEELS))
    q[:, :N_ARMS] = vp.arm_angle_static
    st[STATE["q"]] = q.ravel()
    st[STATE["sprocket_speed"]] = speed / vp.sprocket_radius
    st[STATE["rut_carry"]] = NO_RECORD
    return st


def _check_finite(name: str, arr: np.ndarray) -> None:
    if not np.all(np.isfinite(arr)):
        idx = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name} has a non-finite value {arr[tuple(idx)]!r} at index {tuple(idx)}; "
                         "commands must be finite numbers")


class TerrainBank:
    """``n_slots`` terrains in one padded grid shape: the arrays the kernels read.

    Each slot holds a copy of a terrain's base grids (elevation, soil index, per-node scale), its soil table
    and its grid vector (origin, cell, true size: the kernels never read the padding).  Vehicles of one
    ``Simulator`` drive on any slot (``Simulator.slot``), so a batch can have a terrain draw per vehicle or
    many vehicles on one shared terrain, each with its own multi-pass state.

    The ruts each terrain comes with (``Terrain.base_state``) are held here once, read-only, for every
    vehicle on the slot: ``btmap`` (n_slots, ntx, nty) int32, the tile of each slot's old ruts in the pools
    ``btrut`` / ``btshear`` (n_tiles, 32, 32) float32 (one pool for all slots; rebuilt by ``load``).  A
    vehicle's own tiles hold only what it writes; the kernels read max(shared, own) (``sim.state``).
    """

    def __init__(self, n_slots: int, shape: tuple[int, int], n_soils: int = 8,
                 memory_shape: tuple[int, int] | None = None):
        if not (isinstance(n_slots, (int, np.integer)) and 1 <= n_slots <= 4096):
            raise ValueError(f"TerrainBank.n_slots = {n_slots!r} must be an integer in [1, 4096]")
        nx, ny = int(shape[0]), int(shape[1])
        if nx < 2 or ny < 2:
            raise ValueError(f"TerrainBank.shape = {shape!r} must be at least (2, 2) nodes")
        self.elev = np.zeros((n_slots, nx, ny), np.float32)
        self.soil_index = np.zeros((n_slots, nx, ny), np.int8)
        self.soil_scale = np.ones((n_slots, nx, ny), np.float32)
        self.soil_table = np.zeros((n_slots, n_soils, N_SOIL_COLS))
        self.gv = np.zeros((n_slots, N_GRID))
        self.gv[:, 2] = 1.0
        self.gv[:, 3:5] = 2.0
        self.gv[:, 5] = 1.0
        self.gv[:, 6:8] = 2.0
        self.terrains: list = [None] * n_slots
        # the vehicles' tile maps cover this memory grid (default: ``MEMORY_REFINE`` nodes per cell of ``shape``)
        self.memory_shape = memory_grid_shape(nx, ny) if memory_shape is None else tuple(int(v) for v in memory_shape)
        self._rebuild_shared()

    def _rebuild_shared(self) -> None:
        """The slots' old-rut tiles into one read-only pool (every slot's ``base_state``, in slot order)."""
        ntx, nty = tile_grid_shape(*self.memory_shape)     # the old ruts live on the memory grid
        states = [t.base_state if t is not None else None for t in self.terrains]
        n = sum(st.tiles_used for st in states if st is not None)
        self.btmap = np.full((self.n_slots, ntx, nty), -1, dtype=np.int32)
        self.btrut = np.zeros((max(n, 1), TILE, TILE), np.float32)
        self.btshear = np.zeros((max(n, 1), TILE, TILE), np.float32)
        off = 0
        for k, st in enumerate(states):
            if st is None:
                continue
            m = st.tiles_used
            a, b = st.tile_map.shape
            self.btmap[k, :a, :b] = np.where(st.tile_map >= 0, st.tile_map + off, -1)
            self.btrut[off:off + m] = st.rut[:m]
            self.btshear[off:off + m] = st.shear[:m]
            off += m
        for arr in (self.btmap, self.btrut, self.btshear):
            arr.flags.writeable = False

    @classmethod
    def of(cls, terrain) -> "TerrainBank":
        bank = cls(1, terrain.shape, max(8, terrain.soil_table.shape[0]), terrain.memory_shape)
        bank.load(0, terrain)
        return bank

    @property
    def n_slots(self) -> int:
        return self.elev.shape[0]

    @property
    def shape(self) -> tuple[int, int]:
        return self.elev.shape[1], self.elev.shape[2]

    @property
    def nbytes(self) -> int:
        """The base grids and the shared old-rut tiles [bytes]."""
        return int(self.elev.nbytes + self.soil_index.nbytes + self.soil_scale.nbytes + self.soil_table.nbytes
                   + self.shared_nbytes)

    @property
    def shared_nbytes(self) -> int:
        """The shared old-rut tiles (``btmap``, ``btrut``, ``btshear``) [bytes]."""
        return int(self.btmap.nbytes + self.btrut.nbytes + self.btshear.nbytes)

    def fits(self, terrain) -> bool:
        nx, ny = terrain.shape
        mx, my = terrain.memory_shape
        return (nx <= self.shape[0] and ny <= self.shape[1] and terrain.soil_table.shape[0] <= self.soil_table.shape[1]
                and mx <= self.memory_shape[0] and my <= self.memory_shape[1])

    def grown_for(self, terrain) -> "TerrainBank":
        """A bank large enough for ``terrain`` as well, holding the same slots."""
        nx = max(self.shape[0], terrain.shape[0])
        ny = max(self.shape[1], terrain.shape[1])
        out = TerrainBank(self.n_slots, (nx, ny), max(self.soil_table.shape[1], terrain.soil_table.shape[0]),
                          (max(self.memory_shape[0], terrain.memory_shape[0]),
                           max(self.memory_shape[1], terrain.memory_shape[1])))
        for k, t in enumerate(self.terrains):
            if t is not None:
                out.load(k, t)
        return out

    def load(self, k: int, terrain) -> None:
        """Copy ``terrain``'s base grids into slot ``k`` (the terrain must fit: see ``grown_for``)."""
        if not self.fits(terrain):
            raise ValueError(f"TerrainBank.load: terrain {terrain.shape} with {terrain.soil_table.shape[0]} soils "
                             f"does not fit the bank {self.shape} with {self.soil_table.shape[1]} soils")
        nx, ny = terrain.shape
        self.elev[k, :nx, :ny] = terrain.elevation
        self.soil_index[k, :nx, :ny] = terrain.soil_index
        self.soil_scale[k, :nx, :ny] = terrain.soil_scale
        self.soil_table[k] = 0.0
        self.soil_table[k, :terrain.soil_table.shape[0]] = terrain.soil_table
        self.gv[k] = terrain.grid_vector()
        self.terrains[k] = terrain
        self._rebuild_shared()


class Simulator:
    """N vehicles, each with its own parameters and its own multi-pass soil state, on terrain slots.

    ``Simulator(terrain)``: every vehicle on that one terrain; ``terrain.state`` is vehicle 0's multi-pass
    state (a view), so a single vehicle's ruts are the terrain's ruts and can be kept, copied or reset
    there.  ``Simulator(TerrainBank)``: vehicles on the bank's slots (``slot[e]``; ``load_terrain`` and
    ``assign`` move them), as the vector env uses it.  ``soil_functions``: "exact" (libm) or "lut" (the lookup
    tables of ``tracked_env.sim.lut`` for Bekker's x**n and Janosi-Hanamoto's exp(-x), within their stated
    error bound; the envs' default, ``EnvConfig.soil_functions``).
    """

    def __init__(self, terrain, vehicle: VehicleParams | list[VehicleParams] | None = None, n_envs: int = 1,
                 dt: float = DT_DEFAULT, span_tol: float = SPAN_TOL, span_iter: int = SPAN_ITER,
                 soil_functions: str = "exact"):
        if isinstance(n_envs, bool) or not (isinstance(n_envs, (int, np.integer)) and n_envs >= 1):
            raise ValueError(f"Simulator.n_envs = {n_envs!r} must be an integer >= 1")
        if isinstance(dt, bool) or not (isinstance(dt, (int, float)) and math.isfinite(dt) and 1e-5 <= dt <= 5e-3):
            raise ValueError(f"Simulator.dt = {dt!r} s is outside the valid range [1e-05, 0.005]")
        if isinstance(span_tol, bool) or not (isinstance(span_tol, (int, float, np.floating))
                                              and math.isfinite(span_tol) and 1e-9 <= span_tol <= 1e4):
            raise ValueError(f"Simulator.span_tol = {span_tol!r} N is outside the valid range [1e-09, 10000]")
        if isinstance(span_iter, bool) or not (isinstance(span_iter, (int, np.integer)) and 1 <= span_iter <= 200):
            raise ValueError(f"Simulator.span_iter = {span_iter!r} must be an integer in [1, 200]")
        if soil_functions not in SOIL_FUNCTIONS:
            raise ValueError(f"Simulator.soil_functions = {soil_functions!r} must be one of {SOIL_FUNCTIONS}")
        if vehicle is None:
            vehicle = VehicleParams()
        vehicles = list(vehicle) if isinstance(vehicle, (list, tuple)) else [vehicle] * n_envs
        if len(vehicles) != n_envs:
            raise ValueError(f"Simulator.vehicle: {len(vehicles)} parameter sets for n_envs = {n_envs}")
        for v in vehicles:
            if not isinstance(v, VehicleParams):
                raise ValueError(f"Simulator.vehicle must be VehicleParams, got {type(v).__name__}")
        self.vehicles = list(vehicles)
        self.n_envs = int(n_envs)
        self.dt = float(dt)
        self.span_tol = float(span_tol)
        self.span_iter = int(span_iter)
        self.soil_functions = soil_functions
        self.opts = np.zeros(N_OPTS)              # the options the kernels read (``layout.OPT_*``)
        self.opts[OPT_LUT] = 1.0 if soil_functions == "lut" else 0.0
        self.params = np.stack([pack_vehicle(v, self.dt) for v in vehicles])
        assert self.params.shape == (n_envs, N_PARAMS)
        self.state = np.zeros((n_envs, N_STATE))
        self._cmd = np.zeros((n_envs, N_CMD))
        self.out = np.zeros((n_envs, N_OUT))
        self._work = np.zeros((n_envs, N_WORK))          # kernel scratch per vehicle (the kernels allocate nothing)
        self._backup = np.zeros((n_envs, N_STATE))
        self.slot = np.zeros(n_envs, dtype=np.int64)
        if isinstance(terrain, TerrainBank):
            self.bank, self._bound = terrain, None
            self._alloc_pools(64)
        else:
            self.bank, self._bound = TerrainBank.of(terrain), terrain
            self._alloc_pools(64)
            for e in range(self.n_envs):
                self._assign_state(e, terrain.state)
            self._bind_terrain_state()

    @property
    def terrain(self):
        """Vehicle 0's terrain."""
        return self.bank.terrains[self.slot[0]]

    # multi-pass state ----------------------------------------------------------------------------------
    def _alloc_pools(self, capacity: int) -> None:
        n = self.n_envs
        ntx, nty = tile_grid_shape(*self.bank.memory_shape)
        self.tmap = np.full((n, ntx, nty), -1, dtype=np.int32)
        self.trut = np.zeros((n, capacity, TILE, TILE), dtype=np.float32)
        self.tpmax = np.zeros((n, capacity, TILE, TILE), dtype=np.float32)
        self.tcount = np.zeros(n, dtype=np.int64)
        self._grow_at = int(0.75 * capacity)

    def state_of(self, env: int = 0):
        """Vehicle ``env``'s multi-pass state on its terrain, a view into the kernel's arrays (valid until
        the pools grow); its ``base`` is the terrain's own old ruts (shared, read-only)."""
        t = self.bank.terrains[self.slot[env]]
        shape = t.memory_shape if t is not None else self.bank.memory_shape
        ntx, nty = tile_grid_shape(*shape)
        return MultiPassState(self.tmap[env, :ntx, :nty], self.trut[env], self.tpmax[env],
                              self.tcount[env:env + 1], shape, t.base_state if t is not None else None)

    def merged_pools(self):
        """(tmap, tcount, trut, tshear) of every vehicle as one pool per vehicle holding its terrain's old ruts
        and its own tiles together (``MultiPassState.merged_tiles``: the layout before the old ruts were
        shared, so ``tests/test_bitwise.py`` hashes the same bytes); ``trut``, ``tshear`` (n, max count, 32,
        32).  Costs a copy of every vehicle's tiles: for tests and inspection."""
        parts = []
        for e in range(self.n_envs):
            st = self.state_of(e)
            tm, rut, shear, n = st.merged_tiles()
            full = np.full(self.tmap.shape[1:], -1, dtype=np.int32)
            full[:tm.shape[0], :tm.shape[1]] = tm
            parts.append((full, rut, shear, n))
        m = max([p[3] for p in parts] + [0])
        tmap = np.stack([p[0] for p in parts])
        tcount = np.array([p[3] for p in parts], dtype=np.int64)
        trut = np.zeros((self.n_envs, m, TILE, TILE), np.float32)
        tshear = np.zeros((self.n_envs, m, TILE, TILE), np.float32)
        for e, (_, rut, shear, n) in enumerate(parts):
            trut[e, :n] = rut
            tshear[e, :n] = shear
        return tmap, tcount, trut, tshear

    def _bind_terrain_state(self) -> None:
        if self._bound is not None:
            self._bound.state = self.state_of(0)

    def bind_terrain_state(self, terrain) -> None:
        """Make ``terrain.state`` vehicle 0's multi-pass state (a view), as ``Simulator(terrain)`` does."""
        self._bound = terrain
        self._bind_terrain_state()

    def _grow_state(self) -> None:
        """Double the tile pools (at 75 % use, or after an overflow), keeping every vehicle's state."""
        cap = self.trut.shape[1]
        trut, tpmax = self.trut, self.tpmax
        self.trut = np.zeros((self.n_envs, 2 * cap, TILE, TILE), dtype=np.float32)
        self.tpmax = np.zeros((self.n_envs, 2 * cap, TILE, TILE), dtype=np.float32)
        self.trut[:, :cap] = trut
        self.tpmax[:, :cap] = tpmax
        self._grow_at = int(0.75 * 2 * cap)
        self._bind_terrain_state()

    def load_terrain(self, k: int, terrain) -> None:
        """Put ``terrain`` into slot ``k`` (growing the bank's grids when it is larger).  Vehicles on slot
        ``k`` keep their state arrays: ``assign`` them afresh."""
        if not self.bank.fits(terrain):
            self.bank = self.bank.grown_for(terrain)
            ntx, nty = tile_grid_shape(*self.bank.memory_shape)
            tmap = np.full((self.n_envs, ntx, nty), -1, dtype=np.int32)
            tmap[:, :self.tmap.shape[1], :self.tmap.shape[2]] = self.tmap
            self.tmap = tmap
        self.bank.load(k, terrain)

    def assign(self, env: int, k: int, state=None) -> None:
        """Vehicle ``env`` onto slot ``k`` with the multi-pass state ``state`` (default: the slot terrain's
        base state: virgin soil and the ruts it came with)."""
        t = self.bank.terrains[k]
        if t is None:
            raise ValueError(f"Simulator.assign: slot {k} holds no terrain")
        self.slot[env] = k
        self._assign_state(env, t.base_state if state is None else state)
        if env == 0:
            self._bind_terrain_state()

    def _assign_state(self, env: int, src) -> None:
        """Vehicle ``env``'s own tiles := what ``src`` holds beyond its slot's shared old ruts; the rut records
        its track nodes carry (``rut_carry``) are cleared: they belonged to the memory replaced."""
        self.state[env, ST.rut_carry:ST.rut_carry + N_SIDES * N_NODES] = NO_RECORD
        self.tmap[env] = -1
        part = self.state_of(env).own_part(src)
        while part[3] >= self._grow_at:                 # room to drive on before the next growth check
            self._grow_state()
        self.state_of(env).set_own(*part)

    def reset_state(self, env: int = 0) -> None:
        """Vehicle ``env``'s soil memory back to its terrain's base state (and its nodes' carried rut records
        cleared)."""
        self.state[env, ST.rut_carry:ST.rut_carry + N_SIDES * N_NODES] = NO_RECORD
        self.state_of(env).assign(self.bank.terrains[self.slot[env]].base_state)

    @property
    def state_nbytes(self) -> int:
        """Memory of the multi-pass state of all vehicles: tile maps plus the pool slots in use, and the
        terrain bank's shared old-rut tiles once [bytes]."""
        return int(self.tmap.nbytes + 2 * int(self.tcount.sum()) * TILE * TILE * 4 + self.bank.shared_nbytes)

    def set_vehicle(self, env: int, vehicle: VehicleParams) -> None:
        """Give vehicle ``env`` new parameters (domain randomisation: mass, stiffness, actuator limit, ...),
        packed for this simulator's dt; takes effect at the next step (``place`` it for a new start)."""
        if isinstance(env, bool) or not (isinstance(env, (int, np.integer)) and 0 <= env < self.n_envs):
            raise ValueError(f"Simulator.set_vehicle: env = {env!r} outside [0, {self.n_envs - 1}]")
        if not isinstance(vehicle, VehicleParams):
            raise ValueError(f"Simulator.set_vehicle: vehicle must be VehicleParams, got {type(vehicle).__name__}")
        self.vehicles[int(env)] = vehicle
        self.params[int(env)] = pack_vehicle(vehicle, self.dt)

    # ------------------------------------------------------------------------------------------------
    def place(self, env: int = 0, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, speed: float = 0.0,
              drop: float = 0.0) -> None:
        """Put vehicle ``env`` at (x, y) with heading ``yaw``, its track line on the local surface."""
        t = self.bank.terrains[self.slot[env]]
        xmin, xmax, ymin, ymax = t.bounds
        for name, v, lo, hi in (("x", x, xmin, xmax), ("y", y, ymin, ymax)):
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"Simulator.place: {name} = {v!r} m is off the terrain, valid range "
                                 f"[{lo}, {hi}]")
        zg = t.height(x, y)
        self.state[env] = initial_state(self.vehicles[env], x, y, zg, yaw, speed, drop)
        self.out[env] = 0.0

    def check_commands(self, commands) -> np.ndarray:
        """``commands`` as a float64 (n_envs, N_CMD) array (``layout.CMD``), or ValueError: wrong shape,
        non-finite values, a mode other than 0..3."""
        commands = np.asarray(commands, dtype=np.float64)
        if commands.shape != (self.n_envs, N_CMD):
            raise ValueError(f"Simulator.step: commands must have shape ({self.n_envs}, {N_CMD}), got "
                             f"{commands.shape}")
        _check_finite("commands", commands)
        mode = commands[:, CMD.at.mode]
        if np.any((mode < 0) | (mode > 3) | (mode != np.round(mode))):
            raise ValueError(f"Simulator.step: commands[:, mode] = {mode} must be 0, 1, 2 or 3")
        return commands

    @property
    def cmd(self) -> np.ndarray:
        """The commands the kernel reads (read-only view: set them with ``step(commands)`` or ``command``)."""
        v = self._cmd.view()
        v.flags.writeable = False
        return v

    def step(self, commands: np.ndarray | None = None, n_substeps: int = 1, envs=None,
             checked: bool = False) -> np.ndarray:
        """Advance all vehicles (or only the vehicles ``envs``) by ``n_substeps * dt``; returns the output
        array (n_envs, N_OUT).

        ``commands`` (n_envs, N_CMD) (``layout.CMD``; the actuator columns ``act`` are fractions of each
        vehicle's force limit, clipped to [-1, 1] by the kernel) is checked and copied before the kernel
        runs; None keeps the commands of the last call or of ``command``.  ``checked=True``: the caller
        built ``commands`` itself as a float64 (n_envs, N_CMD) array of finite values and valid modes (the
        env's batch, every control step): copied without the checks (~10 us of numpy per call)."""
        if commands is not None:
            if checked:
                self._cmd[...] = commands
            else:
                self._cmd[...] = self.check_commands(commands)
        if envs is None:
            self._run(step_serial if self.n_envs == 1 else step_batch, slice(None), int(n_substeps))
        else:
            for e in np.asarray(envs, dtype=np.int64).ravel():
                if not 0 <= e < self.n_envs:
                    raise ValueError(f"Simulator.step: env {e} outside [0, {self.n_envs - 1}]")
                self._run(step_serial, slice(int(e), int(e) + 1), int(n_substeps))
        return self.out

    def _run(self, fn, sel: slice, n_substeps: int) -> None:
        left = n_substeps
        while left > 0:
            # chunks of at most CHUNK substeps: between chunks the tile pools grow before they can fill
            k = min(left, CHUNK)
            b = self.bank
            summary = fn(self.params[sel], self.state[sel], self._cmd[sel], self.dt, k, b.elev, b.soil_index,
                         b.soil_scale, b.soil_table, b.gv, self.slot[sel], self.tmap[sel], self.trut[sel],
                         self.tpmax[sel], self.tcount[sel], b.btmap, b.btrut, b.btshear, self.out[sel],
                         self.span_tol, self.span_iter,
                         self._work[sel],
                         self._backup[sel], self.opts)
            if (summary >> 3) >= self._grow_at:
                self._grow_state()
            left -= k

    # convenience views ---------------------------------------------------------------------------------
    def get(self, name: str, env: int = 0) -> np.ndarray:
        """An output (``layout.OUT``) or state (``layout.STATE``) field of one vehicle."""
        if name in OUT:
            return self.out[env, OUT[name]].copy()
        if name in STATE:
            return self.state[env, STATE[name]].copy()
        raise ValueError(f"unknown field {name!r}; outputs: {sorted(OUT)}, state: {sorted(STATE)}")

    def status(self, env: int = 0) -> dict[str, bool]:
        """diverged, off_map, state_full (some multi-pass writes were dropped: should never happen) and
        unconverged (a span equilibrium missed ``span_tol`` within ``span_iter`` iterations)."""
        s = int(self.out[env, OUT.at.status])
        return {"diverged": bool(s & STATUS_DIVERGED), "off_map": bool(s & STATUS_OFF_MAP),
                "state_full": bool(s & STATUS_STATE_FULL), "unconverged": bool(s & STATUS_UNCONVERGED)}

    def command(self, env: int = 0, speed: float = 0.0, yaw_rate: float = 0.0, mode: int = 0,
                actuators: np.ndarray | None = None, hold: bool = False, sprocket_speed: float = 0.0,
                lift: float = 0.0) -> None:
        """Set one vehicle's command row; ``actuators`` (8,) forces [N] (side, station), stored as fractions
        of the vehicle's limit (the kernel multiplies back: exact for forces that are the limit times a
        binary fraction, within one rounding (~1e-16 relative) otherwise)."""
        row = np.zeros(N_CMD)
        if actuators is not None:
            f = np.asarray(actuators, dtype=np.float64)
            if f.shape != (N_ACT,):
                raise ValueError(f"Simulator.command: actuators must have shape ({N_ACT},), got {f.shape}")
            row[CMD["act"]] = f / self.params[env, PA.f_act_max]
        row[CMD["speed"]] = speed
        row[CMD["yaw_rate"]] = yaw_rate
        row[CMD["mode"]] = mode
        row[CMD["hold"]] = 1.0 if hold else 0.0
        row[CMD["sprocket"]] = sprocket_speed
        row[CMD["lift"]] = lift
        _check_finite("command", row)
        if mode not in (0, 1, 2, 3):
            raise ValueError(f"command mode = {mode!r} must be 0, 1, 2 or 3")
        self._cmd[env] = row
