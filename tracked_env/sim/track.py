"""The discretised catenary of one span between two road wheels (Garber & Wong's ODE ``T z'' = q`` in the
real-time model's discrete form).

The span's pressure is lumped into 6 point forces at x_i = i L / 5 (i = 0..5; the end forces belong to the
wheels).  Between them the track is a straight line under the mean tension T: integrating ``T z'' = -sum F_i
delta(x - x_i)`` twice gives a piecewise-linear line whose slope jumps by -F_i / T at each interior point;
the two integration constants follow from the line passing through both wheel vertices (u_0 = u_5 = 0).
The interior forces depend on the line itself (the sinkage at x_i), so the four offsets u_i along the
chord normal solve the nonlinear equilibrium

    T (u_{i+1} - 2 u_i + u_{i-1}) / ds + F_i(u_i) = 0,   F_i = b ds p(delta_i(u_i)),   i = 1..4,

by Newton on the tridiagonal Jacobian (u >= 0: a weightless track under tension cannot sag below its
chord).  The simulator warm-starts from the previous step's offsets, so one or two iterations per step
track the quasi-static shape.
"""
import math

import numpy as np

from tracked_env.jit import njit
from tracked_env.params import PA
from tracked_env.sim.hull_frame import add_hull_force_hull_xz
from tracked_env.sim.layout import (LAST_VERTEX, NODE, NR, N_FRONT, N_INTERIOR, N_PER_SPAN, N_REAR_WRAP, N_SEG,
                                    N_SPANS, N_WHEELS, OT, ST, W, WN)
from tracked_env.sim.soil import soil_pressure

N_ROWS = NODE.size


def node_block(n_nodes: int = 4) -> np.ndarray:
    """An empty per-node block (for tests and references): unit weights, no damping, no rut."""
    nd = np.zeros((N_ROWS, n_nodes))
    nd[NR.w_span] = 1.0
    nd[NR.n_exp] = 1.0
    nd[NR.k_u] = 1e18
    return nd


@njit
def span_newton(u, tension, ds, b, nodes, o, dt, n_iter, scratch):
    """Newton iterations for the N_INTERIOR interior offsets of one span, in place.

    ``u`` (N_INTERIOR,) offsets [m] (start values in, solution out); ``tension`` [N]; ``ds`` segment length
    [m]; ``b`` track width [m].  ``nodes`` is the per-node block (``layout.NODE`` rows); the span's interior
    nodes are columns o..o+N_INTERIOR-1.  Read: delta (sinkage at the start offsets), ddu (d sinkage / d
    offset, negative: lifting the line reduces sinkage), rut, n_exp, k_eq, k_u, rigid, damp, delta_prev
    (sinkage of the previous step, for the damping rate; dt <= 0: no damping), w_span (fraction of the node's
    length that carries pressure).  Written: p (pressure at the returned offsets), yld (1.0 where the soil
    yields).  ``scratch`` (>= 5 N_INTERIOR,) work space.  Returns the residual max-norm [N].
    """
    n = N_INTERIOR
    u0 = scratch[0:n]
    for i in range(n):
        u0[i] = u[i]
    kt = tension / ds
    r = scratch[n:2 * n]
    dg = scratch[2 * n:3 * n]
    cp = scratch[3 * n:4 * n]
    dp = scratch[4 * n:5 * n]
    res = 0.0
    for it in range(n_iter + 1):
        res = 0.0
        for i in range(n):
            c = o + i
            d = nodes[NR.delta, c] + nodes[NR.ddu, c] * (u[i] - u0[i])
            p, dpdd, yl = soil_pressure(d, nodes[NR.rut, c], nodes[NR.n_exp, c], nodes[NR.k_eq, c], nodes[NR.k_u, c],
                                        nodes[NR.rigid, c] > 0.5)
            if p > 0.0 and dt > 0.0:
                p += nodes[NR.damp, c] * (d - nodes[NR.delta_prev, c]) / dt
                dpdd += nodes[NR.damp, c] / dt
                if p < 0.0:
                    p = 0.0
                    dpdd = 0.0
            nodes[NR.p, c] = p
            nodes[NR.yld, c] = 1.0 if yl else 0.0
            left = u[i - 1] if i > 0 else 0.0
            right = u[i + 1] if i < n - 1 else 0.0
            wb = b * ds * nodes[NR.w_span, c]
            r[i] = kt * (left - 2.0 * u[i] + right) + wb * p
            dg[i] = -2.0 * kt + wb * dpdd * nodes[NR.ddu, c]
            if abs(r[i]) > res:
                res = abs(r[i])
        if it == n_iter:
            break
        # Thomas algorithm for J du = -r, J tridiagonal with diag dg and off-diagonals kt
        for i in range(n):
            cp[i] = dg[i]
            dp[i] = -r[i]
        for i in range(1, n):
            w = kt / cp[i - 1]
            cp[i] -= w * kt
            dp[i] -= w * dp[i - 1]
        dp[n - 1] /= cp[n - 1]
        for i in range(n - 2, -1, -1):
            dp[i] = (dp[i] - kt * dp[i + 1]) / cp[i]
        for i in range(n):
            step = dp[i]
            # safeguard for concave soils (n < 1, dp/dz -> inf at z -> 0): a step may lift a node at most
            # 90 % of the way out of the soil, so the iterate never jumps over the contact boundary
            c = o + i
            d = nodes[NR.delta, c] + nodes[NR.ddu, c] * (u[i] - u0[i])
            if d > 0.0 and nodes[NR.ddu, c] < 0.0 and step > 0.0:
                lim = 0.9 * d / (-nodes[NR.ddu, c])
                if step > lim:
                    step = lim
            v = u[i] + step
            u[i] = v if v > 0.0 else 0.0
    return res


