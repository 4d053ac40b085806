"""The discretised catenary of one span between two road wheels (Garber & Wong's ODE ``T z'' = q`` in the
real-time model's discrete form).

The span's pressure is lumped into 6 point forces at x_i = i L / 5 (i = 0..5; the end forces belong to the
wheels).  Between them the track is a straight line under the mean tension T: integrating ``T z'' = -sum F_i
delta(x - x_i)`` twice gives a piecewise-linear line whose slope jumps by -F_i / T at each interior point;
the two integration constants follow from the line passing through both wheel vertices (u_0 = u_5 = 0).
The interior forces depend on the line itself (the sinkage at x_i), so the four offsets u_i along the
chord normal solve the nonlinear equilibrium

    T (u_{i+1} - 2 u_i + u_{i-1}) / ds + F_i(u_i) = 0,   F_i = b ds p(delta_i(u_i)),   i = 1..4,

by a safeguarded Newton with line search on the tridiagonal Jacobian, to a stated tolerance every substep
(u >= 0: a weightless track under tension cannot sag below its chord).  The simulator warm-starts from the
previous step's offsets.
"""
import math

import numpy as np

from tracked_env.jit import njit
from tracked_env.params import PA
from tracked_env.sim.hull_frame import add_hull_force_hull_xz
from tracked_env.sim.layout import (LAST_VERTEX, NODE, NR, N_FRONT, N_INTERIOR, N_NODES, N_PER_SPAN, N_REAR_WRAP,
                                    N_SEG, N_SPANS, N_WHEELS, OT, ST, W, WN)
from tracked_env.sim.soil import damped_pressure, soil_pressure

N_ROWS = NODE.size
U_FREE = 1e9          # [m] u_max of a node no wheel can touch


def node_block(n_nodes: int = 4) -> np.ndarray:
    """An empty per-node block (for tests and references): unit weights, no damping, no rut."""
    nd = np.zeros((N_ROWS, n_nodes))
    nd[NR.w_span] = 1.0
    nd[NR.n_exp] = 1.0
    nd[NR.k_u] = 1e18
    nd[NR.u_max] = U_FREE
    nd[NR.clip] = 0.0
    return nd


N_LINE_SEARCH = 40    # regula falsi steps of the line search at most
ETA_LS = 0.1          # accept a step where the energy's slope has fallen to this fraction of its start


G_LO = 0.5 - 0.5 / math.sqrt(3.0)   # 2-point Gauss abscissae on [0, 1]
G_HI = 0.5 + 0.5 / math.sqrt(3.0)


@njit
def _half_pressure(d, de, rut, n_exp, keq, ku, rigid, lut=False):
    """Mean elastic-plastic pressure over a half segment whose sinkage runs linearly from ``de`` (at a
    wheel's patch edge) to ``d`` (at the node), 2-point Gauss: (mean p [Pa], d mean / d d [Pa/m])."""
    p1, dp1, _y1 = soil_pressure(de + (d - de) * G_LO, rut, n_exp, keq, ku, rigid, lut)
    p2, dp2, _y2 = soil_pressure(de + (d - de) * G_HI, rut, n_exp, keq, ku, rigid, lut)
    return 0.5 * (p1 + p2), 0.5 * (dp1 * G_LO + dp2 * G_HI)


