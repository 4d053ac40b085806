"""The env's validated arguments, ``EnvConfig``, and the checks of what a user passes to reset and step.

``EnvConfig`` is a frozen dataclass: its numeric fields carry unit, valid range and description in their
metadata (``tracked_env.params.param_field``, as ``VehicleParams``; ``describe(cfg)`` prints them), and are checked
against that range in ``__post_init__``; derived values (``n_sub``, ``max_steps``, ``n_obs``, ``samplers``,
``fixed_terrain``, and ``vehicle`` with the actuator overrides applied) are computed there too.  ``owner``
names the class in error messages.  A changed copy: ``dataclasses.replace(cfg, field=value)``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tracked_env.observation import obs_fields
from tracked_env.params import VehicleParams
from tracked_env.params import param_field as _f
from tracked_env.reward import DEFAULT_REWARD_WEIGHTS, TERMS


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
    if type(a) is np.ndarray and a.shape == want and a.dtype.kind == "f":
        # the common case (a float array of the right shape), with the same result as the checks below:
        # np.minimum / np.maximum are np.clip for finite values (~5 us less per step)
        arr = a.astype(np.float64)
        if np.isfinite(arr).all():
            np.minimum(arr, 1.0, out=arr)
            np.maximum(arr, -1.0, out=arr)
            return arr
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


def _derived(**kw: Any) -> Any:
    return field(init=False, repr=False, compare=False, **kw)


@dataclass(frozen=True)
class EnvConfig:
    """The validated arguments of ``TrackedVehicleEnv`` (see its docstring) plus ``max_episode_steps`` (a cap on
    the episode length in control steps, from the vector envs); ``owner`` names the class in error messages."""

    owner: str = "TrackedVehicleEnv"
    terrain: Any = "mixed_offroad"
    target_speed: float = _f(5.0, "m/s", 0.0, 20.0, "target forward speed of the pure-pursuit driver")
    episode_seconds: float = _f(30.0, "s", 0.1, 3600.0, "episode length (truncation)")
    control_dt: float = _f(0.02, "s", 1e-4, 1.0, "control step; at least sim_dt and a whole multiple of it")
    sim_dt: float = _f(2e-3, "s", 1e-4, 3e-3, "simulator step: 2 ms meets the step-convergence targets "
                                               "(README, Integration; benchmarks/convergence.py)")
    actuator_force_max: float | None = _f(None, "N", 0.0, 1e5, "None: the vehicle's own actuator force limit",
                                          lo_open=True)
    actuator_bandwidth: float | None = _f(None, "Hz", 0.1, 1e3, "None: the vehicle's own actuator bandwidth")
    reward_weights: dict | None = None
    obs_noise: float = _f(0.0, "-", 0.0, 1.0, "std of Gaussian noise added to the scaled observation")
    preview: bool = False
    preview_points: int = _f(10, "-", 1, 100, "terrain preview points per track")
    preview_step_m: float = _f(0.5, "m", 0.05, 10.0, "spacing of the terrain preview points")
    previous_action: bool = False
    tilt_limit: float = _f(0.8, "rad", 0.05, 1.5, "roll or pitch beyond this terminates (rollover)")
    vehicle: VehicleParams | None = None
    # where the vertical comfort metrics (and the seat_vertical reward) are measured: "floor" (the seat point on
    # the hull) or "cushion" (behind the seat cushion's transmissibility); None: the vehicle's own seat_cushion
    comfort_point: str | None = None
    split: str = "train"
    terrain_seed: int = _f(0, "-", 0, 2 ** 63 - 1, "seed of the terrain samplers' streams")
    max_episode_steps: int | None = _f(None, "steps", 1, 10 ** 9, "None: no cap beyond episode_seconds")
    # the simulator's x**n and exp(-x) (``Simulator.soil_functions``): "lut" the lookup tables (relative error
    # <= 3.0e-8 n + 1.4e-8, tracked_env/sim/lut.py), "exact" libm (validation runs, the recorded digests)
    soil_functions: str = "lut"
    # the soil memory's grid, nodes per 5 cm elevation cell, of the terrains the env draws (presets only;
    # None: the terrains' default ``MEMORY_REFINE`` = 1, the elevation grid).  4 halves the static sinkage's
    # error on sandy loam (+11 % against +22 %) at 1.9x the time per substep; the comfort is the same within
    # 0.3 % (README, convergence section)
    memory_refine: int | None = _f(None, "-", 1, 8, "None: the terrains' default (1)")
    # derived in __post_init__
    n_sub: int = _derived()
    max_steps: int = _derived()
    n_obs: int = _derived()
    samplers: tuple = _derived()
    fixed_terrain: Any = _derived()
    comfort_at: str = _derived()      # the comfort point in effect: "floor" or "cushion" (info["comfort_point"])

    def _check(self, name: str, lo: float | None = None) -> None:
        """Check the numeric field ``name`` against the range in its metadata (``lo`` overrides the lower
        bound) and store it as float or int; None stays None where None is the default."""
        f = self.__dataclass_fields__[name]
        v = getattr(self, name)
        if v is None and f.default is None:
            return
        lo0, hi = f.metadata["range"]
        lo = lo0 if lo is None else lo
        if isinstance(lo0, int) and isinstance(hi, int):
            v = check_int(self.owner, name, v, lo, hi)
        else:
            v = check_number(self.owner, name, v, lo, hi, lo_open=f.metadata["lo_open"])
        object.__setattr__(self, name, v)

    def __post_init__(self) -> None:
        o, put = self.owner, lambda k, v: object.__setattr__(self, k, v)
        for name in ("target_speed", "episode_seconds", "sim_dt"):
            self._check(name)
        self._check("control_dt", lo=self.sim_dt)
        n_sub = self.control_dt / self.sim_dt
        if abs(n_sub - round(n_sub)) > 1e-6:
            raise ValueError(f"{o}.control_dt = {self.control_dt} must be a whole multiple of sim_dt = {self.sim_dt}")
        put("n_sub", int(round(n_sub)))
        self._check("obs_noise")
        from tracked_env.sim.simulator import SOIL_FUNCTIONS
        if self.soil_functions not in SOIL_FUNCTIONS:
            raise ValueError(f"{o}.soil_functions = {self.soil_functions!r} must be one of {SOIL_FUNCTIONS}")
        self._check("tilt_limit")
        for name in ("preview", "previous_action"):
            v = getattr(self, name)
            if not isinstance(v, (bool, np.bool_)):
                raise ValueError(f"{o}.{name} = {v!r} must be a bool")
            put(name, bool(v))
        self._check("preview_points")
        self._check("preview_step_m")
        self._vehicle()
        self._reward_weights()
        if self.split not in ("train", "test"):
            raise ValueError(f"{o}.split = {self.split!r}; valid: 'train', 'test'")
        self._check("terrain_seed")
        self._check("memory_refine")
        self._terrain()
        self._check("max_episode_steps")
        max_steps = int(math.ceil(self.episode_seconds / self.control_dt - 1e-9))
        put("max_steps", max_steps if self.max_episode_steps is None else min(max_steps, self.max_episode_steps))
        put("n_obs", sum(f[1] for f in obs_fields(self)))

    def _vehicle(self) -> None:
        vp = self.vehicle if self.vehicle is not None else VehicleParams()
        if not isinstance(vp, VehicleParams):
            raise ValueError(f"{self.owner}.vehicle must be VehicleParams, got {type(vp).__name__}")
        self._check("actuator_force_max")
        self._check("actuator_bandwidth")
        changes = {k: getattr(self, k) for k in ("actuator_force_max", "actuator_bandwidth")
                   if getattr(self, k) is not None}
        if self.comfort_point is not None:
            from tracked_env.comfort import check_comfort_point
            point = check_comfort_point(self.comfort_point, f"{self.owner}.comfort_point")
            changes["seat_cushion"] = point == "cushion"
        vp = vp.replace(**changes) if changes else vp
        object.__setattr__(self, "vehicle", vp)
        object.__setattr__(self, "comfort_at", "cushion" if vp.seat_cushion else "floor")

    def _reward_weights(self) -> None:
        o, given = self.owner, self.reward_weights
        weights = dict(DEFAULT_REWARD_WEIGHTS)
        if given is not None:
            if not isinstance(given, dict):
                raise ValueError(f"{o}.reward_weights must be a dict of term -> weight, got {type(given).__name__}")
            unknown = sorted(set(given) - set(DEFAULT_REWARD_WEIGHTS))
            if unknown:
                raise ValueError(f"{o}.reward_weights: unknown term(s) {unknown}; valid: {sorted(TERMS)}")
            for k, v in given.items():
                weights[k] = check_number(o, f"reward_weights[{k!r}]", v, 0.0, 1e6)
        object.__setattr__(self, "reward_weights", weights)

    def _terrain(self) -> None:
        from terrains import PRESETS, Terrain, TerrainConfig, TerrainSampler
        o, terrain, put = self.owner, self.terrain, lambda k, v: object.__setattr__(self, k, v)
        if isinstance(terrain, Terrain):
            put("fixed_terrain", terrain)
            put("samplers", ())
        elif isinstance(terrain, TerrainSampler):
            put("fixed_terrain", None)
            put("samplers", (terrain,))
        elif isinstance(terrain, (str, TerrainConfig)) or (isinstance(terrain, (list, tuple)) and terrain):
            names = list(terrain) if isinstance(terrain, (list, tuple)) else [terrain]
            for nm in names:
                if isinstance(nm, str) and nm not in PRESETS:
                    raise ValueError(f"{o}.terrain = {nm!r} is not a preset; valid: {sorted(PRESETS)}")
                if not isinstance(nm, (str, TerrainConfig)):
                    raise ValueError(f"{o}.terrain list entries must be preset names or TerrainConfig, got "
                                     f"{type(nm).__name__}")
            put("fixed_terrain", None)
            # one seed stream per preset of the list; each episode picks a preset with the env's generator
            ov = {} if self.memory_refine is None else {"memory_refine": int(self.memory_refine)}
            put("samplers", tuple(TerrainSampler(nm, seed=self.terrain_seed, split=self.split, overrides=dict(ov))
                                  for nm in names))
        else:
            raise ValueError(f"{o}.terrain must be a preset name, a list of them, a TerrainConfig, a TerrainSampler "
                             f"or a Terrain, got {type(terrain).__name__}")

    def replace(self, **changes: Any) -> "EnvConfig":
        return dataclasses.replace(self, **changes)
