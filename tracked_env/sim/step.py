"""The substep of one vehicle and the batched step over many (``prange`` over vehicles).

One substep (semi-implicit Euler, default dt = 1 ms):

1. kinematics: hull pose, wheel centres from the arm angles (circle about the pivot) and the tensioner
   travel, wheel vertices (lowest points), the sprocket's lowest point;
2. track tension from the loop length (near-inextensible band) against its free length;
3. per side: the catenary spans (``track.span_newton``, warm-started), the straight front run, soil
   pressure at all 26 nodes (Bekker virgin curve / stiff reload line on the multi-pass state), shear from
   the transported shear displacement (Janosi-Hanamoto), multi-pass update where the soil yields;
4. forces on wheels (own sinkage force + tension of both neighbouring runs) and on the hull (shear at the
   nodes, residuals, sprocket tension and drive reaction, gravity);
5. suspension (torsion bars, dampers, stops, actuators with first-order lag), tensioner, drive (PI
   drivers, engine map, prescribed or free sprockets), optional dynamometer;
6. the coupled hull + 10 wheel-coordinate accelerations: the wheel equations are eliminated into a 6x6
   system for the hull (Schur complement; unsprung inertia coupled exactly);
7. integration, divergence check, outputs.
"""
import math

import numba
import numpy as np

from tracked_env.params import P_OFF
from tracked_env.sim import layout as L
from tracked_env.jit import njit, njit_inline, njit_parallel
from tracked_env.sim.soil import (bilinear, bilinear_grad, grid_cell, janosi_hanamoto, nearest_node,
                                  soil_pressure, soil_row)
from tracked_env.sim.state import tile_bilinear, tile_write_max
from tracked_env.sim.track import (COH, DAMP, DDU, DLT, DPREV, GNX, GNY, GNZ, HF, HR, KEQ, KSH, KU,
                                   N_ROWS, NEXP, NXR, NZR, PR, RIG, RUT, SOIL, TANPHI, WF, WR, WT, YLD,
                                   span_newton)

GRAVITY = 9.81

# parameter offsets as module constants (numba folds them)
P_MH = P_OFF["m_hull"]
P_IN = P_OFF["inertia"]
P_MW = P_OFF["m_wheel"]
P_B = P_OFF["b"]
P_GAUGE = P_OFF["gauge"]
P_WS = P_OFF["wheel_static"]
P_WR = P_OFF["wheel_r"]
P_PIV = P_OFF["pivot"]
P_AL = P_OFF["arm_len"]
P_A0 = P_OFF["arm_angle0"]
P_KT = P_OFF["k_tor"]
P_TP = P_OFF["tau_pre"]
P_BUMP = P_OFF["bump"]
P_REB = P_OFF["rebound"]
P_KS = P_OFF["k_stop"]
P_ES = P_OFF["e_stop"]
P_CS = P_OFF["c_stop"]
P_DON = P_OFF["damper_on"]
P_DV = P_OFF["dv"]
P_DFB = P_OFF["dfb"]
P_DFR = P_OFF["dfr"]
P_TD = P_OFF["tens_dir"]
P_KTE = P_OFF["k_tens"]
P_TPRE = P_OFF["tens_pre"]
P_CTE = P_OFF["c_tens"]
P_TTR = P_OFF["tens_travel"]
P_SPR = P_OFF["sprocket"]
P_JB = P_OFF["j_belt"]
P_KTR = P_OFF["k_track"]
P_LFREE = P_OFF["track_free_len"]
P_CTR = P_OFF["c_track"]
P_FMAX = P_OFF["f_act_max"]
P_ATAU = P_OFF["act_tau"]
P_TQ = P_OFF["tq_max"]
P_KP = P_OFF["kp"]
P_KI = P_OFF["ki"]
P_EW = P_OFF["eng_w"]
P_ET = P_OFF["eng_t"]
P_GEAR = P_OFF["gear"]
P_ETA = P_OFF["eta"]
P_SEAT = P_OFF["seat"]
P_GZ = P_OFF["ground_z"]
P_DRAG = P_OFF["drag"]
P_ISO = P_OFF["iso_sos"]

N_NODES = L.N_NODES
V_LIMIT = 100.0      # |v| [m/s] beyond which a vehicle counts as diverged
W_LIMIT = 50.0       # |omega| [rad/s]

# work vector layout: one preallocated float64 buffer per vehicle call (no allocation in the substep); the
# accumulators before W_ND are zeroed each substep, the per-node block ND after it is written before read
_WORK = (
    ("R", 9),
    ("CX", 10),
    ("CZ", 10),
    ("DX", 10),
    ("DZ", 10),
    ("DDX", 10),
    ("DDZ", 10),
    ("Q", 10),
    ("FW", 30),
    ("RUN_Z", 10),
    ("FH", 3),
    ("TH", 3),
    ("TMP3", 3),
    ("U4", 4),
    ("SINK_TOT", 2),
    ("WSUM", 2),
    ("SINK_W", 2),
    ("SINK_MAX", 2),
    ("BELT_FORCE", 2),
    ("V_BELT", 2),
    ("DS_SP", 4),
    ("MX", 4),
    ("MZ", 4),
    ("WDOT", 2),
    ("M", 36),
    ("RHS", 6),
    ("PM", 9),
    ("SK", 9),
    ("SP", 9),
    ("UV", 3),
    ("FB", 3),
    ("BB", 3),
    ("WR", 30),
    ("WU", 30),
    ("WB", 30),
    ("WG", 10),
    ("WL", 10),
    ("QDD", 10),
    ("SCR", 24),
)
_W, W_ND = L.slices(_WORK)
(W_R, W_CX, W_CZ, W_DX, W_DZ, W_DDX, W_DDZ, W_Q, W_FW, W_RUN_Z, W_FH, W_TH, W_TMP3, W_U4, W_SINK_TOT,
 W_WSUM, W_SINK_W, W_SINK_MAX, W_BELT_FORCE, W_V_BELT, W_DS_SP, W_MX, W_MZ, W_WDOT, W_M, W_RHS, W_PM,
 W_SK, W_SP, W_UV, W_FB, W_BB, W_WR, W_WU, W_WB, W_WG, W_WL, W_QDD, W_SCR) = (_W[n].start for n, _ in _WORK)
N_ND_ROWS = N_ROWS
N_WORK = W_ND + N_ND_ROWS * N_NODES
V_UNLOAD = 0.05     # [m/s] hull speed above which the downstream half of a node unloads fully


@njit_inline
def quat_to_rot(q, R):
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)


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
def _stop(e, e_rate, k, e_ref, c):
    """Progressive bump/rebound stop: ``k e (1 + (e/e_ref)^2) + c de/dt`` while compressed (e > 0), never
    pulling."""
    if e <= 0.0:
        return 0.0
    f = k * e * (1.0 + (e / e_ref) ** 2) + c * e_rate
    return f if f > 0.0 else 0.0


@njit_inline
def _to_world(R, pos, X, Y, Z, out3):
    out3[0] = pos[0] + R[0, 0] * X + R[0, 1] * Y + R[0, 2] * Z
    out3[1] = pos[1] + R[1, 0] * X + R[1, 1] * Y + R[1, 2] * Z
    out3[2] = pos[2] + R[2, 0] * X + R[2, 1] * Y + R[2, 2] * Z