@njit
def track_nodes(prm, st, s, wk, nodes, out):
    """Track geometry of side ``s`` with the offsets of the last step, and the tension from its length.

    Node positions (hull x, z) [m] into the ``x``, ``z`` rows of ``nodes`` (N_ROWS, N_NODES): the straight
    front run from the sprocket's lowest point to the first wheel vertex, the four spans through the wheel
    vertices plus their catenary offsets ``st[u]`` along the span normals, the wrap round the rear wheel;
    each node's half segment lengths into ``hf``, ``hr``.  Reads the wheel centres ``cx``, ``cz`` of the work
    buffer ``wk``; writes the span normals ``mx``, ``mz`` and segment lengths ``ds_span``.  The loop length
    (explicit: from the last step's line) against the free length gives the tension ``out[tension + s]``.
    Returns (T [N], T floored at 100 N for the catenary, sprocket bottom x, z [m], first vertex x, z [m]).
    """
    base = s * N_WHEELS
    rs = prm[PA.sprocket_r]
    sx = prm[PA.sprocket_x]
    sz = prm[PA.sprocket_z]
    Sx = sx
    Sz = sz - rs
    vx0 = wk[W.cx + base]
    vz0 = wk[W.cz + base] - prm[PA.wheel_r]
    ds_front = math.sqrt((vx0 - Sx) ** 2 + (vz0 - Sz) ** 2) / N_SEG
    for i in range(N_FRONT):
        f = i / N_SEG
        nodes[NR.x, i] = Sx + f * (vx0 - Sx)
        nodes[NR.z, i] = Sz + f * (vz0 - Sz)
        nodes[NR.hf, i] = 0.5 * ds_front if i > 0 else 0.0
        nodes[NR.hr, i] = 0.5 * ds_front if i < N_SEG else 0.0
    length = N_SEG * ds_front
    for k in range(N_SPANS):
        ax = wk[W.cx + base + k]
        az = wk[W.cz + base + k] - prm[PA.wheel_r + k]
        bx = wk[W.cx + base + k + 1]
        bz = wk[W.cz + base + k + 1] - prm[PA.wheel_r + k + 1]
        Lc = math.sqrt((bx - ax) ** 2 + (bz - az) ** 2)
        tX = (bx - ax) / Lc
        tZ = (bz - az) / Lc
        wk[W.mx + k] = tZ
        wk[W.mz + k] = -tX
        if wk[W.mz + k] < 0.0:
            wk[W.mx + k] = -wk[W.mx + k]
            wk[W.mz + k] = -wk[W.mz + k]
        ds = Lc / N_SEG
        wk[W.ds_span + k] = ds
        for i in range(N_PER_SPAN):
            nidx = N_SEG * (k + 1) + i
            uo = st[ST.u + (s * N_SPANS + k) * N_INTERIOR + i - 1] if (0 < i < N_SEG) else 0.0
            nodes[NR.x, nidx] = ax + i * ds * tX + uo * wk[W.mx + k]
            nodes[NR.z, nidx] = az + i * ds * tZ + uo * wk[W.mz + k]
            if i > 0:
                nodes[NR.hf, nidx] = 0.5 * ds
            if i < N_SEG:
                nodes[NR.hr, nidx] = 0.5 * ds
    # the wrap round the rear wheel: arc nodes at 30 and 60 deg behind its lowest point
    rear = base + N_WHEELS - 1
    c5x = wk[W.cx + rear]
    c5z = wk[W.cz + rear]
    r5 = prm[PA.wheel_r + N_WHEELS - 1]
    arc = r5 * math.pi / 6.0
    nodes[NR.hr, LAST_VERTEX] = 0.5 * arc
    for i in range(N_REAR_WRAP):
        ang = (i + 1) * math.pi / 6.0
        nodes[NR.x, LAST_VERTEX + 1 + i] = c5x - r5 * math.sin(ang)
        nodes[NR.z, LAST_VERTEX + 1 + i] = c5z - r5 * math.cos(ang)
        nodes[NR.hf, LAST_VERTEX + 1 + i] = 0.5 * arc
        nodes[NR.hr, LAST_VERTEX + 1 + i] = 0.5 * arc
    # loop length -> tension (explicit: from the last step's line)
    for a in range(N_SEG, LAST_VERTEX):
        length += math.sqrt((nodes[NR.x, a + 1] - nodes[NR.x, a]) ** 2 + (nodes[NR.z, a + 1] - nodes[NR.z, a]) ** 2)
    length += math.sqrt((sx - wk[W.cx + rear]) ** 2 + (sz - wk[W.cz + rear]) ** 2)
    stretch = length - prm[PA.track_free_len]
    T = prm[PA.k_track] * stretch if stretch > 0.0 else 0.0
    out[OT.tension + s] = T
    Tn = T if T > 100.0 else 100.0   # the catenary needs some tension to be well posed
    return T, Tn, Sx, Sz, vx0, vz0


