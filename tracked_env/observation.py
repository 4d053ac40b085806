"""The observation: its layout table, the kernels that build it, and the table of ``tracked_env.env``.

``OBS_FIELDS`` is the one definition of the base observation's columns: ``(name, size, scale, unit,
description)`` in order, the observed quantity divided by ``scale`` (``None``: by each vehicle's actuator
force limit).  ``OBS`` and ``OBS_SCALE`` are its slices and scales by name; ``obs_layout(cfg)`` adds the
optional fields a configuration appends (``PREVIEW_FIELD``, ``PREVIOUS_ACTION_FIELD``).  The kernel
``base_observation`` writes its columns from these slices (module constants: numba bakes them in), and the
markdown table in ``tracked_env.env``'s docstring is checked against ``markdown_table()`` by a test.
"""
from __future__ import annotations

import math
from typing import Any

from tracked_env.jit import njit
from tracked_env.sim import layout as L
from tracked_env.sim.soil import bilinear, grid_cell, memory_cell
from tracked_env.sim.state import rut_bilinear

OBS_FIELDS: tuple[tuple[str, int, float | None, str, str], ...] = (
    ("hull_vz", 1, 1.0, "m/s", "hull vertical velocity (world z)"),
    ("roll", 1, 0.2, "rad", "roll angle (ZYX Euler angles)"),
    ("pitch", 1, 0.2, "rad", "pitch angle (ZYX Euler angles)"),
    ("roll_rate", 1, 1.0, "rad/s", "roll rate (body x)"),
    ("pitch_rate", 1, 1.0, "rad/s", "pitch rate (body y)"),
    ("seat_acc", 3, 5.0, "m/s^2", "seat acceleration x, y, z (hull frame, no gravity)"),
    ("forward_speed", 1, 10.0, "m/s", "forward speed"),
    ("stroke", 10, 0.1, "m", "wheel strokes, left wheels 1-5 then right (+ bump)"),
    ("stroke_rate", 10, 0.5, "m/s", "wheel stroke rates"),
    ("actuator_force", 8, None, "N", "actuator forces, left stations 1-4 then right"),
)
# appended by the configuration, in this order (the preview's size is 2 * preview_points)
PREVIEW_FIELD = ("preview", None, 0.2, "m", "(preview=True) terrain height ahead of the left then the right "
                 "track above the hull's ground line, `preview_points` points `preview_step_m` apart")
PREVIOUS_ACTION_FIELD = ("previous_action", 8, 1.0, "-", "(previous_action=True) the previous action")

OBS_LIMIT = 10.0         # every column is clipped to [-OBS_LIMIT, OBS_LIMIT]


def _slices(fields) -> dict[str, slice]:
    out, o = {}, 0
    for name, size, *_ in fields:
        out[name] = slice(o, o + size)
        o += size
    return out


OBS: dict[str, slice] = _slices(OBS_FIELDS)
OBS_SCALE: dict[str, float | None] = {f[0]: f[2] for f in OBS_FIELDS}
N_BASE_OBS = sum(f[1] for f in OBS_FIELDS)
assert N_BASE_OBS == 37


def obs_fields(cfg: Any) -> tuple:
    """The fields of the observation of a configuration (``preview``, ``preview_points``,
    ``previous_action``), sizes filled in."""
    fields = list(OBS_FIELDS)
    if cfg.preview:
        fields.append((PREVIEW_FIELD[0], 2 * cfg.preview_points) + PREVIEW_FIELD[2:])
    if cfg.previous_action:
        fields.append(PREVIOUS_ACTION_FIELD)
    return tuple(fields)


def obs_layout(cfg: Any) -> dict[str, slice]:
    """Name -> column slice of the whole observation of a configuration."""
    return _slices(obs_fields(cfg))


def markdown_table() -> str:
    """The observation table of ``tracked_env.env``'s docstring, generated from the fields."""
    rows = ["| index | quantity | unit | scaling |", "|---|---|---|---|"]
    for (name, size, scale, unit, desc) in OBS_FIELDS:
        s = OBS[name]
        index = f"{s.start}" if size == 1 else f"{s.start}..{s.stop - 1}"
        rows.append(f"| {index} | `{name}`: {desc} | {unit} | {_scale_text(scale)} |")
    name, _, scale, unit, desc = PREVIEW_FIELD
    rows.append(f"| {N_BASE_OBS}.. | `{name}`: {desc} | {unit} | {_scale_text(scale)} |")
    name, _, scale, unit, desc = PREVIOUS_ACTION_FIELD
    rows.append(f"| .. | `{name}`: {desc} | {unit} | {_scale_text(scale)} |")
    return "\n".join(rows)


def _scale_text(scale: float | None) -> str:
    return "/ force limit" if scale is None else f"/ {scale:g}"