@njit_inline
def _add_hull_force(Fh, Th, R, rx, ry, rz, fx, fy, fz):
    """Add a world force (fx, fy, fz) acting at the body point r to the hull force (world) and torque (body)."""
    Fh[0] += fx
    Fh[1] += fy
    Fh[2] += fz
    bx = R[0, 0] * fx + R[1, 0] * fy + R[2, 0] * fz
    by = R[0, 1] * fx + R[1, 1] * fy + R[2, 1] * fz
    bz = R[0, 2] * fx + R[1, 2] * fy + R[2, 2] * fz
    Th[0] += ry * bz - rz * by
    Th[1] += rz * bx - rx * bz
    Th[2] += rx * by - ry * bx


@njit_inline
def _write_rut(tmap, trut, tpmax, tcount, gv, x, y, eyx, eyy, half_width, delta, p):
    """Multi-pass update across the track width: the rut deepens to delta (never rises), the pressure record
    to p.  False when the state pool is full (the write is dropped)."""
    cell = gv[2]
    nx = int(gv[3])
    ny = int(gv[4])
    nb = int(half_width / cell)
    ok = True
    for m in range(-nb, nb + 1):
        xx = x + m * cell * eyx
        yy = y + m * cell * eyy
        ii = int(math.floor((xx - gv[0]) / cell + 0.5))
        jj = int(math.floor((yy - gv[1]) / cell + 0.5))
        if ii >= 0 and ii < nx and jj >= 0 and jj < ny:
            if not tile_write_max(tmap, trut, tpmax, tcount, ii, jj, delta, p):
                ok = False
    return ok