@njit
def _span_eval(u, u0, kt, ds, b, nodes, o, inv_dt, r, dg, lut, reuse=False):
    """Residual ``r`` and Jacobian diagonal ``dg`` of one span at the offsets ``u`` (pressure rows of
    ``nodes`` written for these offsets).  A node's lumped force is b ds w_span p, w_span ds its bearing length
    w_front hf + w_rear hr; p the pressure at the node's sinkage, except that for a half that starts at a
    wheel's patch edge (``clip``) the track runs from the edge (sinkage ``d_edge_f`` / ``d_edge_r``) to the
    node and the half's mean pressure over that line is taken, weighted with the other half by their
    bearing lengths (an assumption: the tension term keeps the straight vertex-to-node segment); damping
    (``soil.damped_pressure``) on that elastic-plastic pressure.  ``lut``: Bekker's power from the lookup
    table (``sim.lut``).  ``reuse``: a node still at its start offset (u = u0) takes the elastic-plastic
    pressure ``ps`` and ``yld`` the contact phase left in ``nodes`` at that very sinkage (``node_soil``: the
    same ``soil_pressure`` of the same arguments, so the same bits) instead of evaluating the power again."""
    n = N_INTERIOR
    for i in range(n):
        c = o + i
        d = nodes[NR.delta, c] + nodes[NR.ddu, c] * (u[i] - u0[i])
        rut = nodes[NR.rut, c]
        n_exp = nodes[NR.n_exp, c]
        keq = nodes[NR.k_eq, c]
        ku = nodes[NR.k_u, c]
        rigid = nodes[NR.rigid, c] > 0.5
        if reuse and u[i] == u0[i]:
            # soil_pressure's value at this sinkage, from the contact phase; its slope from its branch
            ps = nodes[NR.ps, c]
            yl = nodes[NR.yld, c] > 0.5
            if rigid:
                dps = keq if d > 0.0 else 0.0
            elif d <= rut:
                dps = 0.0
            elif yl:
                dps = n_exp * ps / d
            else:
                dps = ku
        else:
            ps, dps, yl = soil_pressure(d, rut, n_exp, keq, ku, rigid, lut)
        lf = nodes[NR.w_front, c] * nodes[NR.hf, c]
        lr = nodes[NR.w_rear, c] * nodes[NR.hr, c]
        pf = ps
        dpf = dps
        pr = ps
        dpr = dps
        cl = nodes[NR.clip, c]
        if cl == 1.0 or cl == 3.0:
            pf, dpf = _half_pressure(d, nodes[NR.d_edge_f, c], rut, n_exp, keq, ku, rigid, lut)
        if cl >= 2.0:
            pr, dpr = _half_pressure(d, nodes[NR.d_edge_r, c], rut, n_exp, keq, ku, rigid, lut)
        lb = lf + lr
        if lb > 0.0:
            pl = (lf * pf + lr * pr) / lb
            dpl = (lf * dpf + lr * dpr) / lb
        else:
            pl = ps
            dpl = dps
        damp = nodes[NR.damp, c] if inv_dt > 0.0 else 0.0
        # the elastic rate from the node's own (point) pressure, as every node stores it for the next substep
        p, dpdd = damped_pressure(pl, dpl, damp, (ps - nodes[NR.ps_prev, c]) / ku * inv_dt, dps / ku * inv_dt)
        nodes[NR.p, c] = p
        nodes[NR.ps, c] = ps
        nodes[NR.pl, c] = pl
        nodes[NR.yld, c] = 1.0 if yl else 0.0
        left = u[i - 1] if i > 0 else 0.0
        right = u[i + 1] if i < n - 1 else 0.0
        wb = b * ds * nodes[NR.w_span, c]
        ri = kt * (left - 2.0 * u[i] + right) + wb * p
        r[i] = ri
        dg[i] = -2.0 * kt + wb * dpdd * nodes[NR.ddu, c]


