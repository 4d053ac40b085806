"""Running gear phase: wheel kinematics, torsion bars, dampers, stops, tensioner and the actuators.

Wheels 0..3 of each side sit on torsion-bar arms: the centre moves on a circle of radius ``arm_len`` about
the arm pivot, ``c(q) = pivot - arm_len (cos q, sin q)`` (q below the rearward horizontal).  The rear wheel
sits on a translational tensioner, ``c(q) = c_static + q * tens_dir``.  The generalized force on each
coordinate collects the torsion bar, the damper (a table of force against stroke speed), the progressive
bump and rebound stops and the actuator; the actuator follows its command through a first-order lag.
"""
import math

from tracked_env.params import PA, PN
from tracked_env.jit import njit, njit_inline
from tracked_env.sim.layout import (CM, N_ARMS, N_SIDES, N_WHEELS, OT, ST, W)

GRAVITY = 9.81


@njit_inline
def interp_ext(p, off_x, off_y, n, x):
    """Piecewise-linear table lookup in p[off_x:off_x+n] -> p[off_y:...], extrapolating the last segment."""
    if x <= p[off_x]:
        return p[off_y]
    for k in range(1, n):
        if x <= p[off_x + k] or k == n - 1:
            x0 = p[off_x + k - 1]
            x1 = p[off_x + k]
            y0 = p[off_y + k - 1]
            y1 = p[off_y + k]
            return y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    return p[off_y + n - 1]


@njit_inline
def stop_force(e, e_rate, k, e_ref, c):
    """Progressive bump/rebound stop: ``k e (1 + (e/e_ref)^2) + c de/dt`` while compressed (e > 0), never
    pulling."""
    if e <= 0.0:
        return 0.0
    f = k * e * (1.0 + (e / e_ref) ** 2) + c * e_rate
    return f if f > 0.0 else 0.0


@njit
def running_gear(prm, st, cmd, dt, wk, out):
    """Kinematics and suspension forces of the 10 wheels; advances the actuator lag.

    ``prm`` (N_PARAMS,) packed parameters; ``st`` (N_STATE,) state (``act_force`` is advanced by one step);
    ``cmd`` (N_CMD,) commands (``act``: fractions of ``f_act_max``, clipped to [-1, 1]); ``dt`` [s];
    ``wk`` the work buffer: writes ``cx, cz`` wheel centres [m], ``dx, dz`` dc/dq, ``ddx, ddz`` d2c/dq2 (hull
    frame), ``Q`` generalized suspension forces [N m | N] and adds the wheels' weight to ``Fw`` [N];
    ``out`` (N_OUT,): writes ``stroke`` [m] and ``stroke_rate`` [m/s].
    Returns (sum of stop forces [N], sum |F v| of the actuators [W]).
    """
    alen = prm[PA.arm_len]
    n_dv = PN.dv                                    # points of the damper table
    stops = 0.0
    act_power = 0.0
    act_alpha = 1.0 - math.exp(-dt / prm[PA.act_tau])   # exact first-order lag over one step
    for s in range(N_SIDES):
        for w in range(N_WHEELS):
            k = s * N_WHEELS + w
            qk = st[ST.q + k]
            qdk = st[ST.qd + k]
            if w < N_ARMS:
                ct = math.cos(qk)
                sn = math.sin(qk)
                px = prm[PA.pivot + 2 * w]
                pz = prm[PA.pivot + 2 * w + 1]
                wk[W.cx + k] = px - alen * ct
                wk[W.cz + k] = pz - alen * sn
                wk[W.dx + k] = alen * sn
                wk[W.dz + k] = -alen * ct
                wk[W.ddx + k] = alen * ct
                wk[W.ddz + k] = alen * sn
                # stroke (bump +) and its rate
                stroke = wk[W.cz + k] - prm[PA.wheel_static + 2 * w + 1]
                srate = wk[W.dz + k] * qdk
                out[OT.stroke + k] = stroke
                out[OT.stroke_rate + k] = srate
                Qk = prm[PA.tau_pre + w] + prm[PA.k_tor + w] * (prm[PA.arm_angle0] - qk)
                fv = 0.0   # vertical force on the wheel, + up
                if prm[PA.damper_on + w] > 0.5:
                    fd = interp_ext(prm, PA.dv, PA.dfb, n_dv, abs(srate)) if srate > 0.0 else \
                        interp_ext(prm, PA.dv, PA.dfr, n_dv, abs(srate))
                    fv -= fd if srate > 0.0 else -fd
                f = stop_force(stroke - prm[PA.bump], srate, prm[PA.k_stop], prm[PA.e_stop], prm[PA.c_stop])
                fv -= f
                stops += f
                f = stop_force(-prm[PA.rebound] - stroke, -srate, prm[PA.k_stop], prm[PA.e_stop], prm[PA.c_stop])
                fv += f
                stops += f
                # actuator: first-order lag toward the saturated command
                a_idx = ST.act_force + s * N_ARMS + w
                fmax = prm[PA.f_act_max]
                fc = cmd[CM.act + s * N_ARMS + w]
                if fc > 1.0:
                    fc = 1.0
                elif fc < -1.0:
                    fc = -1.0
                fc = fc * fmax
                fa = st[a_idx]
                fa += (fc - fa) * act_alpha
                st[a_idx] = fa
                fv -= fa
                act_power += abs(fa * srate)
                Qk += fv * wk[W.dz + k]
                wk[W.Q + k] = Qk
            else:
                tdx = prm[PA.tens_dir]
                tdz = prm[PA.tens_dir + 1]
                wk[W.cx + k] = prm[PA.wheel_static + 2 * w] + qk * tdx
                wk[W.cz + k] = prm[PA.wheel_static + 2 * w + 1] + qk * tdz
                wk[W.dx + k] = tdx
                wk[W.dz + k] = tdz
                wk[W.ddx + k] = 0.0
                wk[W.ddz + k] = 0.0
                out[OT.stroke + k] = wk[W.cz + k] - prm[PA.wheel_static + 2 * w + 1]
                out[OT.stroke_rate + k] = tdz * qdk
                Qk = prm[PA.tens_pre] - prm[PA.k_tens] * qk - prm[PA.c_tens] * qdk
                f = stop_force(qk - prm[PA.tens_travel], qdk, prm[PA.k_stop], prm[PA.e_stop], prm[PA.c_stop])
                Qk -= f
                stops += f
                f = stop_force(-prm[PA.tens_travel] - qk, -qdk, prm[PA.k_stop], prm[PA.e_stop], prm[PA.c_stop])
                Qk += f
                stops += f
                wk[W.Q + k] = Qk
            m = prm[PA.m_wheel + w]
            wk[W.Fw + 3 * k + 2] -= m * GRAVITY
    return stops, act_power
