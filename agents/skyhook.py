"""Skyhook controllers on the observation of TrackedVehicle-v0.

Per-station skyhook: each actuator pushes against the absolute vertical velocity of the hull at its
mount, ``F_i = -c_sky v_i`` with ``v_i = v_z - x_i q + y_i p`` (hull vertical velocity, pitch rate q (+ nose
down), roll rate p (+ right side down), station position (x_i, y_i) in the hull frame), saturated at the
force limit.  Modal skyhook: heave, pitch and roll forces ``F = -c_h v_z``, ``M_y = -c_p q``,
``M_x = -c_r p`` allocated to the eight stations by least squares (minimum-norm pseudo-inverse of the
allocation matrix).  Gains: ``agents/skyhook_gains.json``, written by ``python -m agents.tune_skyhook``
(training terrains only).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from agents.base import as_batch
from tracked_env.observation import OBS, OBS_SCALE
from tracked_env.params import VehicleParams

GAINS_FILE = Path(__file__).with_name("skyhook_gains.json")


def station_positions(vp: VehicleParams) -> np.ndarray:
    """(8, 2) hull-frame (x, y) of the actuator stations: left stations 1-4, then right."""
    xs = np.array(vp.road_wheel_x)
    g = 0.5 * vp.track_gauge
    return np.concatenate([np.stack([xs, np.full(4, g)], 1), np.stack([xs, np.full(4, -g)], 1)])


def _field(o: np.ndarray, name: str) -> np.ndarray:
    """(n, 1) one scalar observation field in its unit (the observation's scaling undone)."""
    return o[:, OBS[name]] * OBS_SCALE[name]


def _mount_velocity(o: np.ndarray, pos: np.ndarray) -> np.ndarray:
    vz, p, q = _field(o, "hull_vz"), _field(o, "roll_rate"), _field(o, "pitch_rate")
    return vz - pos[None, :, 0] * q + pos[None, :, 1] * p


def load_gains() -> dict:
    if GAINS_FILE.exists():
        return json.loads(GAINS_FILE.read_text())
    return {"skyhook": {"c_sky": 4000.0}, "modal": {"c_heave": 30000.0, "c_pitch": 30000.0, "c_roll": 10000.0}}


class SkyhookController:
    """Per-station skyhook.  ``c_sky`` [N s/m] per station (default: the tuned gain)."""
    name = "skyhook"

    def __init__(self, c_sky: float | None = None, vehicle: VehicleParams | None = None):
        vp = vehicle or VehicleParams()
        self.c_sky = float(load_gains()["skyhook"]["c_sky"] if c_sky is None else c_sky)
        if not np.isfinite(self.c_sky) or self.c_sky < 0:
            raise ValueError(f"SkyhookController.c_sky = {self.c_sky!r} must be >= 0 N s/m")
        self.pos = station_positions(vp)
        self.fmax = vp.actuator_force_max

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o, single = as_batch(obs)
        f = -self.c_sky * _mount_velocity(o, self.pos)
        a = np.clip(f / self.fmax, -1.0, 1.0).astype(np.float32)
        return (a[0] if single else a), state


class ModalSkyhookController:
    """Heave / pitch / roll skyhook allocated to the stations by least squares."""
    name = "skyhook_modal"

    def __init__(self, c_heave: float | None = None, c_pitch: float | None = None, c_roll: float | None = None,
                 vehicle: VehicleParams | None = None):
        vp = vehicle or VehicleParams()
        g = load_gains()["modal"]
        self.c = np.array([g["c_heave"] if c_heave is None else c_heave, g["c_pitch"] if c_pitch is None else c_pitch,
                           g["c_roll"] if c_roll is None else c_roll], dtype=float)
        if not np.all(np.isfinite(self.c)) or np.any(self.c < 0):
            raise ValueError(f"ModalSkyhookController gains {self.c} must be >= 0")
        pos = station_positions(vp)
        # generalised forces of unit station forces on the hull: heave F, pitch moment (+ nose down) -x F,
        # roll moment (+ right side down) y F
        A = np.stack([np.ones(8), -pos[:, 0], pos[:, 1]])
        self.alloc = np.linalg.pinv(A)            # (8, 3)
        self.fmax = vp.actuator_force_max

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o, single = as_batch(obs)
        rates = np.concatenate([_field(o, "hull_vz"), _field(o, "pitch_rate"), _field(o, "roll_rate")], axis=1)
        modal = -self.c[None, :] * rates
        f = modal @ self.alloc.T
        a = np.clip(f / self.fmax, -1.0, 1.0).astype(np.float32)
        return (a[0] if single else a), state