@njit
def span_newton(u, tension, ds, b, nodes, o, dt, tol, max_iter, scratch, lut=False, reuse=False):
    """Equilibrium of one span's N_INTERIOR interior offsets, solved to tolerance, in place.

    ``u`` (N_INTERIOR,) offsets [m] (warm start in, solution out); ``tension`` [N]; ``ds`` segment length [m];
    ``b`` track width [m].  ``nodes`` is the per-node block (``layout.NODE`` rows); the span's interior nodes
    are columns o..o+N_INTERIOR-1.  Read: delta (sinkage at the start offsets), ddu (d sinkage / d offset,
    negative: lifting the line reduces sinkage), rut, n_exp, k_eq, k_u, rigid, damp, ps_prev (elastic-plastic
    pressure of the same piece of belt a step before, for the implicit elastic damping rate; dt <= 0: no
    damping), w_span (fraction of the
    node's length that carries pressure), hf, hr, w_front, w_rear, d_edge_f, d_edge_r (a half a wheel's patch
    clips), u_max (the wheels' contact patches: a node under a wheel's shoe or
    arc cannot rise above it).  Written: p, ps, pl, yld at the returned offsets.

    The residual r_i = T/ds (u_{i-1} - 2 u_i + u_{i+1}) + b ds w_span p_i is the negative gradient of a
    convex energy (the pressure law is nondecreasing in the sinkage) and the bounds u_i <= u_max_i are convex,
    so the solution is unique.  Projected Newton: nodes on their bound that the residual pushes against it
    are held (their reaction r_i > 0 goes to the wheel), the others take the Newton step of the tridiagonal
    system (semismooth: out of contact dp/d delta = 0), cut at the first bound it reaches; then a line search
    on the energy along the step (its slope is -du . r, so no energy integral is needed).  Stops when the
    projected residual (|r_i|, or -r_i on a bound) is <= ``tol`` [N] or after ``max_iter`` iterations.
    ``scratch`` (>= 8 N_INTERIOR,); ``lut``: Bekker's power from the lookup table (``sim.lut``); ``reuse``:
    the first evaluation takes the pressures ``ps``, ``yld`` of ``nodes`` where the offsets did not move
    (``nodes`` as ``node_soil`` left them: ``track_spans``; ``_span_eval``).  Returns
    (projected residual max [N], iterations); the residuals of the
    returned offsets stay in ``scratch[N_INTERIOR:2 N_INTERIOR]``.
    """
    n = N_INTERIOR
    u0 = scratch[0:n]
    r = scratch[n:2 * n]
    dg = scratch[2 * n:3 * n]
    cp = scratch[3 * n:4 * n]
    du = scratch[4 * n:5 * n]
    ub = scratch[5 * n:6 * n]
    act = scratch[6 * n:7 * n]
    for i in range(n):
        u0[i] = u[i]
        um = nodes[NR.u_max, o + i]
        if u[i] > um:
            u[i] = um
    kt = tension / ds
    inv_dt = 1.0 / dt if dt > 0.0 else 0.0
    _span_eval(u, u0, kt, ds, b, nodes, o, inv_dt, r, dg, lut, reuse)
    res = _projected_residual(u, r, nodes, o, act)
    it = 0
    while res > tol and it < max_iter:
        it += 1
        # Newton on the free nodes (held ones: du = 0); a node on its bound that the step would lift is held
        # too and the step solved again
        lmax = 0.0
        for _a in range(n):
            _reduced_newton(r, dg, kt, act, cp, du)
            blocked = False
            for i in range(n):
                if act[i] < 0.5 and du[i] > 0.0 and u[i] >= nodes[NR.u_max, o + i]:
                    act[i] = 1.0
                    blocked = True
            if not blocked:
                break
        # the step ends where the first free node reaches its bound
        lmax = 1.0
        for i in range(n):
            ub[i] = u[i]
            if du[i] > 0.0:
                room = nodes[NR.u_max, o + i] - u[i]
                if room < lmax * du[i]:
                    lmax = room / du[i]
        # line search on the convex energy E (r = -grad E): phi(lam) = E(u + lam du) is convex and C1, so
        # its slope g(lam) = -du . r(u + lam du) is continuous and nondecreasing; g(0) < 0 for the Newton
        # direction.  Take the whole step if g(lmax) <= 0, else the root of g by regula falsi (Illinois)
        # until |g| <= ETA_LS |g(0)|.  Unlike a backtracking on |r|, this needs no smoothness at contact
        # changes.
        g0 = 0.0
        for i in range(n):
            g0 -= du[i] * r[i]
        if not (g0 < 0.0 and lmax > 0.0):
            break                 # no descent left (round-off): flagged by the caller if above tol
        lo = 0.0
        glo = g0
        hi = lmax
        ghi = 0.0
        lam = lmax
        side = 0
        for _ls in range(N_LINE_SEARCH + 1):
            for i in range(n):
                v = ub[i] + lam * du[i]
                um = nodes[NR.u_max, o + i]
                u[i] = v if v < um else um
            _span_eval(u, u0, kt, ds, b, nodes, o, inv_dt, r, dg, lut)
            g = 0.0
            for i in range(n):
                g -= du[i] * r[i]
            if (lam == lmax and g <= 0.0) or abs(g) <= ETA_LS * (-g0):
                break
            if _ls == N_LINE_SEARCH:
                # not bracketed closely enough: fall back to the largest step known to lower the energy
                # (g <= 0 on [0, lo] since g is nondecreasing); none: no progress, flagged by the caller
                for i in range(n):
                    u[i] = ub[i] + lo * du[i]
                _span_eval(u, u0, kt, ds, b, nodes, o, inv_dt, r, dg, lut)
                break
            if g > 0.0:
                hi = lam
                ghi = g
                if side == 1:
                    glo *= 0.5
                side = 1
            else:
                lo = lam
                glo = g
                if side == -1:
                    ghi *= 0.5
                side = -1
            lam = (lo * ghi - hi * glo) / (ghi - glo)
        res = _projected_residual(u, r, nodes, o, act)
    return res, it


