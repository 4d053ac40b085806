"""Hull phase: external loads on the hull, the coupled hull + wheel accelerations (the wheel equations
eliminated into a 6x6 system for the hull: a Schur complement, the unsprung inertia coupled exactly),
semi-implicit Euler integration and the outputs of the new state with the divergence check.

The wheels are point masses on paths c(q) fixed in the hull frame (massless arms).  For wheel k with unit
path direction u = c'/|c'|, the acceleration in the body frame is w = A + alpha x r + b + u |c'| qdd with
the bias b = omega x (omega x r) + 2 omega x (c' qd) + c'' qd^2; its equation along the path gives qdd,
and the rest (the constraint force normal to the path) acts on the hull.
"""
import math

import numpy as np

from tracked_env.jit import njit, njit_inline
from tracked_env.params import N_PARAMS, PA
from tracked_env.sim.hull_frame import add_hull_force, quat_to_rot
from tracked_env.sim.layout import (CM, MODE_PRESCRIBED, N_SIDES, N_STATE, N_WHEELS, N_WHEELS_ALL, N_WORK, OT, ST,
                                    W, WN)

V_LIMIT = 100.0      # |v| [m/s] beyond which a vehicle counts as diverged
W_LIMIT = 50.0       # |omega| [rad/s]


@njit_inline
def heading(R):
    """Horizontal unit vectors of the hull's heading (hx, hy) and lateral axis (eyhx, eyhy), world."""
    exw0, exw1 = R[0, 0], R[1, 0]
    eyw0, eyw1 = R[0, 1], R[1, 1]
    hh = math.sqrt(exw0 * exw0 + exw1 * exw1)
    hx = exw0 / hh if hh > 1e-9 else 1.0
    hy = exw1 / hh if hh > 1e-9 else 0.0
    eyn = math.sqrt(eyw0 * eyw0 + eyw1 * eyw1)
    eyhx = eyw0 / eyn if eyn > 1e-9 else 0.0
    eyhy = eyw1 / eyn if eyn > 1e-9 else 1.0
    return hx, hy, eyhx, eyhy


@njit
def hull_loads(prm, st, cmd, dt, R, hx, hy, wk, out):
    """Aerodynamic drag at the CG (-1/2 rho C_d A |v| v), the crane's vertical force ``cmd[lift]`` [N] and,
    with ``cmd[hold]``, the dynamometer that holds the forward speed at ``cmd[speed]`` (a PI on the speed
    error, pulling at the ground line under the CG; it also holds the heading) into ``Fh`` (world) and ``Th``
    (body) of the work buffer ``wk``."""
    vmag = math.sqrt(st[ST.vel] * st[ST.vel] + st[ST.vel + 1] * st[ST.vel + 1] + st[ST.vel + 2] * st[ST.vel + 2])
    wk[W.Fh] -= prm[PA.drag] * vmag * st[ST.vel]
    wk[W.Fh + 1] -= prm[PA.drag] * vmag * st[ST.vel + 1]
    wk[W.Fh + 2] -= prm[PA.drag] * vmag * st[ST.vel + 2]
    # crane: a vertical force on the hull CG (scenarios lower the vehicle gently onto the soil)
    wk[W.Fh + 2] += cmd[CM.lift]
    if cmd[CM.hold] > 0.5:
        mtot = prm[PA.m_hull]
        for k in range(N_WHEELS_ALL):
            mtot += prm[PA.m_wheel + (k % N_WHEELS)]
        vf = st[ST.vel] * hx + st[ST.vel + 1] * hy
        err = vf - cmd[CM.speed]
        st[ST.hold_int] += err * dt
        fh = -mtot * (20.0 * err + 100.0 * st[ST.hold_int])
        out[OT.hold_force] = fh
        # the dynamometer pulls at the ground line under the CG (no pitch couple with the thrust, as the
        # uniform-load theories it is compared with assume)
        add_hull_force(wk, R, 0.0, 0.0, prm[PA.ground_z], fh * hx, fh * hy, 0.0)
        # the dynamometer also keeps the vehicle straight: it damps the yaw rate
        wk[W.Th + 2] -= 20.0 * prm[PA.inertia + 2] * st[ST.omega + 2]