@njit
def track_spans(st, s, Tn, b, nodes, dt, n_newton, wk):
    """Span equilibrium of side ``s``: Newton on each span's interior offsets (``span_newton``), warm-started
    from ``st[u]`` and written back there; the node positions (``x``, ``z``) and sinkages (``delta``) of
    ``nodes`` follow the offset change.  ``Tn`` tension [N], ``b`` track width [m], ``dt`` [s]."""
    u4 = wk[W.u4:W.u4 + WN.u4]
    scr = wk[W.scr:W.scr + WN.scr]
    for k in range(N_SPANS):
        o = N_SEG * (k + 1) + 1
        u_at = ST.u + (s * N_SPANS + k) * N_INTERIOR
        for i in range(N_INTERIOR):
            wk[W.u4 + i] = st[u_at + i]
            nodes[NR.w_span, o + i] = 0.5 * (nodes[NR.w_front, o + i] + nodes[NR.w_rear, o + i])
        span_newton(u4, Tn, wk[W.ds_span + k], b, nodes, o, dt, n_newton, scr)
        for i in range(N_INTERIOR):
            nidx = o + i
            du = wk[W.u4 + i] - st[u_at + i]
            st[u_at + i] = wk[W.u4 + i]
            nodes[NR.x, nidx] += du * wk[W.mx + k]
            nodes[NR.z, nidx] += du * wk[W.mz + k]
            nodes[NR.delta, nidx] += nodes[NR.ddu, nidx] * du