@njit
def _reduced_newton(r, dg, kt, act, cp, du):
    """Solve J du = -r on the free nodes (``act`` < 0.5) with du = 0 on the held ones: tridiagonal J with
    diagonal ``dg`` and off-diagonals ``kt`` between free neighbours (Thomas algorithm)."""
    n = N_INTERIOR
    for i in range(n):
        if act[i] > 0.5:
            cp[i] = 1.0
            du[i] = 0.0
        else:
            cp[i] = dg[i]
            du[i] = -r[i]
    for i in range(1, n):
        if act[i] < 0.5 and act[i - 1] < 0.5:
            w = kt / cp[i - 1]
            cp[i] -= w * kt
            du[i] -= w * du[i - 1]
    du[n - 1] /= cp[n - 1]
    for i in range(n - 2, -1, -1):
        if act[i] < 0.5 and act[i + 1] < 0.5:
            du[i] = (du[i] - kt * du[i + 1]) / cp[i]
        else:
            du[i] = du[i] / cp[i]


@njit
def _projected_residual(u, r, nodes, o, act):
    """Largest residual of the bound-constrained equilibrium: |r_i| of a free node, -r_i of a node on its
    bound (held there while r_i > 0, the soil and tension pressing it against the wheel); ``act`` (1.0 held)."""
    res = 0.0
    for i in range(N_INTERIOR):
        if u[i] >= nodes[NR.u_max, o + i] and r[i] > 0.0:
            act[i] = 1.0
        else:
            act[i] = 0.0
            if abs(r[i]) > res:
                res = abs(r[i])
    return res


@njit
def _bear(lo, hi, a_edge, b_edge):
    """Length [m] of the part [lo, hi] of a run (distances along it) outside the wheels' patches, which
    cover the run up to ``a_edge`` and from ``b_edge`` on."""
    top = hi if hi < b_edge else b_edge
    bot = lo if lo > a_edge else a_edge
    return top - bot if top > bot else 0.0


@njit
def _under_wheel(px, pz, mx, mz, cx, cz, r, on_shoe):
    """Largest offset u along the span normal (mx, mz) from the chord point (px, pz) below the wheel of
    centre (cx, cz) and radius r [m, hull frame]: the lower intersection of the normal line with the circle
    (U_FREE if it misses); on the wheel's shoe (``on_shoe``) at most the chord (0)."""
    dx = px - cx
    dz = pz - cz
    dm = dx * mx + dz * mz
    disc = dm * dm - (dx * dx + dz * dz) + r * r
    if disc < 0.0:
        return 0.0 if on_shoe else U_FREE
    u = -dm - math.sqrt(disc)
    if on_shoe and u > 0.0:
        return 0.0
    return u