@njit
def vehicle_substeps(prm, st, cmd, dt, n_sub, elev, soil_index, soil_scale, soil_table, gv, tmap, trut, tpmax,
                     tcount, out, n_newton, wk, backup):
    """Advance one vehicle by ``n_sub`` steps of dt.  ``wk``: work buffer (N_WORK,), ``backup`` (N_STATE,).

    Status bits in ``out[O_STATUS]`` are sticky; a diverged vehicle keeps its last finite state and is not
    advanced.  Outputs are those of the last substep.  Returns the status bits.
    """
    status = int(out[L.O_STATUS])
    R = wk[W_R:W_R + 9].reshape((3, 3))
    cx = wk[W_CX:W_CX + 10]
    cz = wk[W_CZ:W_CZ + 10]
    dX = wk[W_DX:W_DX + 10]
    dZ = wk[W_DZ:W_DZ + 10]
    ddX = wk[W_DDX:W_DDX + 10]
    ddZ = wk[W_DDZ:W_DDZ + 10]
    Q = wk[W_Q:W_Q + 10]
    Fw = wk[W_FW:W_FW + 30].reshape((10, 3))
    run_z = wk[W_RUN_Z:W_RUN_Z + 10]
    Fh = wk[W_FH:W_FH + 3]
    Th = wk[W_TH:W_TH + 3]
    u4 = wk[W_U4:W_U4 + 4]
    sink_tot = wk[W_SINK_TOT:W_SINK_TOT + 2]
    wsum = wk[W_WSUM:W_WSUM + 2]
    sink_w = wk[W_SINK_W:W_SINK_W + 2]
    sink_max = wk[W_SINK_MAX:W_SINK_MAX + 2]
    belt_force = wk[W_BELT_FORCE:W_BELT_FORCE + 2]
    v_belt = wk[W_V_BELT:W_V_BELT + 2]
    ds_sp = wk[W_DS_SP:W_DS_SP + 4]
    mX = wk[W_MX:W_MX + 4]
    mZ = wk[W_MZ:W_MZ + 4]
    wdot = wk[W_WDOT:W_WDOT + 2]
    M = wk[W_M:W_M + 36].reshape((6, 6))
    rhs = wk[W_RHS:W_RHS + 6]
    Pm = wk[W_PM:W_PM + 9].reshape((3, 3))
    Sk = wk[W_SK:W_SK + 9].reshape((3, 3))
    SP = wk[W_SP:W_SP + 9].reshape((3, 3))
    uv = wk[W_UV:W_UV + 3]
    bb = wk[W_BB:W_BB + 3]
    wr = wk[W_WR:W_WR + 30].reshape((10, 3))
    wu = wk[W_WU:W_WU + 30].reshape((10, 3))
    wb = wk[W_WB:W_WB + 30].reshape((10, 3))
    wg = wk[W_WG:W_WG + 10]
    wl = wk[W_WL:W_WL + 10]
    qdd = wk[W_QDD:W_QDD + 10]
    scr = wk[W_SCR:W_SCR + 24]
    ND = wk[W_ND:W_ND + N_ND_ROWS * N_NODES].reshape((N_ND_ROWS, N_NODES))
    NX = ND[NXR]
    NZ = ND[NZR]
    tmp3 = wk[W_TMP3:W_TMP3 + 3]
    fb = wk[W_FB:W_FB + 3]
    quat_view = st[L.S_QUAT:L.S_QUAT + 4]
    pos = st[L.S_POS:L.S_POS + 3]
    vel = st[L.S_VEL:L.S_VEL + 3]
    om = st[L.S_OMEGA:L.S_OMEGA + 3]
    b = prm[P_B]
    half_gauge = 0.5 * prm[P_GAUGE]
    rs = prm[P_SPR + 2]
    sx = prm[P_SPR]
    sz = prm[P_SPR + 1]
    alen = prm[P_AL]
    for a in range(L.O_ACC, L.N_OUT):
        out[a] = 0.0
    for _sub in range(n_sub):
        if status & L.STATUS_DIVERGED:
            break
        for a in range(L.N_STATE):
            backup[a] = st[a]
        for a in range(L.O_ACC):
            out[a] = 0.0
        # zero the accumulators of the work buffer (the per-node block ND is written before it is read)
        for a in range(W_ND):
            wk[a] = 0.0
        quat_to_rot(quat_view, R)
        # world directions of hull axes
        exw0, exw1, exw2 = R[0, 0], R[1, 0], R[2, 0]
        eyw0, eyw1 = R[0, 1], R[1, 1]
        hh = math.sqrt(exw0 * exw0 + exw1 * exw1)
        hx = exw0 / hh if hh > 1e-9 else 1.0
        hy = exw1 / hh if hh > 1e-9 else 0.0
        eyn = math.sqrt(eyw0 * eyw0 + eyw1 * eyw1)
        eyhx = eyw0 / eyn if eyn > 1e-9 else 0.0
        eyhy = eyw1 / eyn if eyn > 1e-9 else 1.0

        # ---- wheel kinematics (hull frame x, z) -----------------------------------------------------
        stop_force = 0.0
        act_power = 0.0
        act_alpha = 1.0 - math.exp(-dt / prm[P_ATAU])   # exact first-order lag over one step
        for s in range(2):
            for w in range(5):
                k = s * 5 + w
                qk = st[L.S_Q + k]
                qdk = st[L.S_QD + k]
                if w < 4:
                    ct = math.cos(qk)
                    sn = math.sin(qk)
                    px = prm[P_PIV + 2 * w]
                    pz = prm[P_PIV + 2 * w + 1]
                    cx[k] = px - alen * ct
                    cz[k] = pz - alen * sn
                    dX[k] = alen * sn
                    dZ[k] = -alen * ct
                    ddX[k] = alen * ct
                    ddZ[k] = alen * sn
                    # stroke (bump +) and its rate
                    stroke = cz[k] - prm[P_WS + 2 * w + 1]
                    srate = dZ[k] * qdk
                    out[L.O_STROKE + k] = stroke
                    out[L.O_STROKE_RATE + k] = srate
                    Qk = prm[P_TP + w] + prm[P_KT + w] * (prm[P_A0] - qk)
                    fv = 0.0   # vertical force on the wheel, + up
                    if prm[P_DON + w] > 0.5:
                        fd = interp_ext(prm, P_DV, P_DFB, 7, abs(srate)) if srate > 0.0 else \
                            interp_ext(prm, P_DV, P_DFR, 7, abs(srate))
                        fv -= fd if srate > 0.0 else -fd
                    f = _stop(stroke - prm[P_BUMP], srate, prm[P_KS], prm[P_ES], prm[P_CS])
                    fv -= f
                    stop_force += f
                    f = _stop(-prm[P_REB] - stroke, -srate, prm[P_KS], prm[P_ES], prm[P_CS])
                    fv += f
                    stop_force += f
                    # actuator: first-order lag toward the saturated command
                    a_idx = L.S_ACT + s * 4 + w
                    fmax = prm[P_FMAX]
                    fc = cmd[L.C_ACT + s * 4 + w]
                    if fc > fmax:
                        fc = fmax
                    elif fc < -fmax:
                        fc = -fmax
                    fa = st[a_idx]
                    fa += (fc - fa) * act_alpha
                    st[a_idx] = fa
                    fv -= fa
                    act_power += abs(fa * srate)
                    Qk += fv * dZ[k]
                    Q[k] = Qk
                else:
                    tdx = prm[P_TD]
                    tdz = prm[P_TD + 1]
                    cx[k] = prm[P_WS + 8] + qk * tdx
                    cz[k] = prm[P_WS + 9] + qk * tdz
                    dX[k] = tdx
                    dZ[k] = tdz
                    ddX[k] = 0.0
                    ddZ[k] = 0.0
                    out[L.O_STROKE + k] = cz[k] - prm[P_WS + 9]
                    out[L.O_STROKE_RATE + k] = tdz * qdk
                    Qk = prm[P_TPRE] - prm[P_KTE] * qk - prm[P_CTE] * qdk
                    f = _stop(qk - prm[P_TTR], qdk, prm[P_KS], prm[P_ES], prm[P_CS])
                    Qk -= f
                    stop_force += f
                    f = _stop(-prm[P_TTR] - qk, -qdk, prm[P_KS], prm[P_ES], prm[P_CS])
                    Qk += f
                    stop_force += f
                    Q[k] = Qk
                m = prm[P_MW + w]
                Fw[k, 2] -= m * GRAVITY

        # ---- hull loads ---------------------------------------------------------------------------------
        Fh[2] -= prm[P_MH] * GRAVITY

        # ---- track, per side ----------------------------------------------------------------------------
        for s in range(2):
            v_belt[s] = st[L.S_SPW + s] * rs
        # forward speed of the hull over the ground: which half of each node's track is downstream (unloading)
        vfw = vel[0] * hx + vel[1] * hy
        beta = abs(vfw) / V_UNLOAD
        if beta > 1.0:
            beta = 1.0
        for s in range(2):
            ys = half_gauge if s == 0 else -half_gauge
            base = s * 5
            # -- A: node positions with the offsets of the last step; half lengths of each node's track ------
            Sx = sx
            Sz = sz - rs
            vx0 = cx[base]
            vz0 = cz[base] - prm[P_WR]
            ds_front = math.sqrt((vx0 - Sx) ** 2 + (vz0 - Sz) ** 2) / 5.0
            for i in range(6):
                f = i / 5.0
                NX[i] = Sx + f * (vx0 - Sx)
                NZ[i] = Sz + f * (vz0 - Sz)
                ND[HF, i] = 0.5 * ds_front if i > 0 else 0.0
                ND[HR, i] = 0.5 * ds_front if i < 5 else 0.0
            length = 5.0 * ds_front
            for k in range(4):
                ax = cx[base + k]
                az = cz[base + k] - prm[P_WR + k]
                bx = cx[base + k + 1]
                bz = cz[base + k + 1] - prm[P_WR + k + 1]
                Lc = math.sqrt((bx - ax) ** 2 + (bz - az) ** 2)
                tX = (bx - ax) / Lc
                tZ = (bz - az) / Lc
                mX[k] = tZ
                mZ[k] = -tX
                if mZ[k] < 0.0:
                    mX[k] = -mX[k]
                    mZ[k] = -mZ[k]
                ds = Lc / 5.0
                ds_sp[k] = ds
                for i in range(6):
                    nidx = 5 + 5 * k + i
                    uo = st[L.S_U + s * 16 + k * 4 + i - 1] if (0 < i < 5) else 0.0
                    NX[nidx] = ax + i * ds * tX + uo * mX[k]
                    NZ[nidx] = az + i * ds * tZ + uo * mZ[k]
                    if i > 0:
                        ND[HF, nidx] = 0.5 * ds
                    if i < 5:
                        ND[HR, nidx] = 0.5 * ds
            # the wrap round the rear wheel: arc nodes at 30 and 60 deg behind its lowest point
            c5x = cx[base + 4]
            c5z = cz[base + 4]
            r5 = prm[P_WR + 4]
            arc = r5 * math.pi / 6.0
            ND[HR, 25] = 0.5 * arc
            for i in range(2):
                ang = (i + 1) * math.pi / 6.0
                NX[26 + i] = c5x - r5 * math.sin(ang)
                NZ[26 + i] = c5z - r5 * math.cos(ang)
                ND[HF, 26 + i] = 0.5 * arc
                ND[HR, 26 + i] = 0.5 * arc
            # -- B: loop length -> tension (explicit: from the last step's line) ----------------------------
            for a in range(5, 25):
                length += math.sqrt((NX[a + 1] - NX[a]) ** 2 + (NZ[a + 1] - NZ[a]) ** 2)
            length += math.sqrt((sx - cx[base + 4]) ** 2 + (sz - cz[base + 4]) ** 2)
            stretch = length - prm[P_LFREE]
            T = prm[P_KTR] * stretch if stretch > 0.0 else 0.0
            out[L.O_TENSION + s] = T
            Tn = T if T > 100.0 else 100.0   # the catenary needs some tension to be well posed
            # -- C: terrain and soil at every node -------------------------------------------------------
            for nidx in range(N_NODES):
                _to_world(R, pos, NX[nidx], ys, NZ[nidx], tmp3)
                gi, gj, tx, ty = grid_cell(gv, tmp3[0], tmp3[1])
                ND[DPREV, nidx] = st[L.S_DPREV + s * N_NODES + nidx]
                if gi < 0:
                    status |= L.STATUS_OFF_MAP
                    ND[SOIL, nidx] = -1.0
                    ND[DLT, nidx] = -1.0
                    ND[DDU, nidx] = -1.0
                    ND[PR, nidx] = 0.0
                    ND[YLD, nidx] = 0.0
                    ND[RUT, nidx] = 0.0
                    ND[NEXP, nidx] = 1.0
                    ND[KEQ, nidx] = 0.0
                    ND[KU, nidx] = 1.0
                    ND[RIG, nidx] = 1.0
                    ND[DAMP, nidx] = 0.0
                    ND[COH, nidx] = 0.0
                    ND[TANPHI, nidx] = 0.0
                    ND[KSH, nidx] = 1.0
                    continue
                h = bilinear(elev, gi, gj, tx, ty)
                ni, nj = nearest_node(gi, gj, tx, ty)
                sk = soil_index[ni, nj]
                n_, keq_, ku_, rig_, c_, tp_, K_, dm_ = soil_row(soil_table, sk, b)
                if not rig_:
                    keq_ *= soil_scale[ni, nj]     # per-node scatter of the Bekker moduli
                d = h - tmp3[2]
                # above the original surface a node cannot touch the soil (ruts only lower it): no rut lookup
                rr = 0.0 if (rig_ or d <= 0.0) else tile_bilinear(tmap, trut, gi, gj, tx, ty)
                ND[SOIL, nidx] = sk
                ND[DLT, nidx] = d
                ND[RUT, nidx] = rr
                ND[NEXP, nidx] = n_
                ND[KEQ, nidx] = keq_
                ND[KU, nidx] = keq_ if rig_ else ku_
                ND[RIG, nidx] = 1.0 if rig_ else 0.0
                ND[DAMP, nidx] = dm_
                ND[COH, nidx] = c_
                ND[TANPHI, nidx] = tp_
                ND[KSH, nidx] = K_
                if rig_:
                    gx, gy = bilinear_grad(elev, gi, gj, tx, ty, gv[2])
                    gn = math.sqrt(gx * gx + gy * gy + 1.0)
                    ND[GNX, nidx] = -gx / gn
                    ND[GNY, nidx] = -gy / gn
                    ND[GNZ, nidx] = 1.0 / gn
                interior = 5 < nidx < 25 and (nidx % 5) != 0
                if interior:
                    k = (nidx - 5) // 5
                    if not rig_:
                        gx, gy = bilinear_grad(elev, gi, gj, tx, ty, gv[2])
                    mwx = R[0, 0] * mX[k] + R[0, 2] * mZ[k]
                    mwy = R[1, 0] * mX[k] + R[1, 2] * mZ[k]
                    mwz = R[2, 0] * mX[k] + R[2, 2] * mZ[k]
                    ND[DDU, nidx] = gx * mwx + gy * mwy - mwz
                p, dpd, yl = soil_pressure(d, rr, n_, keq_, ku_, rig_)
                if p > 0.0:
                    p += dm_ * (d - ND[DPREV, nidx]) / dt
                    if p < 0.0:
                        p = 0.0
                ND[PR, nidx] = p
                ND[YLD, nidx] = 1.0 if yl else 0.0
            # -- D: which part of each node's track carries pressure ----------------------------------------
            # In motion the soil just behind a node (downstream) was compacted to that node's depth less the
            # elastic p/k_u; where the track rises downstream it unloads along the stiff reload line, so only the
            # first p/k_u of rise carries pressure.  w = mean pressure of that half / node pressure.  At rest
            # (beta = 0) both halves carry the node's pressure.
            for nidx in range(N_NODES):
                ND[WF, nidx] = 1.0
                ND[WR, nidx] = 1.0
                p = ND[PR, nidx]
                if p <= 0.0 or ND[RIG, nidx] > 0.5 or beta <= 0.0:
                    continue
                if vfw >= 0.0:
                    if nidx == N_NODES - 1:
                        continue
                    D = 0.5 * (ND[DLT, nidx] - ND[DLT, nidx + 1])
                else:
                    if nidx == 0:
                        continue
                    D = 0.5 * (ND[DLT, nidx] - ND[DLT, nidx - 1])
                if D <= 0.0:
                    continue
                e = p / ND[KU, nidx]
                wm = 1.0 - D / (2.0 * e) if D <= e else e / (2.0 * D)
                w = (1.0 - beta) + beta * wm
                if vfw >= 0.0:
                    ND[WR, nidx] = w
                else:
                    ND[WF, nidx] = w
            # -- E: catenary spans: Newton on the interior offsets, warm-started -----------------------------
            for k in range(4):
                o = 6 + 5 * k
                for i in range(4):
                    u4[i] = st[L.S_U + s * 16 + k * 4 + i]
                    ND[WT, o + i] = 0.5 * (ND[WF, o + i] + ND[WR, o + i])
                span_newton(u4, Tn, ds_sp[k], b, ND, o, dt, n_newton, scr)
                for i in range(4):
                    nidx = o + i
                    du = u4[i] - st[L.S_U + s * 16 + k * 4 + i]
                    st[L.S_U + s * 16 + k * 4 + i] = u4[i]
                    NX[nidx] += du * mX[k]
                    NZ[nidx] += du * mZ[k]
                    ND[DLT, nidx] += ND[DDU, nidx] * du

            # -- F: forces at the nodes ---------------------------------------------------------------------
            jbase = L.S_J + s * N_NODES * 2
            order_fwd = v_belt[s] >= 0.0
            vb = v_belt[s]
            # Wong: j(x) accumulates from the first contact to the rear, through unloaded gaps between the
            # wheels (the belt element stays the same; where it carries no pressure it carries no shear stress)
            engaged = False
            for step_i in range(N_NODES):
                nidx = step_i if order_fwd else N_NODES - 1 - step_i
                st[L.S_DPREV + s * N_NODES + nidx] = ND[DLT, nidx]
                p = ND[PR, nidx]
                soil_k = ND[SOIL, nidx]
                if soil_k < 0.0 or (p <= 0.0 and not engaged):
                    # ahead of the first contact (or off the map) the belt carries no shear displacement
                    st[jbase + 2 * nidx] = 0.0
                    st[jbase + 2 * nidx + 1] = 0.0
                    continue
                engaged = True
                rig_ = ND[RIG, nidx] > 0.5
                # half-segment normals (hull x-z) and the pressure-bearing lengths
                ia = nidx - 1 if nidx > 0 else 0
                ib = nidx + 1 if nidx < N_NODES - 1 else N_NODES - 1
                lf = ND[WF, nidx] * ND[HF, nidx]
                lr = ND[WR, nidx] * ND[HR, nidx]
                fX = 0.0
                fZ = 0.0
                if ia < nidx:
                    sX = NX[nidx] - NX[ia]
                    sZ = NZ[nidx] - NZ[ia]
                    sl = math.sqrt(sX * sX + sZ * sZ)
                    fX += lf * sZ / sl
                    fZ += -lf * sX / sl
                if ib > nidx:
                    sX = NX[ib] - NX[nidx]
                    sZ = NZ[ib] - NZ[nidx]
                    sl = math.sqrt(sX * sX + sZ * sZ)
                    fX += lr * sZ / sl
                    fZ += -lr * sX / sl
                if fZ < 0.0:
                    fX = -fX
                    fZ = -fZ
                area = b * (lf + lr)
                # belt tangent at the node (front -> rear)
                tX = NX[ib] - NX[ia]
                tZ = NZ[ib] - NZ[ia]
                tl = math.sqrt(tX * tX + tZ * tZ)
                tX /= tl
                tZ /= tl
                twx = R[0, 0] * tX + R[0, 2] * tZ
                twy = R[1, 0] * tX + R[1, 2] * tZ
                twz = R[2, 0] * tX + R[2, 2] * tZ
                if p > 0.0:
                    # multi-pass: plastic sinkage = total less the elastic part of the reload line (SCM's rule);
                    # the surface springs back by p/k_u only (<= 2 mm at the stiffness used here)
                    if ND[YLD, nidx] > 0.5:
                        _to_world(R, pos, NX[nidx], ys, NZ[nidx], tmp3)
                        zp = ND[DLT, nidx] - p / ND[KU, nidx]
                        if not _write_rut(tmap, trut, tpmax, tcount, gv, tmp3[0], tmp3[1], eyhx, eyhy,
                                          0.5 * b, zp, p):
                            status |= L.STATUS_STATE_FULL
                    w_len = lf + lr
                    wsum[s] += w_len
                    if 5 <= nidx <= 25:
                        # mean sinkage over the bottom run, first to last road wheel (Bekker's plate length)
                        sink_tot[s] += ND[DLT, nidx] * w_len
                        sink_w[s] += w_len
                    if ND[DLT, nidx] > sink_max[s]:
                        sink_max[s] = ND[DLT, nidx]
                # slip velocity of the belt at the node: hull point velocity + belt speed along the tangent
                rx = NX[nidx]
                rz = NZ[nidx]
                vbx = om[1] * rz - om[2] * ys
                vby = om[2] * rx - om[0] * rz
                vbz = om[0] * ys - om[1] * rx
                vpx = vel[0] + R[0, 0] * vbx + R[0, 1] * vby + R[0, 2] * vbz + vb * twx
                vpy = vel[1] + R[1, 0] * vbx + R[1, 1] * vby + R[1, 2] * vbz + vb * twy
                vpz = vel[2] + R[2, 0] * vbx + R[2, 1] * vby + R[2, 2] * vbz + vb * twz
                sl_long = vpx * twx + vpy * twy + vpz * twz
                sl_lat = vpx * R[0, 1] + vpy * R[1, 1] + vpz * R[2, 1]
                # shear displacement: implicit upwind transport along the belt, dj/dt + v_b dj/ds = slip
                up = nidx - 1 if order_fwd else nidx + 1
                j0 = st[jbase + 2 * nidx]
                j1 = st[jbase + 2 * nidx + 1]
                if 0 <= up < N_NODES:
                    jl_up = st[jbase + 2 * up]
                    jt_up = st[jbase + 2 * up + 1]
                    dsu = ND[HF, nidx] + ND[HR, up] if order_fwd else ND[HR, nidx] + ND[HF, up]
                else:
                    jl_up = 0.0
                    jt_up = 0.0
                    dsu = 0.0
                cfl = abs(vb) * dt / dsu if dsu > 1e-9 else 0.0
                j0 = (j0 + dt * sl_long + cfl * jl_up) / (1.0 + cfl)
                j1 = (j1 + dt * sl_lat + cfl * jt_up) / (1.0 + cfl)
                st[jbase + 2 * nidx] = j0
                st[jbase + 2 * nidx + 1] = j1
                if p <= 0.0:
                    continue
                jm = math.sqrt(j0 * j0 + j1 * j1)
                fsx = 0.0
                fsy = 0.0
                fsz = 0.0
                if jm > 1e-12:
                    tau = janosi_hanamoto(p, jm, ND[COH, nidx], ND[TANPHI, nidx], ND[KSH, nidx])
                    fl = -tau * area * j0 / jm
                    ft = -tau * area * j1 / jm
                    fsx = fl * twx + ft * R[0, 1]
                    fsy = fl * twy + ft * R[1, 1]
                    fsz = fl * twz + ft * R[2, 1]
                    belt_force[s] += fl
                    out[L.O_THRUST + s] += fsx * hx + fsy * hy
                # normal force: on soil normal to the track (Bekker/Wong), on a rigid surface along its normal
                if rig_:
                    pa = p * area
                    fnx = pa * ND[GNX, nidx]
                    fny = pa * ND[GNY, nidx]
                    fnz = pa * ND[GNZ, nidx]
                else:
                    fnx = p * b * (R[0, 0] * fX + R[0, 2] * fZ)
                    fny = p * b * (R[1, 0] * fX + R[1, 2] * fZ)
                    fnz = p * b * (R[2, 0] * fX + R[2, 2] * fZ)
                out[L.O_NDRAG + s] -= fnx * hx + fny * hy
                out[L.O_GF] += fnx + fsx
                out[L.O_GF + 1] += fny + fsy
                out[L.O_GF + 2] += fnz + fsz
                if nidx % 5 == 0 and nidx >= 5:
                    w = nidx // 5 - 1
                    Fw[base + w, 0] += fnx
                    Fw[base + w, 1] += fny
                    Fw[base + w, 2] += fnz
                elif nidx > 25:
                    # on the rear wheel's wrap: the pressure passes through the wheel's axle
                    Fw[base + 4, 0] += fnx
                    Fw[base + 4, 1] += fny
                    Fw[base + 4, 2] += fnz
                elif nidx < 5:
                    # straight front run: lever rule between the sprocket (hull) and the first wheel
                    f = nidx / 5.0
                    Fw[base, 0] += f * fnx
                    Fw[base, 1] += f * fny
                    Fw[base, 2] += f * fnz
                    _add_hull_force(Fh, Th, R, Sx, ys, Sz, (1.0 - f) * fnx, (1.0 - f) * fny, (1.0 - f) * fnz)
                else:
                    # catenary interior node: its normal force is carried by the tension into the wheels;
                    # what the (iterated) line does not balance goes to the hull here (with the shear)
                    fsx += fnx
                    fsy += fny
                    fsz += fnz
                # shear goes to the hull at the node
                _add_hull_force(Fh, Th, R, rx, ys, rz, fsx, fsy, fsz)
            # tension on the wheels and the sprocket: T times the unit vectors toward the neighbouring nodes
            for w in range(5):
                nidx = 5 + 5 * w
                k = base + w
                if w == 0:
                    pX = Sx
                    pZ = Sz
                else:
                    pX = NX[nidx - 1]
                    pZ = NZ[nidx - 1]
                if w == 4:
                    qX = NX[nidx] + (sx - cx[k])
                    qZ = NZ[nidx] + (sz - cz[k])   # top run: parallel to the line between the centres
                else:
                    qX = NX[nidx + 1]
                    qZ = NZ[nidx + 1]
                e1x = pX - NX[nidx]
                e1z = pZ - NZ[nidx]
                l1 = math.sqrt(e1x * e1x + e1z * e1z)
                e2x = qX - NX[nidx]
                e2z = qZ - NZ[nidx]
                l2 = math.sqrt(e2x * e2x + e2z * e2z)
                ex_ = T * (e1x / l1 + e2x / l2)
                ez_ = T * (e1z / l1 + e2z / l2)
                Fw[k, 0] += R[0, 0] * ex_ + R[0, 2] * ez_
                Fw[k, 1] += R[1, 0] * ex_ + R[1, 2] * ez_
                Fw[k, 2] += R[2, 0] * ex_ + R[2, 2] * ez_
                # the wheel's ground load excludes the pull of the front and top runs
                if w == 0:
                    run_z[k] = T * (R[2, 0] * e1x + R[2, 2] * e1z) / l1
                elif w == 4:
                    run_z[k] = T * (R[2, 0] * e2x + R[2, 2] * e2z) / l2
                # the interior nodes next to the wheel are pulled back toward it: the hull takes that part
                # of their balance (exact momentum: every tension pair cancels)
                if w > 0:
                    gx_ = -T * e1x / l1
                    gz_ = -T * e1z / l1
                    _add_hull_force(Fh, Th, R, pX, ys, pZ, R[0, 0] * gx_ + R[0, 2] * gz_,
                                    R[1, 0] * gx_ + R[1, 2] * gz_, R[2, 0] * gx_ + R[2, 2] * gz_)
                if w < 4:
                    gx_ = -T * e2x / l2
                    gz_ = -T * e2z / l2
                    _add_hull_force(Fh, Th, R, qX, ys, qZ, R[0, 0] * gx_ + R[0, 2] * gz_,
                                    R[1, 0] * gx_ + R[1, 2] * gz_, R[2, 0] * gx_ + R[2, 2] * gz_)
            # interior nodes pull on each other along their segments; those pairs cancel inside the hull sum
            # except for the segments touching a wheel (handled above).  Sprocket: front run and top run.
            e1x = vx0 - Sx
            e1z = vz0 - Sz
            l1 = math.sqrt(e1x * e1x + e1z * e1z)
            e2x = cx[base + 4] - sx
            e2z = cz[base + 4] - sz
            l2 = math.sqrt(e2x * e2x + e2z * e2z)
            ex_ = T * (e1x / l1 + e2x / l2)
            ez_ = T * (e1z / l1 + e2z / l2)
            _add_hull_force(Fh, Th, R, sx, ys, sz, R[0, 0] * ex_ + R[0, 2] * ez_, R[1, 0] * ex_ + R[1, 2] * ez_,
                            R[2, 0] * ex_ + R[2, 2] * ez_)
            if sink_w[s] > 0.0:
                out[L.O_SINK + s] = sink_tot[s] / sink_w[s]
            out[L.O_SINKMAX + s] = sink_max[s]
            out[L.O_CLEN + s] = wsum[s]

        # wheel loads: vertical ground load carried by each wheel (its own sinkage force and the tension terms of
        # its catenary spans, without the pull of the straight front and top runs)
        for k in range(10):
            out[L.O_WLOAD + k] = Fw[k, 2] + prm[P_MW + (k % 5)] * GRAVITY - run_z[k]

        # ---- drive ---------------------------------------------------------------------------------------
        mode = int(cmd[L.C_MODE])
        jb = prm[P_JB]
        for s in range(2):
            ys = half_gauge if s == 0 else -half_gauge
            w_s = st[L.S_SPW + s]
            load = rs * belt_force[s] - prm[P_CTR] * w_s    # torque of the ground on the belt (+ drives)
            if mode == L.MODE_PRESCRIBED:
                tq = -load
                st[L.S_SPW + s] = cmd[L.C_SPROCKET]
            elif mode == L.MODE_FREE:
                tq = 0.0
                wdot[s] = load / jb
            else:
                target = (cmd[L.C_SPEED] - cmd[L.C_YAWRATE] * ys) / rs
                e = target - w_s
                integ = st[L.S_DRV + s] + e * dt
                tq = prm[P_KP] * e + prm[P_KI] * integ
                hi = prm[P_TQ]
                lo = -prm[P_TQ]
                if mode == L.MODE_ENGINE:
                    # full-load engine torque through the gear that gives the most (ideal automatic), shared
                    # by the two sprockets; the driver's PI is the throttle; brakes may still take -tq_max
                    wmean = abs(0.5 * (st[L.S_SPW] + st[L.S_SPW + 1]))
                    best = 0.0
                    for g in range(5):
                        ratio = prm[P_GEAR + g]
                        we = ratio * wmean
                        if we > prm[P_EW + 4]:
                            continue
                        if we < prm[P_EW]:
                            we = prm[P_EW]
                        te = interp_ext(prm, P_EW, P_ET, 5, we) * ratio
                        if te > best:
                            best = te
                    hi = 0.5 * prm[P_ETA] * best
                    if hi > prm[P_TQ]:
                        hi = prm[P_TQ]
                if tq > hi:
                    tq = hi
                elif tq < lo:
                    tq = lo
                else:
                    st[L.S_DRV + s] = integ     # anti-windup: integrate only when not saturated
                wdot[s] = (tq + load) / jb
            out[L.O_TORQUE + s] = tq
            # the belt + sprocket is a rotor carried by the hull: the ground's shear already acts on the hull at
            # the nodes, so the hull takes the reaction of the rotor's spin-up, -(drive + load) = -J dw/dt
            if mode != L.MODE_PRESCRIBED:
                Th[1] -= tq + load

        # ---- aerodynamic drag at the CG: -1/2 rho C_d A |v| v ---------------------------------------------
        vmag = math.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
        Fh[0] -= prm[P_DRAG] * vmag * vel[0]
        Fh[1] -= prm[P_DRAG] * vmag * vel[1]
        Fh[2] -= prm[P_DRAG] * vmag * vel[2]

        # ---- crane: a vertical force on the hull CG (scenarios lower the vehicle gently onto the soil) ------
        Fh[2] += cmd[L.C_LIFT]

        # ---- dynamometer (scenarios that hold the hull speed) ---------------------------------------------
        if cmd[L.C_HOLD] > 0.5:
            mtot = prm[P_MH]
            for k in range(10):
                mtot += prm[P_MW + (k % 5)]
            vf = vel[0] * hx + vel[1] * hy
            err = vf - cmd[L.C_SPEED]
            st[L.S_HOLD] += err * dt
            fh = -mtot * (20.0 * err + 100.0 * st[L.S_HOLD])
            out[L.O_HOLDF] = fh
            # the dynamometer pulls at the ground line under the CG (no pitch couple with the thrust, as the
            # uniform-load theories it is compared with assume)
            _add_hull_force(Fh, Th, R, 0.0, 0.0, prm[P_GZ], fh * hx, fh * hy, 0.0)
            # hold heading and roll: the dynamometer also keeps the vehicle straight
            Th[2] -= 20.0 * prm[P_IN + 2] * om[2]

        # ---- coupled hull + wheel accelerations (Schur complement onto the hull) -----------------------
        mh = prm[P_MH]
        for a in range(3):
            M[a, a] = mh
        M[3, 3] = prm[P_IN]
        M[4, 4] = prm[P_IN + 1]
        M[5, 5] = prm[P_IN + 2]
        # body-frame hull force
        for a in range(3):
            rhs[a] = R[0, a] * Fh[0] + R[1, a] * Fh[1] + R[2, a] * Fh[2]
        Iw0 = prm[P_IN] * om[0]
        Iw1 = prm[P_IN + 1] * om[1]
        Iw2 = prm[P_IN + 2] * om[2]
        rhs[3] = Th[0] - (om[1] * Iw2 - om[2] * Iw1)
        rhs[4] = Th[1] - (om[2] * Iw0 - om[0] * Iw2)
        rhs[5] = Th[2] - (om[0] * Iw1 - om[1] * Iw0)
        for k in range(10):
            w = k % 5
            ys = half_gauge if k < 5 else -half_gauge
            m = prm[P_MW + w]
            r0, r1, r2 = cx[k], ys, cz[k]
            wr[k, 0] = r0
            wr[k, 1] = r1
            wr[k, 2] = r2
            ln = math.sqrt(dX[k] * dX[k] + dZ[k] * dZ[k])
            wl[k] = ln
            uv[0] = dX[k] / ln
            uv[1] = 0.0
            uv[2] = dZ[k] / ln
            wu[k, 0] = uv[0]
            wu[k, 1] = 0.0
            wu[k, 2] = uv[2]
            qd = st[L.S_QD + k]
            # body force on the wheel
            for a in range(3):
                fb[a] = R[0, a] * Fw[k, 0] + R[1, a] * Fw[k, 1] + R[2, a] * Fw[k, 2]
            # bias acceleration omega x (omega x r) + 2 omega x (d qd) + d' qd^2
            ox = om[1] * r2 - om[2] * r1
            oy = om[2] * r0 - om[0] * r2
            oz = om[0] * r1 - om[1] * r0
            vdx = dX[k] * qd
            vdz = dZ[k] * qd
            bb[0] = (om[1] * oz - om[2] * oy) + 2.0 * (om[1] * vdz) + ddX[k] * qd * qd
            bb[1] = (om[2] * ox - om[0] * oz) + 2.0 * (om[2] * vdx - om[0] * vdz)
            bb[2] = (om[0] * oy - om[1] * ox) + 2.0 * (-om[1] * vdx) + ddZ[k] * qd * qd
            wb[k, 0] = bb[0]
            wb[k, 1] = bb[1]
            wb[k, 2] = bb[2]
            g = (uv[0] * fb[0] + uv[2] * fb[2] + Q[k] / ln) / m
            wg[k] = g
            for a in range(3):
                for c in range(3):
                    Pm[a, c] = (1.0 if a == c else 0.0) - uv[a] * uv[c]
            Sk[0, 1] = -r2
            Sk[0, 2] = r1
            Sk[1, 0] = r2
            Sk[1, 2] = -r0
            Sk[2, 0] = -r1
            Sk[2, 1] = r0
            for a in range(3):
                for c in range(3):
                    SP[a, c] = Sk[a, 0] * Pm[0, c] + Sk[a, 1] * Pm[1, c] + Sk[a, 2] * Pm[2, c]
            # residual force the wheel passes on: f - m P b - m u g
            for a in range(3):
                pb = Pm[a, 0] * bb[0] + Pm[a, 1] * bb[1] + Pm[a, 2] * bb[2]
                tmp3[a] = fb[a] - m * pb - m * uv[a] * g
            rhs[0] += tmp3[0]
            rhs[1] += tmp3[1]
            rhs[2] += tmp3[2]
            rhs[3] += r1 * tmp3[2] - r2 * tmp3[1]
            rhs[4] += r2 * tmp3[0] - r0 * tmp3[2]
            rhs[5] += r0 * tmp3[1] - r1 * tmp3[0]
            for a in range(3):
                for c in range(3):
                    M[a, c] += m * Pm[a, c]
                    M[a, 3 + c] -= m * (Pm[a, 0] * Sk[0, c] + Pm[a, 1] * Sk[1, c] + Pm[a, 2] * Sk[2, c])
                    M[3 + a, c] += m * SP[a, c]
                    M[3 + a, 3 + c] -= m * (SP[a, 0] * Sk[0, c] + SP[a, 1] * Sk[1, c] + SP[a, 2] * Sk[2, c])
        solve6(M, rhs)
        Ab0, Ab1, Ab2 = rhs[0], rhs[1], rhs[2]
        al0, al1, al2 = rhs[3], rhs[4], rhs[5]
        for k in range(10):
            r0, r1, r2 = wr[k, 0], wr[k, 1], wr[k, 2]
            # w = A + alpha x r + b
            w0 = Ab0 + (al1 * r2 - al2 * r1) + wb[k, 0]
            w1 = Ab1 + (al2 * r0 - al0 * r2) + wb[k, 1]
            w2 = Ab2 + (al0 * r1 - al1 * r0) + wb[k, 2]
            qdd[k] = (wg[k] - (wu[k, 0] * w0 + wu[k, 1] * w1 + wu[k, 2] * w2)) / wl[k]

        # ---- outputs of accelerations ---------------------------------------------------------------------
        aw0 = R[0, 0] * Ab0 + R[0, 1] * Ab1 + R[0, 2] * Ab2
        aw1 = R[1, 0] * Ab0 + R[1, 1] * Ab1 + R[1, 2] * Ab2
        aw2 = R[2, 0] * Ab0 + R[2, 1] * Ab1 + R[2, 2] * Ab2
        out[L.O_HACC] = aw0
        out[L.O_HACC + 1] = aw1
        out[L.O_HACC + 2] = aw2
        out[L.O_ALPHA] = al0
        out[L.O_ALPHA + 1] = al1
        out[L.O_ALPHA + 2] = al2
        s0, s1, s2 = prm[P_SEAT], prm[P_SEAT + 1], prm[P_SEAT + 2]
        ox = om[1] * s2 - om[2] * s1
        oy = om[2] * s0 - om[0] * s2
        oz = om[0] * s1 - om[1] * s0
        out[L.O_SEAT] = Ab0 + (al1 * s2 - al2 * s1) + (om[1] * oz - om[2] * oy)
        out[L.O_SEAT + 1] = Ab1 + (al2 * s0 - al0 * s2) + (om[2] * ox - om[0] * oz)
        out[L.O_SEAT + 2] = Ab2 + (al0 * s1 - al1 * s0) + (om[0] * oy - om[1] * ox)
        out[L.O_STOPF] = stop_force
        out[L.O_ACTP] = act_power
        # ISO 2631-1 weighting of the seat accelerations at the simulator rate (streaming biquads)
        for ax in range(6):
            xin = out[L.O_SEAT + ax] if ax < 3 else out[L.O_ALPHA + ax - 3]
            yv = xin
            for k in range(4):
                c = P_ISO + ax * 24 + k * 6
                zi = L.S_ISO + ax * 8 + k * 2
                o_ = prm[c] * yv + st[zi]
                st[zi] = prm[c + 1] * yv - prm[c + 4] * o_ + st[zi + 1]
                st[zi + 1] = prm[c + 2] * yv - prm[c + 5] * o_
                yv = o_
            out[L.O_ISO_AW + ax] = yv
            y2 = yv * yv
            out[L.O_ISO_MS + ax] += y2 / n_sub
            out[L.O_ISO_Q4 + ax] += y2 * y2 * dt
            if abs(yv) > out[L.O_ISO_PEAK + ax]:
                out[L.O_ISO_PEAK + ax] = abs(yv)
        out[L.O_ACT_E] += act_power * dt
        out[L.O_STOP_I] += stop_force * dt
        out[L.O_CALL_T] += dt

        # ---- integrate (semi-implicit Euler) ---------------------------------------------------------------
        vel[0] += aw0 * dt
        vel[1] += aw1 * dt
        vel[2] += aw2 * dt
        om[0] += al0 * dt
        om[1] += al1 * dt
        om[2] += al2 * dt
        pos[0] += vel[0] * dt
        pos[1] += vel[1] * dt
        pos[2] += vel[2] * dt
        qw, qx, qy, qz = st[L.S_QUAT], st[L.S_QUAT + 1], st[L.S_QUAT + 2], st[L.S_QUAT + 3]
        hdt = 0.5 * dt
        nw = qw + hdt * (-qx * om[0] - qy * om[1] - qz * om[2])
        nx_ = qx + hdt * (qw * om[0] + qy * om[2] - qz * om[1])
        ny_ = qy + hdt * (qw * om[1] + qz * om[0] - qx * om[2])
        nz_ = qz + hdt * (qw * om[2] + qx * om[1] - qy * om[0])
        qn = math.sqrt(nw * nw + nx_ * nx_ + ny_ * ny_ + nz_ * nz_)
        st[L.S_QUAT] = nw / qn
        st[L.S_QUAT + 1] = nx_ / qn
        st[L.S_QUAT + 2] = ny_ / qn
        st[L.S_QUAT + 3] = nz_ / qn
        for k in range(10):
            st[L.S_QD + k] += qdd[k] * dt
            st[L.S_Q + k] += st[L.S_QD + k] * dt
        for s in range(2):
            if mode != L.MODE_PRESCRIBED:
                st[L.S_SPW + s] += wdot[s] * dt
            st[L.S_SPA + s] += st[L.S_SPW + s] * dt
        st[L.S_TIME] += dt

        # ---- outputs of the new state, divergence ----------------------------------------------------------
        quat_to_rot(st[L.S_QUAT:L.S_QUAT + 4], R)
        out[L.O_EULER] = math.atan2(R[2, 1], R[2, 2])
        sp = -R[2, 0]
        if sp > 1.0:
            sp = 1.0
        elif sp < -1.0:
            sp = -1.0
        out[L.O_EULER + 1] = math.asin(sp)
        out[L.O_EULER + 2] = math.atan2(R[1, 0], R[0, 0])
        hh = math.sqrt(R[0, 0] ** 2 + R[1, 0] ** 2)
        out[L.O_FWD] = (vel[0] * R[0, 0] + vel[1] * R[1, 0]) / hh if hh > 1e-9 else 0.0
        ok = True
        for a in range(L.N_STATE):
            if not math.isfinite(st[a]):
                ok = False
                break
        if ok:
            vmag = math.sqrt(vel[0] ** 2 + vel[1] ** 2 + vel[2] ** 2)
            wmag = math.sqrt(om[0] ** 2 + om[1] ** 2 + om[2] ** 2)
            if vmag > V_LIMIT or wmag > W_LIMIT:
                ok = False
        if not ok:
            status |= L.STATUS_DIVERGED
        if status & L.STATUS_DIVERGED:
            # keep the last finite state: the caller sees the flag, never a NaN
            for a in range(L.N_STATE):
                st[a] = backup[a]
    out[L.O_STATUS] = status
    return status


