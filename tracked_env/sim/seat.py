"""Seat phase: the seat point's acceleration and the ISO 2631-1 frequency weightings at the simulator rate.

The seat point s (hull frame) accelerates with A + alpha x s + omega x (omega x s) (body frame, gravity
not included).  Its three linear components (x, y: Wd; z: Wk) and the hull's angular accelerations (roll,
pitch, yaw: We) run through streaming biquad cascades (direct form II transposed; coefficients packed in
``params['iso_sos']`` by ``tracked_env.comfort.iso_sos_block``); the weighted values, their mean square,
fourth-power sum (VDV) and peak accumulate over the substeps of one kernel call.
"""
from tracked_env.jit import njit
from tracked_env.params import PA
from tracked_env.sim.layout import (N_AXES, N_BIQUAD, OT, ST)

SOS_ROW = 6          # b0 b1 b2 1 a1 a2


@njit
def seat_acceleration(prm, om, Ab0, Ab1, Ab2, al0, al1, al2, out):
    """``out[seat_acc]`` [m/s^2] (body frame) of the seat point ``prm[seat]`` from the hull's A (body)
    [m/s^2], alpha (body) [rad/s^2] and omega ``om`` (body) [rad/s]; ``out[alpha]`` = alpha."""
    out[OT.alpha] = al0
    out[OT.alpha + 1] = al1
    out[OT.alpha + 2] = al2
    s0, s1, s2 = prm[PA.seat], prm[PA.seat + 1], prm[PA.seat + 2]
    ox = om[1] * s2 - om[2] * s1
    oy = om[2] * s0 - om[0] * s2
    oz = om[0] * s1 - om[1] * s0
    out[OT.seat_acc] = Ab0 + (al1 * s2 - al2 * s1) + (om[1] * oz - om[2] * oy)
    out[OT.seat_acc + 1] = Ab1 + (al2 * s0 - al0 * s2) + (om[2] * ox - om[0] * oz)
    out[OT.seat_acc + 2] = Ab2 + (al0 * s1 - al1 * s0) + (om[0] * oy - om[1] * ox)


@njit
def iso_filters(prm, st, dt, n_sub, out):
    """One sample of the six ISO 2631-1 weighting filters: input ``out[seat_acc]`` then ``out[alpha]``,
    filter states ``st[iso_z]`` (axis, biquad, 2) advanced; ``iso_aw`` = the weighted values, and ``iso_ms``
    (+ aw^2 / n_sub), ``iso_q4`` (+ aw^4 dt), ``iso_peak`` (max |aw|) accumulated."""
    for ax in range(N_AXES):
        xin = out[OT.seat_acc + ax] if ax < 3 else out[OT.alpha + ax - 3]
        yv = xin
        for k in range(N_BIQUAD):
            c = PA.iso_sos + (ax * N_BIQUAD + k) * SOS_ROW
            zi = ST.iso_z + (ax * N_BIQUAD + k) * 2
            o_ = prm[c] * yv + st[zi]
            st[zi] = prm[c + 1] * yv - prm[c + 4] * o_ + st[zi + 1]
            st[zi + 1] = prm[c + 2] * yv - prm[c + 5] * o_
            yv = o_
        out[OT.iso_aw + ax] = yv
        y2 = yv * yv
        out[OT.iso_ms + ax] += y2 / n_sub
        out[OT.iso_q4 + ax] += y2 * y2 * dt
        if abs(yv) > out[OT.iso_peak + ax]:
            out[OT.iso_peak + ax] = abs(yv)