@njit
def track_tension_forces(prm, s, T, R, nodes, wk, Sx, Sz, vx0, vz0, ys):
    """Tension ``T`` [N] of side ``s`` on the wheels (``Fw``, world), on the hull (``Fh``, ``Th``) at the
    sprocket and at the interior nodes next to each wheel (exact momentum: every tension pair cancels), and
    the pull of the front and top runs on wheels 0 and 4 (``run_z``, excluded from their ground load).
    ``R`` (3, 3) body->world; (Sx, Sz) sprocket bottom, (vx0, vz0) first vertex [m]; ``ys`` the side's y [m]."""
    sx = prm[PA.sprocket_x]
    sz = prm[PA.sprocket_z]
    base = s * N_WHEELS
    for w in range(N_WHEELS):
        nidx = N_SEG * (w + 1)
        k = base + w
        if w == 0:
            pX = Sx
            pZ = Sz
        else:
            pX = nodes[NR.x, nidx - 1]
            pZ = nodes[NR.z, nidx - 1]
        if w == N_WHEELS - 1:
            qX = nodes[NR.x, nidx] + (sx - wk[W.cx + k])
            qZ = nodes[NR.z, nidx] + (sz - wk[W.cz + k])   # top run: parallel to the line between the centres
        else:
            qX = nodes[NR.x, nidx + 1]
            qZ = nodes[NR.z, nidx + 1]
        e1x = pX - nodes[NR.x, nidx]
        e1z = pZ - nodes[NR.z, nidx]
        l1 = math.sqrt(e1x * e1x + e1z * e1z)
        e2x = qX - nodes[NR.x, nidx]
        e2z = qZ - nodes[NR.z, nidx]
        l2 = math.sqrt(e2x * e2x + e2z * e2z)
        ex_ = T * (e1x / l1 + e2x / l2)
        ez_ = T * (e1z / l1 + e2z / l2)
        wk[W.Fw + 3 * k] += R[0, 0] * ex_ + R[0, 2] * ez_
        wk[W.Fw + 3 * k + 1] += R[1, 0] * ex_ + R[1, 2] * ez_
        wk[W.Fw + 3 * k + 2] += R[2, 0] * ex_ + R[2, 2] * ez_
        # the wheel's ground load excludes the pull of the front and top runs
        if w == 0:
            wk[W.run_z + k] = T * (R[2, 0] * e1x + R[2, 2] * e1z) / l1
        elif w == N_WHEELS - 1:
            wk[W.run_z + k] = T * (R[2, 0] * e2x + R[2, 2] * e2z) / l2
        # the interior nodes next to the wheel are pulled back toward it: the hull takes that part
        # of their balance (exact momentum: every tension pair cancels)
        if w > 0:
            add_hull_force_hull_xz(wk, R, pX, ys, pZ, -T * e1x / l1, -T * e1z / l1)
        if w < N_WHEELS - 1:
            add_hull_force_hull_xz(wk, R, qX, ys, qZ, -T * e2x / l2, -T * e2z / l2)
    # interior nodes pull on each other along their segments; those pairs cancel inside the hull sum
    # except for the segments touching a wheel (handled above).  Sprocket: front run and top run.
    e1x = vx0 - Sx
    e1z = vz0 - Sz
    l1 = math.sqrt(e1x * e1x + e1z * e1z)
    e2x = wk[W.cx + base + N_WHEELS - 1] - sx
    e2z = wk[W.cz + base + N_WHEELS - 1] - sz
    l2 = math.sqrt(e2x * e2x + e2z * e2z)
    add_hull_force_hull_xz(wk, R, sx, ys, sz, T * (e1x / l1 + e2x / l2), T * (e1z / l1 + e2z / l2))