@njit
def _pool_summary(tcount, out):
    """Largest pool use over the vehicles times 8, plus STATUS_STATE_FULL if any vehicle's pool overflowed:
    the owner grows the pools only when this says so (one integer instead of numpy calls per step)."""
    m = 0
    full = 0
    for e in range(tcount.shape[0]):
        if tcount[e] > m:
            m = tcount[e]
        if int(out[e, L.O_STATUS]) & L.STATUS_STATE_FULL:
            full = L.STATUS_STATE_FULL
    return m * 8 + full


@njit_parallel
def step_batch(params, state, cmd, dt, n_sub, elev, soil_index, soil_scale, soil_table, gv, slot, tmap, trut,
               tpmax, tcount, out, n_newton):
    """Advance every vehicle by ``n_sub`` substeps of ``dt``; parallel over vehicles.

    ``params`` (n, N_PARAMS), ``state`` (n, N_STATE), ``cmd`` (n, N_CMD), ``out`` (n, N_OUT) float64;
    read-only terrain slots shared by the vehicles (``sim.TerrainBank``): ``elev`` (k, nx, ny) [m],
    ``soil_index`` (k, nx, ny) int8, ``soil_scale`` (k, nx, ny) factor on the Bekker moduli, ``soil_table``
    (k, n_soils, N_SOIL_COLS), grid vectors ``gv`` (k, 5) (each slot's own origin and size: the arrays may
    be padded); ``slot`` (n,) int64: the terrain slot each vehicle drives on; per-vehicle tiled multi-pass
    state (``sim.state``): ``tmap`` (n, ntx, nty) int32, ``trut`` and ``tpmax`` (n, capacity, 32, 32)
    float32, ``tcount`` (n,) int64.  Status bits in ``out[:, O_STATUS]`` are sticky until the caller clears
    them.
    """
    n = state.shape[0]
    for e in numba.prange(n):
        backup = np.empty(L.N_STATE)
        wk = np.empty(N_WORK)
        k = slot[e]
        vehicle_substeps(params[e], state[e], cmd[e], dt, n_sub, elev[k], soil_index[k], soil_scale[k],
                         soil_table[k], gv[k], tmap[e], trut[e], tpmax[e], tcount[e:e + 1], out[e], n_newton, wk,
                         backup)
    return _pool_summary(tcount, out)


@njit
def step_serial(params, state, cmd, dt, n_sub, elev, soil_index, soil_scale, soil_table, gv, slot, tmap, trut,
                tpmax, tcount, out, n_newton):
    """The same as ``step_batch`` on one thread (a batch of one pays no thread-pool overhead)."""
    n = state.shape[0]
    backup = np.empty(L.N_STATE)
    wk = np.empty(N_WORK)
    for e in range(n):
        k = slot[e]
        vehicle_substeps(params[e], state[e], cmd[e], dt, n_sub, elev[k], soil_index[k], soil_scale[k],
                         soil_table[k], gv[k], tmap[e], trut[e], tpmax[e], tcount[e:e + 1], out[e], n_newton, wk,
                         backup)
    return _pool_summary(tcount, out)