@njit
def solve6(A, b):
    """Gaussian elimination with partial pivoting, in place; solution in b."""
    n = 6
    for c in range(n):
        piv = c
        big = abs(A[c, c])
        for r in range(c + 1, n):
            if abs(A[r, c]) > big:
                big = abs(A[r, c])
                piv = r
        if piv != c:
            for k in range(n):
                tmp = A[c, k]
                A[c, k] = A[piv, k]
                A[piv, k] = tmp
            tmp = b[c]
            b[c] = b[piv]
            b[piv] = tmp
        inv = 1.0 / A[c, c]
        for r in range(c + 1, n):
            f = A[r, c] * inv
            if f != 0.0:
                for k in range(c, n):
                    A[r, k] -= f * A[c, k]
                b[r] -= f * b[c]
    for c in range(n - 1, -1, -1):
        s = b[c]
        for k in range(c + 1, n):
            s -= A[c, k] * b[k]
        b[c] = s / A[c, c]


@njit_inline
def _eliminate_wheel(wk, R, st, m, qd, Qk, k):
    """Add wheel k's elimination to the hull system ``M``, ``rhs`` of ``wk`` and keep its path data
    (``wu``, ``wb``, ``wg``, ``wl``) for the back substitution.  Reads ``wr`` (position, body), ``dx``,
    ``dz``, ``ddx``, ``ddz`` and ``Fw`` (world force) of wheel k; ``m`` mass [kg], ``qd`` rate, ``Qk`` generalized
    force."""
    o0, o1, o2 = st[ST.omega], st[ST.omega + 1], st[ST.omega + 2]
    dXk = wk[W.dx + k]
    dZk = wk[W.dz + k]
    r0, r1, r2 = wk[W.wr + 3 * k], wk[W.wr + 3 * k + 1], wk[W.wr + 3 * k + 2]
    ln = math.sqrt(dXk * dXk + dZk * dZk)
    wk[W.wl + k] = ln
    wk[W.uv] = dXk / ln
    wk[W.uv + 1] = 0.0
    wk[W.uv + 2] = dZk / ln
    wk[W.wu + 3 * k] = wk[W.uv]
    wk[W.wu + 3 * k + 1] = 0.0
    wk[W.wu + 3 * k + 2] = wk[W.uv + 2]
    # body force on the wheel
    for a in range(3):
        wk[W.fb + a] = (R[0, a] * wk[W.Fw + 3 * k] + R[1, a] * wk[W.Fw + 3 * k + 1]
                        + R[2, a] * wk[W.Fw + 3 * k + 2])
    # bias acceleration omega x (omega x r) + 2 omega x (d qd) + d' qd^2
    ox = o1 * r2 - o2 * r1
    oy = o2 * r0 - o0 * r2
    oz = o0 * r1 - o1 * r0
    vdx = dXk * qd
    vdz = dZk * qd
    wk[W.bb] = (o1 * oz - o2 * oy) + 2.0 * (o1 * vdz) + wk[W.ddx + k] * qd * qd
    wk[W.bb + 1] = (o2 * ox - o0 * oz) + 2.0 * (o2 * vdx - o0 * vdz)
    wk[W.bb + 2] = (o0 * oy - o1 * ox) + 2.0 * (-o1 * vdx) + wk[W.ddz + k] * qd * qd
    wk[W.wb + 3 * k] = wk[W.bb]
    wk[W.wb + 3 * k + 1] = wk[W.bb + 1]
    wk[W.wb + 3 * k + 2] = wk[W.bb + 2]
    g = (wk[W.uv] * wk[W.fb] + wk[W.uv + 2] * wk[W.fb + 2] + Qk / ln) / m
    wk[W.wg + k] = g
    for a in range(3):
        for c in range(3):
            wk[W.Pm + 3 * a + c] = (1.0 if a == c else 0.0) - wk[W.uv + a] * wk[W.uv + c]
    wk[W.Sk + 1] = -r2
    wk[W.Sk + 2] = r1
    wk[W.Sk + 3] = r2
    wk[W.Sk + 3 + 2] = -r0
    wk[W.Sk + 6] = -r1
    wk[W.Sk + 6 + 1] = r0
    for a in range(3):
        for c in range(3):
            wk[W.SP + 3 * a + c] = (wk[W.Sk + 3 * a] * wk[W.Pm + c] + wk[W.Sk + 3 * a + 1] * wk[W.Pm + 3 + c]
                                    + wk[W.Sk + 3 * a + 2] * wk[W.Pm + 6 + c])
    # residual force the wheel passes on: f - m P b - m u g
    for a in range(3):
        pb = (wk[W.Pm + 3 * a] * wk[W.bb] + wk[W.Pm + 3 * a + 1] * wk[W.bb + 1]
              + wk[W.Pm + 3 * a + 2] * wk[W.bb + 2])
        wk[W.tmp3 + a] = wk[W.fb + a] - m * pb - m * wk[W.uv + a] * g
    wk[W.rhs] += wk[W.tmp3]
    wk[W.rhs + 1] += wk[W.tmp3 + 1]
    wk[W.rhs + 2] += wk[W.tmp3 + 2]
    wk[W.rhs + 3] += r1 * wk[W.tmp3 + 2] - r2 * wk[W.tmp3 + 1]
    wk[W.rhs + 4] += r2 * wk[W.tmp3] - r0 * wk[W.tmp3 + 2]
    wk[W.rhs + 5] += r0 * wk[W.tmp3 + 1] - r1 * wk[W.tmp3]
    for a in range(3):
        for c in range(3):
            wk[W.M + 6 * a + c] += m * wk[W.Pm + 3 * a + c]
            wk[W.M + 6 * a + 3 + c] -= m * (wk[W.Pm + 3 * a] * wk[W.Sk + c] + wk[W.Pm + 3 * a + 1] * wk[W.Sk + 3 + c]
                                            + wk[W.Pm + 3 * a + 2] * wk[W.Sk + 6 + c])
            wk[W.M + 6 * (3 + a) + c] += m * wk[W.SP + 3 * a + c]
            wk[W.M + 6 * (3 + a) + 3 + c] -= m * (wk[W.SP + 3 * a] * wk[W.Sk + c]
                                                  + wk[W.SP + 3 * a + 1] * wk[W.Sk + 3 + c]
                                                  + wk[W.SP + 3 * a + 2] * wk[W.Sk + 6 + c])