@njit
def track_nodes(prm, st, s, wk, nodes, out, inv_dt):
    """Track geometry of side ``s`` with the offsets of the last step, and the tension from its length.

    Node positions (hull x, z) [m] into the ``x``, ``z`` rows of ``nodes`` (N_ROWS, N_NODES): the straight
    front run from the sprocket's lowest point to the first wheel vertex, the four spans through the wheel
    vertices plus their catenary offsets ``st[u]`` along the span normals, the wrap round the rear wheel;
    each node's half segment lengths into ``hf``, ``hr``.  Reads the wheel centres ``cx``, ``cz`` of the work
    buffer ``wk``; writes the span normals ``mx``, ``mz`` and segment lengths ``ds_span``.  The loop length
    (explicit: from the last step's line) against the free length gives the tension ``out[tension + s]``, with
    the recoil damper on its rate (``inv_dt`` = 1 / dt [1/s]; ``st[loop_len]`` keeps the length).
    Returns (T [N], T floored at 100 N for the catenary, sprocket bottom x, z [m], first vertex x, z [m]).
    """
    base = s * N_WHEELS
    rs = prm[PA.sprocket_r]
    sx = prm[PA.sprocket_x]
    sz = prm[PA.sprocket_z]
    for i in range(N_NODES):
        nodes[NR.fl, i] = 0.0      # the shear along the belt (``contact.node_forces`` writes where it acts)
    Sx = sx
    Sz = sz - rs
    vx0 = wk[W.cx + base]
    vz0 = wk[W.cz + base] - prm[PA.wheel_r]
    hp = prm[PA.shoe_half]
    ds_front = math.sqrt((vx0 - Sx) ** 2 + (vz0 - Sz) ** 2) / N_SEG
    hpf = hp if hp < 0.5 * N_SEG * ds_front else 0.5 * N_SEG * ds_front
    for i in range(N_FRONT):
        f = i / N_SEG
        nodes[NR.x, i] = Sx + f * (vx0 - Sx)
        nodes[NR.z, i] = Sz + f * (vz0 - Sz)
        # each node bears its half segments, less what the first wheel's patch (its flat shoe) covers
        xf = i * ds_front
        nodes[NR.hf, i] = _bear(xf - 0.5 * ds_front, xf, 0.0, N_SEG * ds_front - hpf) if i > 0 else 0.0
        nodes[NR.hr, i] = _bear(xf, xf + 0.5 * ds_front, 0.0, N_SEG * ds_front - hpf) if i < N_SEG else 0.0
    nodes[NR.hf, N_SEG] = max(hpf, 0.5 * ds_front)
    length = N_SEG * ds_front
    chords = length       # the loop without the catenary offsets: its rate is the wheels' motion only
    for k in range(N_SPANS):
        ax = wk[W.cx + base + k]
        az = wk[W.cz + base + k] - prm[PA.wheel_r + k]
        bx = wk[W.cx + base + k + 1]
        bz = wk[W.cz + base + k + 1] - prm[PA.wheel_r + k + 1]
        Lc = math.sqrt((bx - ax) ** 2 + (bz - az) ** 2)
        chords += Lc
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
            if 0 < i < N_SEG:
                # the contact patches of the two wheels: a node cannot rise into a wheel (its arc) nor, within
                # half a shoe pitch of the vertex, above the vertex line (the flat shoe)
                px = ax + i * ds * tX
                pz = az + i * ds * tZ
                ua = _under_wheel(px, pz, wk[W.mx + k], wk[W.mz + k], wk[W.cx + base + k], wk[W.cz + base + k],
                                  prm[PA.wheel_r + k], i * ds <= prm[PA.shoe_half])
                ubb = _under_wheel(px, pz, wk[W.mx + k], wk[W.mz + k], wk[W.cx + base + k + 1],
                                   wk[W.cz + base + k + 1], prm[PA.wheel_r + k + 1], Lc - i * ds <= prm[PA.shoe_half])
                nodes[NR.u_max, nidx] = ua if ua < ubb else ubb
                nodes[NR.u_owner, nidx] = 0.0 if ua < ubb else 1.0
            # bearing half lengths: a wheel's patch is its flat shoe, half a pitch either side of the vertex
            # whatever the node spacing; the nodes it covers bear only what lies outside it
            hpk = hp if hp < 0.5 * Lc else 0.5 * Lc
            if i == 0:
                nodes[NR.hr, nidx] = max(hpk, 0.5 * ds)
            elif i == N_SEG:
                nodes[NR.hf, nidx] = max(hpk, 0.5 * ds)
            else:
                nodes[NR.hf, nidx] = _bear((i - 0.5) * ds, i * ds, hpk, Lc - hpk)
                nodes[NR.hr, nidx] = _bear(i * ds, (i + 0.5) * ds, hpk, Lc - hpk)
                # a half that starts at a patch edge (the node outside that patch, its half reaching into it)
                cl = 0.0
                if (i - 0.5) * ds < hpk < i * ds:
                    cl += 1.0
                if (N_SEG - i - 0.5) * ds < hpk < (N_SEG - i) * ds:
                    cl += 2.0
                nodes[NR.clip, nidx] = cl
    # the wrap round the rear wheel: arc nodes at 30 and 60 deg behind its lowest point
    rear = base + N_WHEELS - 1
    c5x = wk[W.cx + rear]
    c5z = wk[W.cz + rear]
    r5 = prm[PA.wheel_r + N_WHEELS - 1]
    arc = r5 * math.pi / 6.0
    hpr = hp if hp < arc else arc
    nodes[NR.hr, LAST_VERTEX] = max(hpr, 0.5 * arc)
    for i in range(N_REAR_WRAP):
        ang = (i + 1) * math.pi / 6.0
        nodes[NR.x, LAST_VERTEX + 1 + i] = c5x - r5 * math.sin(ang)
        nodes[NR.z, LAST_VERTEX + 1 + i] = c5z - r5 * math.cos(ang)
        nodes[NR.hf, LAST_VERTEX + 1 + i] = _bear((i + 0.5) * arc, (i + 1) * arc, hpr, U_FREE)
        nodes[NR.hr, LAST_VERTEX + 1 + i] = 0.5 * arc
    # loop length -> tension (explicit: from the last step's line)
    for a in range(N_SEG, LAST_VERTEX):
        length += math.sqrt((nodes[NR.x, a + 1] - nodes[NR.x, a]) ** 2 + (nodes[NR.z, a + 1] - nodes[NR.z, a]) ** 2)
    length += math.sqrt((sx - wk[W.cx + rear]) ** 2 + (sz - wk[W.cz + rear]) ** 2)
    stretch = length - prm[PA.track_free_len]
    T = prm[PA.k_track] * stretch if stretch > 0.0 else 0.0
    # the adjuster's recoil spring is damped, on the rate of the loop's kinematic length (chords between the
    # wheel vertices, front and top runs: the wheels' motion; the catenary offsets are quasi-static, re-solved
    # every substep from the tension, and a damper on their rate would feed the tension back on itself); none
    # before a first length is known
    chords += math.sqrt((sx - wk[W.cx + rear]) ** 2 + (sz - wk[W.cz + rear]) ** 2)
    prev = st[ST.loop_len + s]
    if T > 0.0 and prev > 0.0:
        T += prm[PA.c_recoil] * (chords - prev) * inv_dt
        if T < 0.0:
            T = 0.0
    st[ST.loop_len + s] = chords
    out[OT.tension + s] = T
    Tn = T if T > 100.0 else 100.0   # the catenary needs some tension to be well posed
    return T, Tn, Sx, Sz, vx0, vz0