# kernel constants: column offsets, sizes and scales of the base fields
_VZ = OBS["hull_vz"].start
_ROLL = OBS["roll"].start
_PITCH = OBS["pitch"].start
_ROLL_RATE = OBS["roll_rate"].start
_PITCH_RATE = OBS["pitch_rate"].start
_SEAT = OBS["seat_acc"].start
_N_SEAT = OBS["seat_acc"].stop - _SEAT
_FWD = OBS["forward_speed"].start
_STROKE = OBS["stroke"].start
_N_STROKE = OBS["stroke"].stop - _STROKE
_STROKE_RATE = OBS["stroke_rate"].start
_ACT = OBS["actuator_force"].start
_N_ACT = OBS["actuator_force"].stop - _ACT
_ANGLE_SCALE = OBS_SCALE["roll"]
_SEAT_SCALE = OBS_SCALE["seat_acc"]
_FWD_SCALE = OBS_SCALE["forward_speed"]
_STROKE_SCALE = OBS_SCALE["stroke"]
_STROKE_RATE_SCALE = OBS_SCALE["stroke_rate"]
# the quantities observed unscaled (divided by nothing), and the sizes the kernel's loops assume
assert OBS_SCALE["hull_vz"] == OBS_SCALE["roll_rate"] == OBS_SCALE["pitch_rate"] == 1.0
assert OBS_SCALE["pitch"] == _ANGLE_SCALE
assert OBS["stroke_rate"].stop - _STROKE_RATE == _N_STROKE == L.OUT["stroke"].stop - L.OT.stroke
assert _N_ACT == L.STATE["act_force"].stop - L.ST.act_force and _N_SEAT == L.OUT["seat_acc"].stop - L.OT.seat_acc


@njit
def base_observation(state, out, fmax, o):
    """The base columns (``OBS``) of the observation ``o`` (n, >= N_BASE_OBS) of every vehicle from its
    state (n, N_STATE) and outputs (n, N_OUT); ``fmax`` (n,) each vehicle's actuator force limit [N]."""
    for e in range(state.shape[0]):
        o[e, _VZ] = state[e, L.ST.vel + 2]
        o[e, _ROLL] = out[e, L.OT.euler] / _ANGLE_SCALE
        o[e, _PITCH] = out[e, L.OT.euler + 1] / _ANGLE_SCALE
        o[e, _ROLL_RATE] = state[e, L.ST.omega]
        o[e, _PITCH_RATE] = state[e, L.ST.omega + 1]
        for j in range(_N_SEAT):
            o[e, _SEAT + j] = out[e, L.OT.seat_acc + j] / _SEAT_SCALE
        o[e, _FWD] = out[e, L.OT.forward_speed] / _FWD_SCALE
        for j in range(_N_STROKE):
            o[e, _STROKE + j] = out[e, L.OT.stroke + j] / _STROKE_SCALE
            o[e, _STROKE_RATE + j] = out[e, L.OT.stroke_rate + j] / _STROKE_RATE_SCALE
        for j in range(_N_ACT):
            o[e, _ACT + j] = state[e, L.ST.act_force + j] / fmax[e]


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


@njit
def preview_batch(state, out, ground_z, x_first, gauge, n_points, step_m, slot, elev, gv, tmap, trut, btmap, btrut,
                  result):
    """Surface height (with each vehicle's own ruts over its terrain's shared old ruts ``btmap``, ``btrut``:
    ``state.rut_bilinear``) ahead of the left and right track, relative to the
    hull's ground line, at ``n_points`` points ``step_m`` apart beyond the first road wheel [m]; 0 off the
    map.  ``result`` (n, 2 n_points)."""
    for e in range(state.shape[0]):
        k = slot[e]
        yaw = out[e, L.OT.euler + 2]
        cx = math.cos(yaw)
        sy = math.sin(yaw)
        g = 0.5 * gauge[e]
        zg = state[e, L.ST.pos + 2] + ground_z[e]
        for side in range(L.N_SIDES):
            off = g if side == 0 else -g
            for i in range(n_points):
                d = x_first[e] + (i + 1) * step_m
                px = state[e, L.ST.pos] + d * cx - off * sy
                py = state[e, L.ST.pos + 1] + d * sy + off * cx
                ii, jj, tx, ty = grid_cell(gv[k], px, py)
                v = 0.0
                if ii >= 0:
                    v = bilinear(elev[k], ii, jj, tx, ty) - zg
                    mi, mj, mtx, mty = memory_cell(gv[k], px, py)
                    if mi >= 0:
                        v -= rut_bilinear(tmap[e], trut[e], btmap[k], btrut, mi, mj, mtx, mty)
                result[e, side * n_points + i] = v