@njit
def hull_accelerations(prm, st, R, wk):
    """The coupled hull + 10 wheel-coordinate accelerations.

    Reads the hull loads ``Fh`` (world, at the CG) and ``Th`` (body), the wheel positions ``wr`` (10, 3)
    (body, relative to the CG), path derivatives ``dx``, ``dz``, ``ddx``, ``ddz``, generalized forces ``Q``
    and wheel forces ``Fw`` (world) of the work buffer ``wk``; ``st`` for omega and the wheel rates.
    Writes ``qdd`` and returns (A body [m/s^2], alpha body [rad/s^2]) as six scalars.
    """
    mh = prm[PA.m_hull]
    for a in range(3):
        wk[W.M + 6 * a + a] = mh
    wk[W.M + 6 * 3 + 3] = prm[PA.inertia]
    wk[W.M + 6 * 4 + 4] = prm[PA.inertia + 1]
    wk[W.M + 6 * 5 + 5] = prm[PA.inertia + 2]
    # body-frame hull force
    for a in range(3):
        wk[W.rhs + a] = R[0, a] * wk[W.Fh] + R[1, a] * wk[W.Fh + 1] + R[2, a] * wk[W.Fh + 2]
    Iw0 = prm[PA.inertia] * st[ST.omega]
    Iw1 = prm[PA.inertia + 1] * st[ST.omega + 1]
    Iw2 = prm[PA.inertia + 2] * st[ST.omega + 2]
    wk[W.rhs + 3] = wk[W.Th] - (st[ST.omega + 1] * Iw2 - st[ST.omega + 2] * Iw1)
    wk[W.rhs + 4] = wk[W.Th + 1] - (st[ST.omega + 2] * Iw0 - st[ST.omega] * Iw2)
    wk[W.rhs + 5] = wk[W.Th + 2] - (st[ST.omega] * Iw1 - st[ST.omega + 1] * Iw0)
    for k in range(N_WHEELS_ALL):
        _eliminate_wheel(wk, R, st, prm[PA.m_wheel + k % N_WHEELS], st[ST.qd + k], wk[W.Q + k], k)
    solve6(wk[W.M:W.M + WN.M].reshape((6, 6)), wk[W.rhs:W.rhs + WN.rhs])
    Ab0, Ab1, Ab2 = wk[W.rhs], wk[W.rhs + 1], wk[W.rhs + 2]
    al0, al1, al2 = wk[W.rhs + 3], wk[W.rhs + 4], wk[W.rhs + 5]
    for k in range(N_WHEELS_ALL):
        r0, r1, r2 = wk[W.wr + 3 * k], wk[W.wr + 3 * k + 1], wk[W.wr + 3 * k + 2]
        # w = A + alpha x r + b
        w0 = Ab0 + (al1 * r2 - al2 * r1) + wk[W.wb + 3 * k]
        w1 = Ab1 + (al2 * r0 - al0 * r2) + wk[W.wb + 3 * k + 1]
        w2 = Ab2 + (al0 * r1 - al1 * r0) + wk[W.wb + 3 * k + 2]
        wk[W.qdd + k] = (wk[W.wg + k] - (wk[W.wu + 3 * k] * w0 + wk[W.wu + 3 * k + 1] * w1
                                         + wk[W.wu + 3 * k + 2] * w2)) / wk[W.wl + k]
    return Ab0, Ab1, Ab2, al0, al1, al2


