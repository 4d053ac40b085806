"""The reward: named terms, their default weights, and the kernel that weights them and decides termination.

``TERMS`` fixes the order of the terms (the columns of the kernel's ``terms`` array and of the weight
vector); ``R_*`` are their indices.  Each term is minus its weight times (see ``tracked_env.env``):

- ``seat_vertical``: Wk-weighted seat z acceleration squared, mean over the control step [(m/s^2)^2];
- ``seat_horizontal``: the Wd-weighted x and y, squared and summed;
- ``roll_acc`` / ``pitch_acc``: We-weighted angular accelerations squared [(rad/s^2)^2];
- ``roll_angle`` / ``pitch_angle``: the angle at the end of the step squared [rad^2];
- ``effort``: the mean squared action [-];
- ``bump_stop``: the bump/rebound stop impulse over the step [kN s].

``FLAGS`` names the rows of the kernel's ``flags`` array (termination causes), ``F_*`` their indices.
"""
from __future__ import annotations

import math

from tracked_env.jit import njit
from tracked_env.sim import layout as L

TERMS = ("seat_vertical", "seat_horizontal", "roll_acc", "pitch_acc", "roll_angle", "pitch_angle", "effort",
         "bump_stop")
(R_SEAT_VERTICAL, R_SEAT_HORIZONTAL, R_ROLL_ACC, R_PITCH_ACC, R_ROLL_ANGLE, R_PITCH_ANGLE, R_EFFORT,
 R_BUMP_STOP) = range(len(TERMS))
N_TERMS = len(TERMS)
DEFAULT_REWARD_WEIGHTS = {
    "seat_vertical": 1.0, "seat_horizontal": 1.0, "roll_acc": 0.63 ** 2, "pitch_acc": 0.40 ** 2,
    "roll_angle": 1.0, "pitch_angle": 1.0, "effort": 0.01, "bump_stop": 0.1,
}
assert tuple(DEFAULT_REWARD_WEIGHTS) == TERMS, "DEFAULT_REWARD_WEIGHTS must list the terms in TERMS order"
assert TERMS[R_BUMP_STOP] == "bump_stop" and TERMS[R_ROLL_ANGLE] == "roll_angle"

FLAGS = ("diverged", "rollover", "off_map")
F_DIVERGED, F_ROLLOVER, F_OFF_MAP = range(len(FLAGS))

# seat axes of the ISO outputs (x, y, z, roll, pitch, yaw)
_MS_X = L.OT.iso_ms
_MS_Y = L.OT.iso_ms + 1
_MS_Z = L.OT.iso_ms + 2
_MS_ROLL = L.OT.iso_ms + 3
_MS_PITCH = L.OT.iso_ms + 4


@njit
def reward_terms(out, act, w, tilt, max_steps, steps, terms, reward, term, trunc, flags):
    """The weighted reward terms ``terms`` (n, N_TERMS; order ``TERMS``), their sum ``reward`` (n,),
    termination ``term`` (n,) (diverged, rollover beyond ``tilt`` [rad], off the map: ``flags`` (3, n) rows
    ``FLAGS``) and truncation ``trunc`` (n,) at ``max_steps`` (``steps`` (n,) counted here), for every vehicle
    after a control step; ``out`` (n, N_OUT) the kernel outputs, ``act`` (n, 8) the actions, ``w``
    (N_TERMS,) the weights."""
    for e in range(out.shape[0]):
        ms0 = out[e, _MS_X]
        ms1 = out[e, _MS_Y]
        ms2 = out[e, _MS_Z]
        roll = out[e, L.OT.euler]
        pitch = out[e, L.OT.euler + 1]
        eff = 0.0
        for j in range(act.shape[1]):
            eff += act[e, j] * act[e, j]
        eff /= act.shape[1]
        terms[e, R_SEAT_VERTICAL] = -w[R_SEAT_VERTICAL] * ms2
        terms[e, R_SEAT_HORIZONTAL] = -w[R_SEAT_HORIZONTAL] * (ms0 + ms1)
        terms[e, R_ROLL_ACC] = -w[R_ROLL_ACC] * out[e, _MS_ROLL]
        terms[e, R_PITCH_ACC] = -w[R_PITCH_ACC] * out[e, _MS_PITCH]
        terms[e, R_ROLL_ANGLE] = -w[R_ROLL_ANGLE] * roll * roll
        terms[e, R_PITCH_ANGLE] = -w[R_PITCH_ANGLE] * pitch * pitch
        terms[e, R_EFFORT] = -w[R_EFFORT] * eff
        terms[e, R_BUMP_STOP] = -w[R_BUMP_STOP] * out[e, L.OT.stop_impulse] / 1000.0
        status = int(out[e, L.OT.status])
        div = (status & L.STATUS_DIVERGED) != 0
        for j in range(N_TERMS):
            if not math.isfinite(terms[e, j]):
                div = True
        r = 0.0
        for j in range(N_TERMS):
            if div:
                terms[e, j] = 0.0
            r += terms[e, j]
        reward[e] = r
        off = (status & L.STATUS_OFF_MAP) != 0
        roll_over = abs(roll) > tilt or abs(pitch) > tilt
        flags[F_DIVERGED, e] = div
        flags[F_ROLLOVER, e] = roll_over
        flags[F_OFF_MAP, e] = off
        steps[e] += 1
        term[e] = div or roll_over or off
        trunc[e] = steps[e] >= max_steps and not term[e]