@njit
def track_spans(st, s, Tn, b, nodes, dt, tol, max_iter, wk, out, R, ys, lut=False, reuse=False):
    """Span equilibrium of side ``s``: each span's interior offsets solved to ``tol`` [N] within
    ``max_iter`` iterations (``span_newton``), warm-started from ``st[u]`` and written back there; the node
    positions (``x``, ``z``) and sinkages (``delta``) of ``nodes`` follow the offset change.  ``Tn`` tension
    [N], ``b`` track width [m], ``dt`` [s].  A node held by a wheel's patch (``u_max``) passes its reaction
    (the residual pressing it against the wheel, along the span normal) from the hull to that wheel (``Fw``,
    world; ``R`` body->world, ``ys`` the side's y [m]).  The largest residual goes to ``out[span_residual]``
    (max over the call), the iterations to ``out[span_iters]``, misses to ``out[span_unconverged]``.
    ``lut``: Bekker's power from the lookup table (``sim.lut``); ``reuse``: the first evaluation of each
    span takes ``node_soil``'s pressures at the warm start (``span_newton``; the same result as False, with
    fewer powers; only for a block as ``node_soil`` left it: the substep passes True).  Returns the number of
    spans that missed the tolerance."""
    u4 = wk[W.u4:W.u4 + WN.u4]
    scr = wk[W.scr:W.scr + WN.scr]
    missed = 0
    for k in range(N_SPANS):
        o = N_SEG * (k + 1) + 1
        u_at = ST.u + (s * N_SPANS + k) * N_INTERIOR
        for i in range(N_INTERIOR):
            wk[W.u4 + i] = st[u_at + i]
        # sinkage at the edges of the two wheels' patches (the flat shoe along the chord from the vertex): the
        # chord's sinkage interpolated between the vertex and the node, for a node whose half the patch clips
        ds = wk[W.ds_span + k]
        dva = nodes[NR.delta, o - 1]
        dvb = nodes[NR.delta, o + N_INTERIOR]
        for i in range(N_INTERIOR):
            c = o + i
            d_chord = nodes[NR.delta, c] - nodes[NR.ddu, c] * st[u_at + i]
            sa = (i + 1) * ds
            sb = (N_SEG - 1 - i) * ds
            nodes[NR.d_edge_f, c] = dva + (d_chord - dva) * (sa - nodes[NR.hf, c]) / sa
            nodes[NR.d_edge_r, c] = dvb + (d_chord - dvb) * (sb - nodes[NR.hr, c]) / sb
            # the node's lumped force: its pressure on the bearing parts of its half segments
            nodes[NR.w_span, c] = (nodes[NR.w_front, c] * nodes[NR.hf, c]
                                   + nodes[NR.w_rear, c] * nodes[NR.hr, c]) / ds
        # the span's mean tension: the loop's mean plus the ground shear's gradient of the last substep
        Tk = Tn + st[ST.span_dT + s * N_SPANS + k]
        # the first evaluation reuses node_soil's pressures at the warm start (the same bits)
        res, its = span_newton(u4, Tk if Tk > 100.0 else 100.0, wk[W.ds_span + k], b, nodes, o, dt, tol, max_iter,
                               scr, lut, reuse)
        out[OT.span_iters] += its
        if res > out[OT.span_residual]:
            out[OT.span_residual] = res
        if not res <= tol:
            missed += 1
            out[OT.span_unconverged] += 1.0
        mx = wk[W.mx + k]
        mz = wk[W.mz + k]
        for i in range(N_INTERIOR):
            nidx = o + i
            du = wk[W.u4 + i] - st[u_at + i]
            st[u_at + i] = wk[W.u4 + i]
            nodes[NR.x, nidx] += du * mx
            nodes[NR.z, nidx] += du * mz
            nodes[NR.delta, nidx] += nodes[NR.ddu, nidx] * du
            react = scr[N_INTERIOR + i]
            if react > 0.0 and wk[W.u4 + i] >= nodes[NR.u_max, nidx]:
                # held by the wheel whose patch bounds it: that wheel, not the hull, takes the reaction
                w = s * N_WHEELS + k + (1 if nodes[NR.u_owner, nidx] > 0.5 else 0)
                fx = react * mx
                fz = react * mz
                wk[W.Fw + 3 * w] += R[0, 0] * fx + R[0, 2] * fz
                wk[W.Fw + 3 * w + 1] += R[1, 0] * fx + R[1, 2] * fz
                wk[W.Fw + 3 * w + 2] += R[2, 0] * fx + R[2, 2] * fz
                add_hull_force_hull_xz(wk, R, nodes[NR.x, nidx], ys, nodes[NR.z, nidx], -fx, -fz)
    return missed