@njit
def wheel_positions(prm, wk):
    """``wr`` (10, 3) of the work buffer: wheel centres (body, relative to the CG) from ``cx``, ``cz`` and
    the side's y = +-gauge/2."""
    half_gauge = 0.5 * prm[PA.gauge]
    for k in range(N_WHEELS_ALL):
        wk[W.wr + 3 * k] = wk[W.cx + k]
        wk[W.wr + 3 * k + 1] = half_gauge if k < N_WHEELS else -half_gauge
        wk[W.wr + 3 * k + 2] = wk[W.cz + k]


@njit
def _hull_accelerations_entry(prm, st, R, wk):
    return hull_accelerations(prm, st, R, wk)


def solve_accelerations(m_hull, inertia, m_wheel, R, omega, F_hull, T_hull, r, d, dd, qd, Q, F_wheel):
    """``hull_accelerations`` for given inputs (a test entry): m_hull [kg], inertia (3,) [kg m^2], m_wheel
    (10,) [kg] (one mass per station: both sides equal), R (3, 3) body->world, omega (3,) body [rad/s],
    F_hull (3,) world [N], T_hull (3,) body [N m], r (10, 3) wheel centres, body [m], d and dd (10, 3) dc/dq
    and d2c/dq2 in the body frame (the paths lie in the hull's x-z plane: the y components must be 0),
    qd (10,), Q (10,), F_wheel (10, 3) world [N].  Returns (A body (3,), alpha body (3,), qdd (10,))."""
    m_wheel = np.asarray(m_wheel, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    dd = np.asarray(dd, dtype=np.float64)
    if np.any(m_wheel[:N_WHEELS] != m_wheel[N_WHEELS:]):
        raise ValueError("solve_accelerations: m_wheel must be the same per station on both sides")
    if np.any(d[:, 1] != 0.0) or np.any(dd[:, 1] != 0.0):
        raise ValueError("solve_accelerations: the wheel paths lie in the hull's x-z plane (d, dd y = 0)")
    prm = np.zeros(N_PARAMS)
    prm[PA.m_hull] = m_hull
    prm[PA.inertia:PA.inertia + 3] = inertia
    prm[PA.m_wheel:PA.m_wheel + N_WHEELS] = m_wheel[:N_WHEELS]
    st = np.zeros(N_STATE)
    st[ST.omega:ST.omega + 3] = omega
    st[ST.qd:ST.qd + N_WHEELS_ALL] = qd
    wk = np.zeros(N_WORK)
    wk[W.Fh:W.Fh + 3] = F_hull
    wk[W.Th:W.Th + 3] = T_hull
    wk[W.Q:W.Q + N_WHEELS_ALL] = Q
    wk[W.dx:W.dx + N_WHEELS_ALL] = d[:, 0]
    wk[W.dz:W.dz + N_WHEELS_ALL] = d[:, 2]
    wk[W.ddx:W.ddx + N_WHEELS_ALL] = dd[:, 0]
    wk[W.ddz:W.ddz + N_WHEELS_ALL] = dd[:, 2]
    wk[W.wr:W.wr + WN.wr] = np.asarray(r, dtype=np.float64).ravel()
    wk[W.Fw:W.Fw + WN.Fw] = np.asarray(F_wheel, dtype=np.float64).ravel()
    acc = _hull_accelerations_entry(prm, st, np.ascontiguousarray(R, dtype=np.float64), wk)
    return np.array(acc[:3]), np.array(acc[3:]), wk[W.qdd:W.qdd + WN.qdd].copy()


@njit
def integrate(st, mode, dt, wk, Ab0, Ab1, Ab2, al0, al1, al2, R):
    """Semi-implicit Euler: velocities from the accelerations (A body, alpha body), then positions; the
    quaternion by its kinematic equation, renormalised; wheel coordinates from ``qdd``; sprockets from
    ``wdot`` (not in the prescribed mode); time.  Returns the world CG acceleration (3 scalars)."""
    aw0 = R[0, 0] * Ab0 + R[0, 1] * Ab1 + R[0, 2] * Ab2
    aw1 = R[1, 0] * Ab0 + R[1, 1] * Ab1 + R[1, 2] * Ab2
    aw2 = R[2, 0] * Ab0 + R[2, 1] * Ab1 + R[2, 2] * Ab2
    st[ST.vel] += aw0 * dt
    st[ST.vel + 1] += aw1 * dt
    st[ST.vel + 2] += aw2 * dt
    st[ST.omega] += al0 * dt
    st[ST.omega + 1] += al1 * dt
    st[ST.omega + 2] += al2 * dt
    st[ST.pos] += st[ST.vel] * dt
    st[ST.pos + 1] += st[ST.vel + 1] * dt
    st[ST.pos + 2] += st[ST.vel + 2] * dt
    qw, qx, qy, qz = st[ST.quat], st[ST.quat + 1], st[ST.quat + 2], st[ST.quat + 3]
    hdt = 0.5 * dt
    nw = qw + hdt * (-qx * st[ST.omega] - qy * st[ST.omega + 1] - qz * st[ST.omega + 2])
    nx_ = qx + hdt * (qw * st[ST.omega] + qy * st[ST.omega + 2] - qz * st[ST.omega + 1])
    ny_ = qy + hdt * (qw * st[ST.omega + 1] + qz * st[ST.omega] - qx * st[ST.omega + 2])
    nz_ = qz + hdt * (qw * st[ST.omega + 2] + qx * st[ST.omega + 1] - qy * st[ST.omega])
    qn = math.sqrt(nw * nw + nx_ * nx_ + ny_ * ny_ + nz_ * nz_)
    st[ST.quat] = nw / qn
    st[ST.quat + 1] = nx_ / qn
    st[ST.quat + 2] = ny_ / qn
    st[ST.quat + 3] = nz_ / qn
    for k in range(N_WHEELS_ALL):
        st[ST.qd + k] += wk[W.qdd + k] * dt
        st[ST.q + k] += st[ST.qd + k] * dt
    for s in range(N_SIDES):
        if mode != MODE_PRESCRIBED:
            st[ST.sprocket_speed + s] += wk[W.wdot + s] * dt
        st[ST.sprocket_angle + s] += st[ST.sprocket_speed + s] * dt
    st[ST.time] += dt
    return aw0, aw1, aw2


@njit
def state_outputs(st, R, out):
    """Euler angles (ZYX roll, pitch, yaw) and forward speed of the new state into ``out``; True while the
    state is finite and within the speed limits (|v| <= V_LIMIT, |omega| <= W_LIMIT)."""
    quat_to_rot(st[ST.quat:ST.quat + 4], R)
    out[OT.euler] = math.atan2(R[2, 1], R[2, 2])
    sp = -R[2, 0]
    if sp > 1.0:
        sp = 1.0
    elif sp < -1.0:
        sp = -1.0
    out[OT.euler + 1] = math.asin(sp)
    out[OT.euler + 2] = math.atan2(R[1, 0], R[0, 0])
    hh = math.sqrt(R[0, 0] ** 2 + R[1, 0] ** 2)
    out[OT.forward_speed] = (st[ST.vel] * R[0, 0] + st[ST.vel + 1] * R[1, 0]) / hh if hh > 1e-9 else 0.0
    for a in range(N_STATE):
        if not math.isfinite(st[a]):
            return False
    vmag = math.sqrt(st[ST.vel] ** 2 + st[ST.vel + 1] ** 2 + st[ST.vel + 2] ** 2)
    wmag = math.sqrt(st[ST.omega] ** 2 + st[ST.omega + 1] ** 2 + st[ST.omega + 2] ** 2)
    return not (vmag > V_LIMIT or wmag > W_LIMIT)