@njit
def track_tension_forces(prm, st, s, T, R, nodes, wk, out, Sx, Sz, vx0, vz0, ys):
    """The track tension of side ``s`` on the wheels (``Fw``, world), on the hull (``Fh``, ``Th``) at the
    sprocket and at the interior nodes next to each wheel, and the pull of the front and top runs on wheels
    0 and 4 (``run_z``, excluded from their ground load).

    The tension is not uniform: the ground's shear along the belt (``nodes[fl]``, written by
    ``contact.node_forces``) changes it from node to node (each node's balance along the belt).  Driving
    forward, the ground pushes the bottom run forward, so the tension rises from the front run (the slack
    side) along the bottom run to the rear wheel and the top run: the run that feeds the front sprocket is
    the tight side (as in a chain drive; the known drawback of front-sprocket drive, whose whole top run and
    rear wrap are under the tractive effort, where a rear sprocket tightens only the short run from the
    ground to it).  Braking, the front run is the tight one.  The loop's elastic length fixes the mean: ``T`` [N] (from ``track_nodes``) is
    the length-weighted mean tension of the front, bottom and top runs; the top run's tension follows, and
    every segment's (``nodes[tseg]``); where that would leave a segment pushing, the slack side is at 0 and
    the tight side carries the shear (a belt cannot push; its slack sags).  Each segment pulls its two end
    bodies (exact momentum: every pair cancels), so the sprocket takes the front and top runs' pulls at its
    centre and the drive torque is balanced by their difference on the rotor (``driver.drive``).  Each
    span's mean tension less ``T`` goes to ``st[span_dT]`` for the next substep's catenary, the two runs'
    tensions to ``out[tension_runs]``.
    ``R`` (3, 3) body->world; (Sx, Sz) sprocket bottom, (vx0, vz0) first vertex [m]; ``ys`` the side's y [m]."""
    sx = prm[PA.sprocket_x]
    sz = prm[PA.sprocket_z]
    base = s * N_WHEELS
    rear = base + N_WHEELS - 1
    tight = prm[PA.tight]
    # tension relative to the top run's, from the rear forward: a node's balance along the belt, T_behind -
    # T_ahead + fl = 0 (fl + rearward on the belt), so the segment ahead carries the one behind plus fl
    rel = 0.0
    acc = 0.0
    rel_min = 0.0
    l_front = math.sqrt((vx0 - Sx) ** 2 + (vz0 - Sz) ** 2) / N_SEG
    for j in range(N_NODES - 1, -1, -1):
        nodes[NR.tseg, j] = rel
        if j < LAST_VERTEX:
            if j < N_SEG:
                acc += rel * l_front
            else:
                acc += rel * math.sqrt((nodes[NR.x, j + 1] - nodes[NR.x, j]) ** 2
                                       + (nodes[NR.z, j + 1] - nodes[NR.z, j]) ** 2)
        rel += tight * nodes[NR.fl, j]
        if rel < rel_min:
            rel_min = rel
    rel_spr = rel                    # the front run's tension where it enters the sprocket
    length = N_SEG * l_front + math.sqrt((sx - wk[W.cx + rear]) ** 2 + (sz - wk[W.cz + rear]) ** 2)
    for a in range(N_SEG, LAST_VERTEX):
        length += math.sqrt((nodes[NR.x, a + 1] - nodes[NR.x, a]) ** 2 + (nodes[NR.z, a + 1] - nodes[NR.z, a]) ** 2)
    t_top = T - acc / length
    if t_top + rel_min < 0.0:
        # the slack side would push: it goes slack (its sag takes the loop's excess length) and the tight side
        # still carries the whole shear, so the belt's torque on the sprocket stays the tension difference
        t_top = -rel_min
    for j in range(N_NODES):
        nodes[NR.tseg, j] += t_top
    t_spr = t_top + rel_spr
    out[OT.tension_runs + 2 * s] = t_spr
    out[OT.tension_runs + 2 * s + 1] = t_top
    for k in range(N_SPANS):
        m = 0.0
        for j in range(N_SEG * (k + 1), N_SEG * (k + 2)):
            m += nodes[NR.tseg, j]
        st[ST.span_dT + s * N_SPANS + k] = m / N_SEG - T
    for w in range(N_WHEELS):
        nidx = N_SEG * (w + 1)
        k = base + w
        if w == 0:
            pX = Sx
            pZ = Sz
        else:
            pX = nodes[NR.x, nidx - 1]
            pZ = nodes[NR.z, nidx - 1]
        t_in = nodes[NR.tseg, nidx - 1]
        if w == N_WHEELS - 1:
            qX = nodes[NR.x, nidx] + (sx - wk[W.cx + k])
            qZ = nodes[NR.z, nidx] + (sz - wk[W.cz + k])   # top run: parallel to the line between the centres
            t_out = t_top
        else:
            qX = nodes[NR.x, nidx + 1]
            qZ = nodes[NR.z, nidx + 1]
            t_out = nodes[NR.tseg, nidx]
        e1x = pX - nodes[NR.x, nidx]
        e1z = pZ - nodes[NR.z, nidx]
        l1 = math.sqrt(e1x * e1x + e1z * e1z)
        e2x = qX - nodes[NR.x, nidx]
        e2z = qZ - nodes[NR.z, nidx]
        l2 = math.sqrt(e2x * e2x + e2z * e2z)
        ex_ = t_in * e1x / l1 + t_out * e2x / l2
        ez_ = t_in * e1z / l1 + t_out * e2z / l2
        wk[W.Fw + 3 * k] += R[0, 0] * ex_ + R[0, 2] * ez_
        wk[W.Fw + 3 * k + 1] += R[1, 0] * ex_ + R[1, 2] * ez_
        wk[W.Fw + 3 * k + 2] += R[2, 0] * ex_ + R[2, 2] * ez_
        # the wheel's ground load excludes the pull of the front and top runs
        if w == 0:
            wk[W.run_z + k] = t_in * (R[2, 0] * e1x + R[2, 2] * e1z) / l1
        elif w == N_WHEELS - 1:
            wk[W.run_z + k] = t_out * (R[2, 0] * e2x + R[2, 2] * e2z) / l2
        # the interior nodes next to the wheel are pulled back toward it: the hull takes that part
        # of their balance (exact momentum: every tension pair cancels)
        if w > 0:
            add_hull_force_hull_xz(wk, R, pX, ys, pZ, -t_in * e1x / l1, -t_in * e1z / l1)
        if w < N_WHEELS - 1:
            add_hull_force_hull_xz(wk, R, qX, ys, qZ, -t_out * e2x / l2, -t_out * e2z / l2)
    # interior nodes pull on each other along their segments; those pairs cancel inside the hull sum
    # except for the segments touching a wheel (handled above).  Sprocket: the front run (its tension where
    # it enters the sprocket: the front run's own shear is in it) and the top run, at the centre; their
    # difference times the radius is the belt's torque on the rotor (``driver.drive``).
    e1x = vx0 - Sx
    e1z = vz0 - Sz
    l1 = math.sqrt(e1x * e1x + e1z * e1z)
    e2x = wk[W.cx + rear] - sx
    e2z = wk[W.cz + rear] - sz
    l2 = math.sqrt(e2x * e2x + e2z * e2z)
    add_hull_force_hull_xz(wk, R, sx, ys, sz, t_spr * e1x / l1 + t_top * e2x / l2, t_spr * e1z / l1 + t_top * e2z / l2)
