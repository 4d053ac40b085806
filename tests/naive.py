"""Slow, obvious references for the numba kernels (stumpy's tests/naive.py habit)."""
from __future__ import annotations

import math

import numpy as np


def reload_stiffness(rut, n, keq, k0, a_u):
    """Wong's k_u = k_0 + A_u z_u of soil with the plastic sinkage ``rut``, by the kernel's stated rule: z_u =
    rut + e, e from one Newton step on F(e) = e (k_0 + A_u (rut + e)) - k_eq (rut + e)^n started at
    e0 = k_eq rut^n / (k_0 + A_u rut), with (rut + e0)^n = rut^n (1 + x)^n, x = min(e0 / rut, 1), from the
    cubic Taylor polynomial of (1 + x)^n (and its derivative from the quadratic one), or a fixed-point step
    e = k_eq rut^n (1 + x)^n / (k_0 + A_u (rut + e0)) where F'(e0) <= (k_0 + A_u rut) / 2; e >= 0.  k_0 for
    rut <= 0 or A_u = 0.  ``wong_peak_sinkage`` is the exact root."""
    if rut <= 0.0 or a_u == 0.0:
        return k0
    a = k0 + a_u * rut
    p_r = keq * rut ** n
    e0 = p_r / a
    x = min(e0 / rut, 1.0)
    taylor = 1.0 + n * x + n * (n - 1.0) / 2.0 * x ** 2 + n * (n - 1.0) * (n - 2.0) / 6.0 * x ** 3
    d_taylor = n + n * (n - 1.0) * x + n * (n - 1.0) * (n - 2.0) / 2.0 * x ** 2
    dF = a + 2.0 * a_u * e0 - p_r * d_taylor / rut
    if dF > 0.5 * a:
        e = e0 - (e0 * (a + a_u * e0) - p_r * taylor) / dF
    else:
        e = p_r * taylor / (a + a_u * e0)
    return a + a_u * max(e, 0.0)


def wong_peak_sinkage(rut, n, keq, k0, a_u):
    """The largest sinkage z_u whose unloading line ends at ``rut`` (> 0): z_u - k_eq z_u^n / (k_0 + A_u z_u)
    = rut, the first root above the rut (Brent's method)."""
    from scipy.optimize import brentq

    def f(z):
        return z - keq * z ** n / (k0 + a_u * z) - rut

    lo, hi = rut, rut + keq * rut ** n / (k0 + a_u * rut)
    while f(hi) <= 0.0:                  # walk out to the first sign change (f(rut) < 0)
        lo, hi = hi, rut + 2.0 * (hi - rut)
    return brentq(f, lo, hi, xtol=1e-16, rtol=1e-15)


def repeated_shear(j_new, j_res, ratio):
    """Holm's accumulated shear displacement regained over a ramp: j_new + min(j_res, ratio j_new)."""
    return j_new + min(j_res, ratio * j_new)


def soil_pressure(delta, rut, n, keq, ku, rigid):
    if rigid:
        return (keq * delta, keq, False) if delta > 0 else (0.0, 0.0, False)
    if delta <= rut:
        return 0.0, 0.0, False
    candidates = [(keq * delta ** n, "virgin"), (ku * (delta - rut), "reload")]
    p, branch = min(candidates, key=lambda c: c[0])
    dp = n * keq * delta ** (n - 1) if branch == "virgin" else ku
    return p, dp, branch == "virgin"


P_RAMP = 2.0e3   # [Pa] the damping is ramped in over the first 2 kPa of elastic pressure


def contact_pressure(delta, rut, n, keq, ku, rigid, damp, ps_prev, dt):
    """(p, p_static, yields): p = max(0, p_s + min(1, p_s / P_RAMP) damp rate), p_s the elastic-plastic
    pressure (0 where p_s is 0), rate the elastic sinkage rate (p_s - ps_prev) / (k_u dt) (a pad: k_u = k_eq)."""
    ps, _dp, yld = soil_pressure(delta, rut, n, keq, ku, rigid)
    if ps <= 0.0:
        return 0.0, ps, yld
    rate = (ps - ps_prev) / ((keq if rigid else ku) * dt)
    return max(0.0, ps + min(1.0, ps / P_RAMP) * damp * rate), ps, yld


def janosi_hanamoto(p, j, c, tan_phi, K):
    return (c + p * tan_phi) * (1 - math.exp(-j / K))


def bilinear(grid, x0, y0, cell, x, y):
    """Bilinear interpolation written from the textbook formula with numpy indexing."""
    xs = x0 + cell * np.arange(grid.shape[0])
    ys = y0 + cell * np.arange(grid.shape[1])
    i = int(np.clip(np.searchsorted(xs, x, side="right") - 1, 0, len(xs) - 2))
    j = int(np.clip(np.searchsorted(ys, y, side="right") - 1, 0, len(ys) - 2))
    x1, x2, y1, y2 = xs[i], xs[i + 1], ys[j], ys[j + 1]
    q = grid[i:i + 2, j:j + 2]
    return float(np.array([x2 - x, x - x1]) @ q @ np.array([y2 - y, y - y1]) / (cell * cell))


def catenary_residual(u, T, ds, b, delta0, slope, rut, n, keq, ku):
    """Equilibrium of the 4 interior nodes of the discretised catenary (no damping)."""
    full = np.concatenate([[0.0], u, [0.0]])
    r = np.empty(4)
    for i in range(4):
        d = delta0[i] + slope[i] * (u[i] - 0.0)
        p = soil_pressure(d, rut[i], n[i], keq[i], ku[i], False)[0]
        r[i] = T * (full[i] - 2 * full[i + 1] + full[i + 2]) / ds + b * ds * p
    return r


# =========================================================================================================
# Terrain grid (node-based: node (i, j) at x = x0 + i cell, y = y0 + j cell; first axis along x)
# =========================================================================================================
def grid_nodes(x0, y0, cell, nx, ny):
    """Node coordinates along x and y, from the grid vector's meaning (origin, cell, node counts)."""
    return [x0 + i * cell for i in range(int(nx))], [y0 + j * cell for j in range(int(ny))]


def on_map(x0, y0, cell, nx, ny, x, y):
    """A point is on the map when it lies in the closed rectangle spanned by the first and last nodes."""
    return (x0 <= x <= x0 + (nx - 1) * cell) and (y0 <= y <= y0 + (ny - 1) * cell)


def _bracket(nodes, v):
    """Index k of the interval [nodes[k], nodes[k+1]] holding v (the last interval for the end node)."""
    for k in range(len(nodes) - 1):
        if nodes[k] <= v < nodes[k + 1]:
            return k
    return len(nodes) - 2


def bilinear_at(grid, x0, y0, cell, x, y):
    """The textbook bilinear interpolant (Press et al., Numerical Recipes Sec. 3.6) of node values ``grid``
    at the point (x, y), with its four corners found by walking the node coordinates.  None off the map."""
    nx, ny = grid.shape
    if not on_map(x0, y0, cell, nx, ny, x, y):
        return None
    xs, ys = grid_nodes(x0, y0, cell, nx, ny)
    i, j = _bracket(xs, x), _bracket(ys, y)
    x1, x2, y1, y2 = xs[i], xs[i + 1], ys[j], ys[j + 1]
    f11, f21, f12, f22 = (float(grid[i, j]), float(grid[i + 1, j]), float(grid[i, j + 1]),
                          float(grid[i + 1, j + 1]))
    return (f11 * (x2 - x) * (y2 - y) + f21 * (x - x1) * (y2 - y) + f12 * (x2 - x) * (y - y1)
            + f22 * (x - x1) * (y - y1)) / ((x2 - x1) * (y2 - y1))


def bilinear_grad_at(grid, x0, y0, cell, x, y):
    """(df/dx, df/dy) of the textbook bilinear interpolant, differentiated by hand."""
    nx, ny = grid.shape
    xs, ys = grid_nodes(x0, y0, cell, nx, ny)
    i, j = _bracket(xs, x), _bracket(ys, y)
    x1, x2, y1, y2 = xs[i], xs[i + 1], ys[j], ys[j + 1]
    f11, f21, f12, f22 = (float(grid[i, j]), float(grid[i + 1, j]), float(grid[i, j + 1]),
                          float(grid[i + 1, j + 1]))
    area = (x2 - x1) * (y2 - y1)
    gx = (-f11 * (y2 - y) + f21 * (y2 - y) - f12 * (y - y1) + f22 * (y - y1)) / area
    gy = (-f11 * (x2 - x) - f21 * (x - x1) + f12 * (x2 - x) + f22 * (x - x1)) / area
    return gx, gy


def nearest_node_at(x0, y0, cell, nx, ny, x, y):
    """The node (i, j) nearest (x, y) in Euclidean distance, by a search over every node."""
    xs, ys = grid_nodes(x0, y0, cell, nx, ny)
    best, arg = math.inf, None
    for i, xn in enumerate(xs):
        for j, yn in enumerate(ys):
            d = (x - xn) ** 2 + (y - yn) ** 2
            if d < best:
                best, arg = d, (i, j)
    return arg


# =========================================================================================================
# Tiled multi-pass state: a dict of nodes with max-semantics and a pool of tiles of 32 x 32 nodes
# =========================================================================================================
class TilePool:
    """What the tile pool means: per node a plastic sinkage and a largest pressure, both 0 on virgin soil and
    only ever raised (max); memory comes in tiles of 32 x 32 nodes; a write into a tile not yet held when
    ``capacity`` tiles are held is dropped and reported (False).  Values are stored as float32."""

    def __init__(self, capacity):
        self.capacity = capacity
        self.tiles = []                      # tiles held, in the order they were first written
        self.nodes = {}                      # (i, j) -> [rut, p_max]

    def write_max(self, i, j, z, p):
        tile = (i // 32, j // 32)
        if tile not in self.tiles:
            if len(self.tiles) >= self.capacity:
                return False
            self.tiles.append(tile)
        old = self.nodes.get((i, j), [0.0, 0.0])
        self.nodes[(i, j)] = [max(old[0], float(np.float32(z))), max(old[1], float(np.float32(p)))]
        return True

    def value(self, i, j, which=0):
        return self.nodes.get((i, j), [0.0, 0.0])[which]

    def bilinear(self, i, j, tx, ty, which=0):
        v = self.value
        return ((1 - tx) * (1 - ty) * v(i, j, which) + tx * (1 - ty) * v(i + 1, j, which)
                + (1 - tx) * ty * v(i, j + 1, which) + tx * ty * v(i + 1, j + 1, which))

    def dense(self, shape, which=0):
        out = np.zeros(shape)
        for (i, j), vals in self.nodes.items():
            if i < shape[0] and j < shape[1]:
                out[i, j] = vals[which]
        return out


# =========================================================================================================
# Hull + wheels: 16 unknowns from the momentum balances (Newton-Euler) and the wheels' path equations
# =========================================================================================================
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def hull_accelerations(m_hull, inertia, m_wheel, R, omega, F_hull, T_hull, r, d, dd, qd, Q, F_wheel):
    """CG acceleration A (body frame), angular acceleration alpha (body) and wheel coordinate accelerations
    qdd (10,) of a rigid hull carrying 10 point-mass wheels on curves c_k(q_k) fixed in the hull frame.

    Unknowns x = (A, alpha, qdd).  Wheel k's acceleration (body components, rotating frame):
        a_k = A + alpha x r_k + omega x (omega x r_k) + 2 omega x (d_k qd_k) + dd_k qd_k^2 + d_k qdd_k,
    linear in x: a_k = J_k x + b_k.  Equations (body frame):
        linear momentum:  m_hull A + sum_k m_k a_k = R^T F_hull + sum_k R^T F_wheel_k
        angular momentum about the CG: I alpha + omega x (I omega) + sum_k r_k x m_k a_k
                                       = T_hull + sum_k r_k x R^T F_wheel_k
        path of wheel k (virtual work along dc/dq): d_k . (m_k a_k - R^T F_wheel_k) = Q_k
    """
    I = np.diag(np.asarray(inertia, dtype=float))
    om = np.asarray(omega, dtype=float)
    R = np.asarray(R, dtype=float)
    n = len(m_wheel)
    N = 6 + n
    M = np.zeros((N, N))
    rhs = np.zeros(N)
    rhs[0:3] = R.T @ np.asarray(F_hull, dtype=float)
    rhs[3:6] = np.asarray(T_hull, dtype=float) - _cross(om, I @ om)
    M[0:3, 0:3] = m_hull * np.eye(3)
    M[3:6, 3:6] = I
    for k in range(n):
        rk, dk, ddk = (np.asarray(v[k], dtype=float) for v in (r, d, dd))
        m = float(m_wheel[k])
        fb = R.T @ np.asarray(F_wheel[k], dtype=float)
        # a_k = J x + bias: columns of J for A (identity), alpha (alpha x r = -[r]x alpha), qdd_k (d_k)
        J = np.zeros((3, N))
        J[:, 0:3] = np.eye(3)
        for c in range(3):
            e = np.zeros(3)
            e[c] = 1.0
            J[:, 3 + c] = _cross(e, rk)
        J[:, 6 + k] = dk
        bias = _cross(om, _cross(om, rk)) + 2.0 * _cross(om, dk * qd[k]) + ddk * qd[k] ** 2
        # linear momentum
        M[0:3] += m * J
        rhs[0:3] += fb - m * bias
        # angular momentum: r x m a_k  (r x (J x) row by row)
        for c in range(N):
            M[3:6, c] += m * _cross(rk, J[:, c])
        rhs[3:6] += _cross(rk, fb) - m * _cross(rk, bias)
        # path equation: d . m a = Q + d . fb
        M[6 + k] = m * (dk @ J)
        rhs[6 + k] = Q[k] + dk @ fb - m * (dk @ bias)
    x = np.linalg.solve(M, rhs)
    return x[0:3], x[3:6], x[6:]


# =========================================================================================================
# Seat point and ISO 2631-1 filters
# =========================================================================================================
def seat_acceleration(A, alpha, omega, s):
    """Acceleration of the body-fixed point s (body frame, no gravity): A + alpha x s + omega x (omega x s)."""
    A, alpha, omega, s = (np.asarray(v, dtype=float) for v in (A, alpha, omega, s))
    return A + _cross(alpha, s) + _cross(omega, _cross(omega, s))


def iso_filter_stream(sos, x):
    """A cascade of biquads [b0 b1 b2 1 a1 a2] run sample by sample from zero state.  Each section is the
    difference equation y[n] = b0 x[n] + b1 x[n-1] + b2 x[n-2] - a1 y[n-1] - a2 y[n-2], realised in direct
    form II transposed: y = b0 x + z1;  z1 <- b1 x - a1 y + z2;  z2 <- b2 x - a2 y."""
    sos = np.asarray(sos, dtype=float)
    z = [[0.0, 0.0] for _ in range(sos.shape[0])]
    out = np.empty(len(x))
    for n, v in enumerate(x):
        u = float(v)
        for k, (b0, b1, b2, a0, a1, a2) in enumerate(sos):
            assert a0 == 1.0
            y = b0 * u + z[k][0]
            z[k][0] = b1 * u - a1 * y + z[k][1]
            z[k][1] = b2 * u - a2 * y
            u = y
        out[n] = u
    return out


def difference_equation(sos, x):
    """The same cascade straight from y[n] = sum b_i x[n-i] - sum a_i y[n-i] (keeps past inputs/outputs)."""
    sig = [float(v) for v in x]
    for b0, b1, b2, _, a1, a2 in np.asarray(sos, dtype=float):
        y = []
        for n in range(len(sig)):
            xm1 = sig[n - 1] if n >= 1 else 0.0
            xm2 = sig[n - 2] if n >= 2 else 0.0
            ym1 = y[n - 1] if n >= 1 else 0.0
            ym2 = y[n - 2] if n >= 2 else 0.0
            y.append(b0 * sig[n] + b1 * xm1 + b2 * xm2 - a1 * ym1 - a2 * ym2)
        sig = y
    return np.array(sig)


# =========================================================================================================
# Env side: reward terms, observation, terrain preview, episode accumulator, pure pursuit
# =========================================================================================================
REWARD_TERMS = ("seat_vertical", "seat_horizontal", "roll_acc", "pitch_acc", "roll_angle", "pitch_angle",
                "effort", "bump_stop")


def reward_terms(iso_ms, roll, pitch, action, stop_impulse, weights, status, tilt, steps_after, max_steps):
    """The env docstring's reward of one vehicle after one control step.

    ``iso_ms`` (6,) mean squares over the step of the weighted x, y, z, roll, pitch, yaw seat accelerations;
    ``roll``, ``pitch`` [rad]; ``action`` (8,); ``stop_impulse`` [N s]; ``weights`` {term: w}; ``status``
    bits; ``steps_after``: the episode's step count including this one.  Returns (terms dict, reward,
    terminated, truncated, (diverged, rollover, off_map))."""
    t = {
        "seat_vertical": -weights["seat_vertical"] * iso_ms[2],
        "seat_horizontal": -weights["seat_horizontal"] * (iso_ms[0] + iso_ms[1]),
        "roll_acc": -weights["roll_acc"] * iso_ms[3],
        "pitch_acc": -weights["pitch_acc"] * iso_ms[4],
        "roll_angle": -weights["roll_angle"] * roll ** 2,
        "pitch_angle": -weights["pitch_angle"] * pitch ** 2,
        "effort": -weights["effort"] * sum(a * a for a in action) / len(action),
        "bump_stop": -weights["bump_stop"] * stop_impulse / 1000.0,       # [kN s]
    }
    diverged = bool(status & 1) or not all(math.isfinite(v) for v in t.values())
    if diverged:
        t = {k: 0.0 for k in t}
    rollover = abs(roll) > tilt or abs(pitch) > tilt
    off_map = bool(status & 2)
    term = diverged or rollover or off_map
    trunc = steps_after >= max_steps and not term
    return t, sum(t.values()), term, trunc, (diverged, rollover, off_map)


def base_observation(vz, roll, pitch, roll_rate, pitch_rate, seat_acc, forward_speed, stroke, stroke_rate,
                     act_force, fmax):
    """Columns 0..36 of the observation, in the order and scaling of the table in ``tracked_env.env``."""
    o = [vz / 1.0, roll / 0.2, pitch / 0.2, roll_rate / 1.0, pitch_rate / 1.0]
    o += [a / 5.0 for a in seat_acc]
    o += [forward_speed / 10.0]
    o += [s / 0.1 for s in stroke]
    o += [s / 0.5 for s in stroke_rate]
    o += [f / fmax for f in act_force]
    return np.array(o)


def preview(x, y, z_cg, yaw, ground_z, x_first, gauge, n_points, step_m, elevation, rut, x0, y0, cell,
            rut_cell=None):
    """Surface height (original less the rut) ahead of the left (+y) and right track, relative to the hull's
    ground line (z_cg + ground_z), at the points x_first + (i+1) step_m ahead of the CG along the heading;
    0 off the map.  ``rut`` on its own grid of ``rut_cell`` [m] (default ``cell``), the same origin.
    Returns (2 n_points,): left points then right."""
    rut_cell = cell if rut_cell is None else rut_cell
    res = []
    ex, ey = math.cos(yaw), math.sin(yaw)              # heading
    lx, ly = -math.sin(yaw), math.cos(yaw)             # left
    for side in (+1.0, -1.0):
        for i in range(n_points):
            d = x_first + (i + 1) * step_m
            px = x + d * ex + side * 0.5 * gauge * lx
            py = y + d * ey + side * 0.5 * gauge * ly
            h = bilinear_at(elevation, x0, y0, cell, px, py)
            res.append(0.0 if h is None else h - bilinear_at(rut, x0, y0, rut_cell, px, py) - (z_cg + ground_z))
    return np.array(res)


def episode_metrics(ms, q4, roll, pitch, energy, skip, n1, dt):
    """ISO 2631-1 episode metrics from per-step mean squares ``ms`` (k, 6), fourth-power sums ``q4`` (k, 6),
    angles (k,), actuator energy (k,), diverged flags (k,) (their ms, q4 and angles count as zero).

    a_w = sqrt(mean ms); VDV = (sum q4)^(1/4); MTVV = max over time of the 1 s running r.m.s. = sqrt of the
    mean of the last n1 step mean squares.  While fewer than n1 steps exist the running mean is taken over
    the steps there are (the accumulator's convention; ISO's Eq. 2 integrates over a full 1 s window)."""
    ms = np.where(np.asarray(skip)[:, None], 0.0, ms)
    q4 = np.where(np.asarray(skip)[:, None], 0.0, q4)
    roll = np.where(skip, 0.0, roll)
    pitch = np.where(skip, 0.0, pitch)
    k = len(ms)
    out = {}
    for a, ax in enumerate(("x", "y", "z", "roll", "pitch", "yaw")):
        out[f"a_w_{ax}"] = math.sqrt(sum(ms[:, a]) / k)
        out[f"vdv_{ax}"] = sum(q4[:, a]) ** 0.25
        best = 0.0
        for t in range(1, k + 1):
            window = ms[max(0, t - n1):t, a]
            best = max(best, sum(window) / len(window))
        out[f"mtvv_{ax}"] = math.sqrt(best)
    out["roll_rms_rad"] = math.sqrt(sum(r * r for r in roll) / k)
    out["pitch_rms_rad"] = math.sqrt(sum(p * p for p in pitch) / k)
    out["actuator_energy_j"] = float(sum(energy))
    out["steps"] = k
    out["seconds"] = k * dt
    return out


def _closest_on_segment(p, a, b):
    d = b - a
    l2 = d @ d
    t = 0.0 if l2 == 0 else min(max(((p - a) @ d) / l2, 0.0), 1.0)
    q = a + t * d
    return t, (p - q) @ (p - q)


def pure_pursuit(x, y, yaw, speed, path, start, lookahead, closed):
    """Coulter's pure pursuit on a polyline: the nearest point of the path (segments from ``start`` on), the
    goal = the first point of the path beyond it at distance ``lookahead`` from the vehicle (the path's end
    point if the path ends first), and the yaw rate 2 v sin(alpha) / l_d of the arc through the goal, alpha
    the goal's bearing relative to the heading.  Returns (yaw rate, nearest segment, squared distance)."""
    path = np.asarray(path, dtype=float)
    p = np.array([x, y])
    n = len(path)
    n_seg = n if closed else n - 1
    segs = [(start + m) % n_seg for m in range(min(n_seg, 50))]
    best = min(((_closest_on_segment(p, path[k], path[(k + 1) % n])[1], m, k) for m, k in enumerate(segs)))
    k = best[2]
    t0 = _closest_on_segment(p, path[k], path[(k + 1) % n])[0]
    goal = path[n - 1]
    for m in range(n_seg):
        a, b = path[k], path[(k + 1) % n]
        # |a + s (b - a) - p| = L  ->  quadratic in s; the first root at or after t0 on this segment
        dv, f = b - a, a - p
        qa, qb, qc = dv @ dv, 2 * (f @ dv), f @ f - lookahead ** 2
        disc = qb * qb - 4 * qa * qc
        roots = [] if (qa <= 0 or disc < 0) else sorted([(-qb - math.sqrt(disc)) / (2 * qa),
                                                         (-qb + math.sqrt(disc)) / (2 * qa)])
        hit = [s for s in roots if t0 <= s <= 1.0]
        if hit:
            goal = a + hit[0] * dv
            break
        t0 = 0.0
        k += 1
        if k >= n_seg:
            if not closed:
                break
            k = 0
    alpha = math.atan2(goal[1] - y, goal[0] - x) - yaw
    alpha = math.atan2(math.sin(alpha), math.cos(alpha))
    ld = math.hypot(goal[0] - x, goal[1] - y)
    w = 0.0 if ld < 1e-6 else 2.0 * speed * math.sin(alpha) / ld
    return w, best[2], best[0]


# =========================================================================================================
# Vehicle geometry: wheel centres and vertices from the wheel coordinates (VehicleParams' definitions)
# =========================================================================================================
def wheel_centres_body(vp, q):
    """Body-frame (x, y, z) of the 10 wheel centres [side*5 + wheel] from the coordinates q (10,).

    Wheels 0..3: trailing arms of length ``arm_length`` from a pivot; q = arm angle below the rearward
    horizontal; at q = ``arm_angle_static`` the centre is the static one (x = road_wheel_x, z = ground_z +
    wheel_radius), so the pivot is that centre plus arm_length (cos, sin)(arm_angle_static).  Wheel 4: the
    static rear centre moved by q [m] along the tensioner direction (rearward and down at
    ``tensioner_angle``).  Side 0 at y = +gauge/2."""
    out = np.zeros((10, 3))
    L = vp.arm_length
    a0 = vp.arm_angle_static
    for s in range(2):
        yside = 0.5 * vp.track_gauge * (1 if s == 0 else -1)
        for w in range(5):
            k = 5 * s + w
            if w < 4:
                pivx = vp.road_wheel_x[w] + L * math.cos(a0)
                pivz = vp.ground_z + vp.wheel_radius + L * math.sin(a0)
                out[k] = [pivx - L * math.cos(q[k]), yside, pivz - L * math.sin(q[k])]
            else:
                ta = vp.tensioner_angle
                out[k] = [vp.rear_wheel_x - q[k] * math.cos(ta), yside,
                          vp.ground_z + vp.rear_wheel_radius - q[k] * math.sin(ta)]
    return out


def quat_matrix(qw, qx, qy, qz):
    """Rotation matrix of the unit quaternion (w, x, y, z) (body -> world)."""
    return np.array([
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
        [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
        [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)]])


# =========================================================================================================
# Substep phases (issue 11 item 7): running gear, track geometry and tension, drive, hull loads and
# integration, soil at the nodes, bearing fractions.  Written from VehicleParams' fields and the phase
# modules' docstrings; inputs per vehicle from ``VehicleParams`` (no packed vector).
# =========================================================================================================
G_STD = 9.81


def _table(xs, ys, x):
    """Piecewise-linear table y(x): the first value below the table, the last segment extended beyond."""
    xs, ys = list(xs), list(ys)
    if x <= xs[0]:
        return ys[0]
    for k in range(len(xs) - 1):
        if x <= xs[k + 1]:
            break
    # k is the segment holding x, or the last segment (extrapolation)
    t = (x - xs[k]) / (xs[k + 1] - xs[k])
    return (1.0 - t) * ys[k] + t * ys[k + 1]


def progressive_stop(e, e_rate, k, e_ref, c):
    """Bump / rebound stop: F = k e (1 + (e/e_ref)^2) + c de/dt while compressed (e > 0); a stop pushes,
    never pulls (F >= 0)."""
    if not e > 0.0:
        return 0.0
    return max(0.0, k * e + k * e ** 3 / e_ref ** 2 + c * e_rate)


def static_wheel_centres(vp):
    """(5, 2) hull (x, z) of the static wheel centres: on the static track line plus the radius."""
    xs = list(vp.road_wheel_x) + [vp.rear_wheel_x]
    r = [vp.wheel_radius] * 4 + [vp.rear_wheel_radius]
    return np.array([[xs[w], vp.ground_z + r[w]] for w in range(5)])


def running_gear(vp, q, qd, act_force, act_cmd, dt):
    """The running-gear phase of one substep for vehicle ``vp``.

    ``q``, ``qd`` (10,) wheel coordinates [side*5 + wheel] (arm angle below the rearward horizontal [rad] /
    tensioner travel [m]); ``act_force`` (8,) actuator forces [N] before the step; ``act_cmd`` (8,) commands
    as fractions of ``actuator_force_max``; ``dt`` [s].  Returns a dict: ``c``, ``dc``, ``ddc`` (10, 2) hull
    (x, z) centre and its first and second derivatives by q; ``stroke``, ``stroke_rate`` (10,); ``Q`` (10,)
    generalized forces; ``act`` (8,) actuator forces after the step; ``stops`` the sum of stop forces [N];
    ``power`` sum |F v| of the actuators [W]; ``Q_scale`` (10,) sum of the magnitudes of Q's terms."""
    c0 = static_wheel_centres(vp)
    L = vp.arm_length
    a0 = vp.arm_angle_static
    ta = vp.tensioner_angle
    u = np.array([-math.cos(ta), -math.sin(ta)])           # rearward and down
    tau_a = 1.0 / (2.0 * math.pi * vp.actuator_bandwidth)  # first-order lag of corner f: tau = 1/(2 pi f)
    lag = 1.0 - math.exp(-dt / tau_a)                       # exact discretisation of df/dt = (f_c - f)/tau
    stop = (vp.stop_stiffness, vp.stop_e_ref, vp.stop_damping)
    res = {k: np.zeros((10, 2)) for k in ("c", "dc", "ddc")}
    res.update({k: np.zeros(10) for k in ("stroke", "stroke_rate", "Q", "Q_scale")})
    res["act"] = np.zeros(8)
    stops = power = 0.0
    for s in range(2):
        for w in range(5):
            k = 5 * s + w
            if w < 4:
                pivot = c0[w] + L * np.array([math.cos(a0), math.sin(a0)])
                ang = q[k]
                # c(q) = pivot - L (cos q, sin q); differentiate twice
                c = pivot - L * np.array([math.cos(ang), math.sin(ang)])
                dc = L * np.array([math.sin(ang), -math.cos(ang)])
                ddc = L * np.array([math.cos(ang), math.sin(ang)])
                stroke = c[1] - c0[w][1]
                rate = dc[1] * qd[k]
                # vertical forces on the wheel (+ up): damper, stops, actuator
                fd = 0.0
                if vp.damper_stations[w] > 0.5:
                    if rate > 0:
                        fd = -_table(vp.damper_velocity, vp.damper_force_bump, abs(rate))
                    elif rate < 0:
                        fd = _table(vp.damper_velocity, vp.damper_force_rebound, abs(rate))
                f_bump = progressive_stop(stroke - vp.bump_travel, rate, *stop)
                f_reb = progressive_stop(-vp.rebound_travel - stroke, -rate, *stop)
                a = 4 * s + w
                f_cmd = min(1.0, max(-1.0, act_cmd[a])) * vp.actuator_force_max
                f_act = act_force[a] + lag * (f_cmd - act_force[a])
                res["act"][a] = f_act
                fv = fd - f_bump + f_reb - f_act
                tors = vp.torsion_preload[w] + vp.torsion_rate[w] * (a0 - ang)
                Qk = tors + fv * dc[1]
                scale = (abs(vp.torsion_preload[w]) + abs(vp.torsion_rate[w] * (a0 - ang))
                         + (abs(fd) + f_bump + f_reb + abs(f_act)) * abs(dc[1]))
                stops += f_bump + f_reb
                power += abs(f_act * rate)
            else:
                c = c0[w] + q[k] * u
                dc = u.copy()
                ddc = np.zeros(2)
                stroke = c[1] - c0[w][1]
                rate = u[1] * qd[k]
                f_t = progressive_stop(q[k] - vp.tensioner_travel, qd[k], *stop)      # tight stop
                f_l = progressive_stop(-vp.tensioner_travel - q[k], -qd[k], *stop)    # slack stop
                pre = vp.tensioner_preload
                Qk = pre - vp.tensioner_stiffness * q[k] - vp.tensioner_damping * qd[k] - f_t + f_l
                scale = (abs(pre) + abs(vp.tensioner_stiffness * q[k]) + abs(vp.tensioner_damping * qd[k])
                         + f_t + f_l)
                stops += f_t + f_l
            res["c"][k], res["dc"][k], res["ddc"][k] = c, dc, ddc
            res["stroke"][k], res["stroke_rate"][k], res["Q"][k], res["Q_scale"][k] = stroke, rate, Qk, scale
    res["stops"], res["power"] = stops, power
    res["weight"] = np.array(([vp.mass_road_wheel] * 4 + [vp.mass_rear_wheel]) * 2) * G_STD
    return res


def track_loop(vp, centres, radii, u):
    """Track geometry of one side and its tension.

    ``centres`` (5, 2) hull (x, z) wheel centres, ``radii`` (5,), ``u`` (4, 4) catenary offsets [span, node]
    along each span's normal (the chord's perpendicular pointing up).  Nodes front to rear: 0..5 evenly on
    the straight front run from the sprocket's lowest point to wheel 0's vertex (lowest point); span k
    from vertex k to vertex k+1 with nodes at chord fractions i/5 plus the offsets; nodes 26, 27 on the rear
    wheel's circle 30 and 60 deg behind its lowest point.  Half lengths: hf toward the sprocket, hr away;
    node 0 has nothing ahead (0); the wrap nodes each stand for a 30 deg arc (hr of node 25 and both halves
    of 26, 27).  Loop length = front run + bottom polyline (nodes 5..25) + straight top run from the rear
    centre to the sprocket centre; tension = k (length - free length) when stretched, else 0, with the free
    length the static loop less T_static / k.  Returns a dict."""
    spr = np.array([vp.sprocket_x, vp.sprocket_z])
    bottom = spr - [0.0, vp.sprocket_radius]
    verts = [np.asarray(centres[w], float) - [0.0, radii[w]] for w in range(5)]
    X = np.zeros((28, 2))
    hf = np.zeros(28)
    hr = np.zeros(28)
    seg_front = np.hypot(*(verts[0] - bottom)) / 5
    for i in range(6):
        X[i] = bottom + (i / 5) * (verts[0] - bottom)
    normals, ds = np.zeros((4, 2)), np.zeros(4)
    for k in range(4):
        a, b = verts[k], verts[k + 1]
        chord = b - a
        n = np.array([chord[1], -chord[0]]) / np.hypot(*chord)
        if n[1] < 0:
            n = -n
        normals[k], ds[k] = n, np.hypot(*chord) / 5
        for i in range(6):
            off = u[k][i - 1] if 1 <= i <= 4 else 0.0
            X[5 + 5 * k + i] = a + (i / 5) * chord + off * n
    r4 = radii[4]
    for m, ang in enumerate((math.pi / 6, math.pi / 3)):
        X[26 + m] = np.asarray(centres[4], float) + r4 * np.array([-math.sin(ang), -math.cos(ang)])
    # half segment lengths: the segment between nodes i and i+1 belongs half to each, except what the wheels'
    # patches cover: the flat shoe, half a pitch either side of each wheel vertex (nodes 5, 10, ..., 25), which
    # belongs to the vertex node whatever the spacing
    seg = [seg_front] * 5 + [ds[k] for k in range(4) for _ in range(5)] + [r4 * math.pi / 6] * 2
    for i in range(27):
        hr[i] = 0.5 * seg[i]
        hf[i + 1] = 0.5 * seg[i]
    hr[27] = 0.5 * r4 * math.pi / 6
    # arc length along the track from node 0 and each vertex's patch on the runs next to it
    s_at = np.concatenate([[0.0], np.cumsum(seg)])
    half = 0.5 * vp.shoe_pitch
    patches = []
    for w in range(5):
        v = 5 + 5 * w
        ahead = min(half, 2.5 * seg[v - 1])
        behind = min(half, 2.5 * seg[v]) if v < 25 else min(half, seg[v])
        patches.append((s_at[v] - ahead, s_at[v] + behind, v))
    for i in range(28):
        lo_f, hi_f = s_at[i] - hf[i], s_at[i]
        lo_r, hi_r = s_at[i], s_at[i] + hr[i]
        for a, b_, v in patches:
            if i == v:
                hf[i] = max(hf[i], s_at[i] - a)
                hr[i] = max(hr[i], b_ - s_at[i])
                continue
            # the part of each half inside another node's patch
            hf[i] -= max(0.0, min(hi_f, b_) - max(lo_f, a))
            hr[i] -= max(0.0, min(hi_r, b_) - max(lo_r, a))
        hf[i], hr[i] = max(hf[i], 0.0), max(hr[i], 0.0)
    length = np.hypot(*(verts[0] - bottom))
    for i in range(5, 25):
        length += np.hypot(*(X[i + 1] - X[i]))
    length += np.hypot(*(spr - np.asarray(centres[4], float)))
    k = 1.0 / (1.0 / vp.track_stiffness + 1.0 / vp.track_recoil_stiffness)   # loop and recoil spring in series
    free = track_loop_static(vp) + vp.track_length_offset - vp.track_tension_static / k
    T = k * (length - free) if length > free else 0.0
    return {"x": X[:, 0], "z": X[:, 1], "hf": hf, "hr": hr, "T": T, "Tn": max(T, 100.0), "length": length,
            "free": free, "normals": normals, "ds": ds, "bottom": bottom, "vertex0": verts[0]}


def track_loop_static(vp):
    """The loop length of ``track_loop``'s path model at the static design position (no offsets)."""
    c = static_wheel_centres(vp)
    r = [vp.wheel_radius] * 4 + [vp.rear_wheel_radius]
    v = [c[w] - [0.0, r[w]] for w in range(5)]
    spr = np.array([vp.sprocket_x, vp.sprocket_z])
    length = np.hypot(*(v[0] - (spr - [0.0, vp.sprocket_radius])))
    length += sum(np.hypot(*(v[w + 1] - v[w])) for w in range(4))
    return length + np.hypot(*(spr - c[4]))


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def segment_tensions(T, X, centres, spr, fl):
    """Tensions of one side's track with the ground shear ``fl`` (28,) [N] on the belt nodes (along the belt,
    + rearward), as a linear system: unknowns the sprocket entry tension, the 27 node-to-node segments and
    the top run; equations: each node's balance along the belt (the segment behind less the one ahead
    equals -fl), and the length-weighted mean over the front run (nodes 0..5 as one run), the bottom run
    (nodes 5..25) and the top run (rear centre -> sprocket centre) equal to T.  Returns (t_spr, t_seg (27,),
    t_top), none below 0."""
    X = np.asarray(X, float)
    n_seg = X.shape[0] - 1
    nu = n_seg + 2                       # 0: sprocket entry, 1..27: segments, 28: top run
    A = np.zeros((X.shape[0] + 1, nu))
    rhs = np.zeros(X.shape[0] + 1)
    for j in range(X.shape[0]):
        ahead = 0 if j == 0 else j        # unknown index of the segment ahead of node j
        behind = j + 1                    # ... behind it (the last node's: the top run)
        A[j, behind] += 1.0
        A[j, ahead] -= 1.0
        rhs[j] = -fl[j]
    lf = np.linalg.norm(X[5] - X[0]) / 5.0
    lengths = np.zeros(nu)
    for j in range(5):
        lengths[1 + j] = lf
    for j in range(5, 25):
        lengths[1 + j] = np.linalg.norm(X[j + 1] - X[j])
    lengths[-1] = np.linalg.norm(np.asarray(spr, float) - np.asarray(centres[4], float))
    A[-1] = lengths / lengths.sum()
    rhs[-1] = T
    sol = np.linalg.solve(A, rhs)
    # a belt cannot push: where the mean would leave a segment in compression, lift the whole distribution
    # until the slackest segment carries nothing (the node balances, the differences, are kept)
    sol += max(0.0, -sol.min())
    return sol[0], sol[1:-1], sol[-1]


def tension_forces(T, X, centres, spr, R, y_side, fl=None):
    """Forces of the track tension of one side, from the node positions ``X`` (28, 2) hull (x, z), wheel
    ``centres`` (5, 2) and sprocket centre ``spr`` (2,); ``T`` [N] the mean tension, ``fl`` (28,) the
    ground's shear on the belt nodes (None: none, the tension is T everywhere).

    The track pulls each wheel (at its vertex node 5 + 5w) along both track segments leaving it, each with its
    own tension (``segment_tensions``, floored at 0): wheel 0 toward the sprocket's lowest point (node 0;
    the front run's tension next to the wheel) and node 6; wheels 1..3 toward their two neighbouring nodes;
    wheel 4 toward node 24 and along the top run (rear centre -> sprocket centre).  The interior nodes next
    to a wheel are pulled back toward it: the hull takes that reaction at the node.  The sprocket (hull, at
    its centre) is pulled along the front run (its entry tension) toward wheel 0's vertex and along the top
    run toward the rear centre.  Returns (Fw (5, 3) world per wheel, Fh (3,) world, Th (3,) body torque
    about the CG, run_z (5,) world z of the front-run pull on wheel 0 and of the top-run pull on wheel 4)."""
    R = np.asarray(R, float)
    fl = np.zeros(X.shape[0]) if fl is None else np.asarray(fl, float)
    t_spr, t_seg, t_top = segment_tensions(T, X, centres, spr, fl)

    def world(e):                                     # hull x-z vector -> world
        return R @ np.array([e[0], 0.0, e[1]])

    Fw, Fh, Th, run_z = np.zeros((5, 3)), np.zeros(3), np.zeros(3), np.zeros(5)

    def on_hull(point, e):
        f = world(e)
        Fh[:] += f
        Th[:] += np.cross([point[0], y_side, point[1]], R.T @ f)

    spr = np.asarray(spr, float)
    for w in range(5):
        i = 5 + 5 * w
        v = X[i]
        ahead = X[0] if w == 0 else X[i - 1]
        e_a = t_seg[i - 1] * _unit(ahead - v)
        if w == 4:
            e_b = t_top * _unit(spr - np.asarray(centres[4], float))
        else:
            e_b = t_seg[i] * _unit(X[i + 1] - v)
        Fw[w] = world(e_a) + world(e_b)
        if w == 0:
            run_z[w] = world(e_a)[2]
        if w == 4:
            run_z[w] = world(e_b)[2]
        if w > 0:
            on_hull(ahead, -e_a)
        if w < 4:
            on_hull(X[i + 1], -e_b)
    on_hull(spr, t_spr * _unit(X[5] - X[0]) + t_top * _unit(np.asarray(centres[4], float) - spr))
    return Fw, Fh, Th, run_z


def engine_torque_limit(vp, w_left, w_right):
    """Per-sprocket drive torque limit [N m]: the engine at ratio * mean |sprocket speed| (held at the map's
    lowest speed while the clutch slips; a gear that would over-speed the engine is not available), its
    full-load torque times the ratio through the gear giving the most, times the efficiency, shared by two
    sprockets; at most ``drive_torque_max``."""
    wm = abs(0.5 * (w_left + w_right))
    best = 0.0
    for ratio in vp.gear_ratios:
        we = ratio * wm
        if we > vp.engine_speed[-1]:
            continue
        we = max(we, vp.engine_speed[0])
        best = max(best, float(np.interp(we, vp.engine_speed, vp.engine_torque)) * ratio)
    return min(vp.drive_torque_max, vp.drivetrain_efficiency * best / 2.0)


def drive(vp, mode, w, integ, belt_force, speed, yaw_rate, w_prescribed, dt):
    """The sprocket drive of both sides.  ``w``, ``integ``, ``belt_force`` (2,) sprocket speeds [rad/s],
    integrators [rad], ground shear along the belt [N]; commands speed [m/s], yaw rate [rad/s], prescribed
    sprocket speed [rad/s].  Side 0 at y = +gauge/2.

    Belt load torque = r_s * belt_force - c_track w.  Modes 0/1: target w = (v - yaw_rate y)/r_s; PI
    torque kp e + ki (integ + e dt) limited to [-tq_max, hi] (hi = tq_max, or the engine limit in mode 1);
    the integrator advances only when the torque is within the limits (anti-windup); w' = (tq + load)/J.
    Mode 2: the drive holds w at the prescribed speed (tq = -load); mode 3: tq = 0, w' = load / J.  The
    hull takes the reactions of the drive and the internal loss, -(tq - c_track w), in pitch (the ground's part of
    the belt's torque reaches the hull as the tension of the front and top runs at the sprocket's centre,
    ``tension_forces``; without the tight side, ``track_tight_side`` = 0, the shear acts on the hull at the nodes
    and the hull takes -r_s belt_force as well).  Returns
    dict with tq, wdot, integ, w (speeds after the phase) and the hull pitch torque added."""
    rs = vp.sprocket_radius
    J = (vp.sprocket_inertia + vp.track_mass * rs ** 2 + 4 * vp.road_wheel_spin_inertia * (rs / vp.wheel_radius) ** 2
         + vp.rear_wheel_spin_inertia * (rs / vp.rear_wheel_radius) ** 2)
    res = {"tq": np.zeros(2), "wdot": np.zeros(2), "integ": np.array(integ, float), "w": np.array(w, float),
           "pitch": 0.0}
    hi = vp.drive_torque_max if mode != 1 else engine_torque_limit(vp, w[0], w[1])
    for s in range(2):
        y = 0.5 * vp.track_gauge * (1 if s == 0 else -1)
        load = rs * belt_force[s] - vp.track_internal_damping * w[s]
        if mode == 2:
            tq = -load
            res["w"][s] = w_prescribed
        elif mode == 3:
            tq = 0.0
            res["wdot"][s] = load / J
        else:
            e = (speed - yaw_rate * y) / rs - w[s]
            cand = integ[s] + e * dt
            tq = vp.driver_kp * e + vp.driver_ki * cand
            if tq > hi:
                tq = hi
            elif tq < -vp.drive_torque_max:
                tq = -vp.drive_torque_max
            else:
                res["integ"][s] = cand
            res["wdot"][s] = (tq + load) / J
        res["tq"][s] = tq
        res["pitch"] -= tq - vp.track_internal_damping * w[s]
        if vp.track_tight_side < 0.5:
            res["pitch"] -= rs * belt_force[s]      # without the tight side the shear acts on the hull at the nodes
    res["J"] = J
    return res


def hamilton(p, q):
    """Quaternion product p q, (w, x, y, z)."""
    pw, pv = p[0], np.asarray(p[1:], float)
    qw, qv = q[0], np.asarray(q[1:], float)
    return np.concatenate([[pw * qw - pv @ qv], pw * qv + qw * pv + np.cross(pv, qv)])


def integrate(pos, quat, vel, omega, q, qd, w_spr, a_spr, A_body, alpha, qdd, wdot, R, mode, dt):
    """Semi-implicit (symplectic) Euler over dt: velocities first (world CG acceleration R A, body alpha,
    qdd, sprocket wdot unless mode 2 prescribes the speed), then positions with the new velocities; the
    quaternion by q' = 1/2 q (0, omega_body), renormalised.  Returns the new values and R A."""
    a_w = np.asarray(R, float) @ A_body
    vel = vel + a_w * dt
    omega = omega + np.asarray(alpha, float) * dt
    pos = pos + vel * dt
    qn = np.asarray(quat, float) + 0.5 * dt * hamilton(quat, np.concatenate([[0.0], omega]))
    qn = qn / np.linalg.norm(qn)
    qd = qd + np.asarray(qdd, float) * dt
    q = q + qd * dt
    if mode != 2:
        w_spr = w_spr + np.asarray(wdot, float) * dt
    a_spr = a_spr + w_spr * dt
    return dict(pos=pos, quat=qn, vel=vel, omega=omega, q=q, qd=qd, w=w_spr, angle=a_spr, a_world=a_w)


def horizontal_heading(R):
    """Unit horizontal projections of the body x and y axes (world): (hx, hy), (eyx, eyy)."""
    R = np.asarray(R, float)
    ex = R[:2, 0] / np.hypot(R[0, 0], R[1, 0])
    ey = R[:2, 1] / np.hypot(R[0, 1], R[1, 1])
    return ex[0], ex[1], ey[0], ey[1]


def bearing_fraction(p, delta, delta_down, k_u, rigid, beta):
    """Pressure-bearing fraction of a node's downstream half segment (its mean pressure / the node's).

    Moving, the soil downstream of the node was compacted to the node's depth less the elastic p/k_u; the
    track's sinkage along the half segment falls linearly by D = (delta - delta_down)/2; the pressure follows
    the reload line p - k_u * rise, clipped at zero.  Its mean over the half segment is integrated exactly
    (trapezoids with the kink as a node), blended with 1 (at rest) by beta.  No unloading on a rigid
    surface, at a node without pressure, or where the track does not rise downstream."""
    if p <= 0.0 or rigid or beta <= 0.0:
        return 1.0
    D = 0.5 * (delta - delta_down)
    if D <= 0.0:
        return 1.0
    e = p / k_u
    s = np.array([0.0, min(e, D), D])                 # positions along the half segment, in rise units
    pr = np.maximum(0.0, 1.0 - s / e)
    mean = float(np.sum(0.5 * (pr[1:] + pr[:-1]) * np.diff(s))) / D
    return (1.0 - beta) + beta * mean


def node_soil(R, pos, y_side, xz, u_normals, elevation, soil_at, scale, soils, rut, x0, y0, cell, b,
              ps_prev, dt, v_belt=0.0, rut_cell=None, carry=None, vel=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)):
    """Terrain and soil under the 28 track nodes of one side.

    ``xz`` (28, 2) node positions, hull (x, z); ``u_normals`` (4, 2) span normals (hull x, z);
    ``elevation``, ``soil_at`` (soil index), ``scale`` (factor on the Bekker moduli) and ``rut`` (plastic
    sinkage of the multi-pass state) node grids; ``soils`` a list of ``SoilParams``.  Per node: world
    point pos + R (x, y_side, z); off the map: None; else sinkage delta = surface height (bilinear) -
    node world z; soil of the nearest grid node; k_eq = (k_c / b + k_phi) * scale on soil, k_phi on a rigid
    surface (the pad penalty); rut bilinear where delta > 0 on soil (0 above the surface or rigid); on a
    rigid surface its unit upward normal; for span interior nodes the derivative of delta along the span
    normal (d delta / du = grad h . m_xy - m_z, m the normal in the world); the pressure the belt at the node
    had a step before: ``ps_prev`` (28,) of the previous substep carried along the belt by |v_belt| dt (linear
    between the node and its upstream neighbour, the one before it for v_belt >= 0, at most the whole way);
    pressure ``contact_pressure`` (damping ramped in) and the static ``ps``.

    The rut: ``rut`` is on its own grid of ``rut_cell`` [m] (the memory grid; default ``cell``, the same
    origin).  ``carry`` (28,) the rut record each node left a step before (-1: none), moved with the soil
    under the hull-fixed nodes.  Each node's point moves over the ground at u = vel + R (omega x r) (``vel``
    world, ``omega`` body, r = (x, y_side, z)); of its horizontal part, the component along the heading
    (R's first column, horizontal, normalised) drags the soil along the chain, the sideways one across it.
    Along: rut_cr = c[n] + f (c[up] - c[n]) with c the records (none counted as 0), up the node before it
    (n - 1) for a forward component >= 0, after it otherwise, f = min(1, |u_along| dt / |x_n - x_up|) (hull
    x); the chain's upstream end node has no upstream neighbour: (1 - f) c[n] with the spacing to its one
    neighbour (fresh soil entering).  Across: then rut_cr += min(1, |u_side| dt / (b / 2)) (g - rut_cr), g the
    grid's rut at the node (bilinear; 0 where delta <= 0).  0 on rigid ground.  The node's rut (delta > 0,
    soil): rut_cr if the soil under it has been under the track since it came below the surface, i.e. the
    node has a record (>= 0) and, when f > 0, so has ``up`` (at the end node with f > 0: never); otherwise
    the larger of g and rut_cr."""
    R = np.asarray(R, float)
    rut_cell = cell if rut_cell is None else rut_cell
    carry = np.zeros(28) if carry is None else np.asarray(carry, float)
    res = []
    for n in range(28):
        wpt = np.asarray(pos, float) + R @ np.array([xz[n][0], y_side, xz[n][1]])
        h = bilinear_at(elevation, x0, y0, cell, wpt[0], wpt[1])
        if h is None:
            res.append(None)
            continue
        i, j = nearest_node_at(x0, y0, cell, elevation.shape[0], elevation.shape[1], wpt[0], wpt[1])
        sk = int(soil_at[i, j])
        sp = soils[sk]
        d = h - wpt[2]
        keq = sp.k_phi if sp.rigid else (sp.k_c / b + sp.k_phi) * float(scale[i, j])
        u_pt = np.asarray(vel, float) + R @ np.cross(np.asarray(omega, float), [xz[n][0], y_side, xz[n][1]])
        head = R[:2, 0] / np.linalg.norm(R[:2, 0])
        u_along = float(u_pt[:2] @ head)
        u_side = float(u_pt[:2] @ np.array([-head[1], head[0]]))
        c = np.maximum(carry, 0.0)
        g = 0.0 if (sp.rigid or d <= 0.0) else bilinear_at(rut, x0, y0, rut_cell, wpt[0], wpt[1])
        up = n - 1 if u_along >= 0.0 else n + 1
        has = [carry[k] >= 0.0 for k in range(28)]
        if 0 <= up < 28:
            f = min(1.0, abs(u_along) * dt / abs(xz[n][0] - xz[up][0]))
            cr = c[n] + f * (c[up] - c[n])
            under_track = has[n] and (f == 0.0 or has[up])
        else:
            other = n + 1 if up < 0 else n - 1
            f = min(1.0, abs(u_along) * dt / abs(xz[n][0] - xz[other][0]))
            cr = (1.0 - f) * c[n]
            under_track = has[n] and f == 0.0
        cr += min(1.0, abs(u_side) * dt / (0.5 * b)) * (g - cr)
        cr = 0.0 if sp.rigid else cr
        rr = 0.0 if (sp.rigid or d <= 0.0) else (cr if under_track else max(g, cr))
        # Wong's reload line: k_u = k_0 + A_u z_u with z_u from the rut (a pad: its penalty); a node above its
        # rut (no pressure now) takes the line's stiffness at the rut's depth, k_0 + A_u rut
        if sp.rigid:
            ku = keq
        elif d > rr:
            ku = reload_stiffness(rr, sp.n, keq, sp.k_unload, sp.A_u)
        else:
            ku = sp.k_unload + sp.A_u * rr
        r = dict(soil=sk, delta=d, rut=rr, rut_cr=cr, n_exp=sp.n, k_eq=keq, k_u=ku, rigid=float(sp.rigid),
                 damp=sp.damping, coh=sp.c, tan_phi=math.tan(sp.phi), k_shear=sp.K,
                 k_u0=keq if sp.rigid else sp.k_unload, a_u=0.0 if sp.rigid else sp.A_u,
                 j_rep=0.0 if sp.rigid else sp.shear_reload)
        gx, gy = bilinear_grad_at(elevation, x0, y0, cell, wpt[0], wpt[1])
        if sp.rigid:
            nrm = np.array([-gx, -gy, 1.0]) / math.sqrt(gx * gx + gy * gy + 1.0)
            r.update(gnx=nrm[0], gny=nrm[1], gnz=nrm[2])
        if 5 < n < 25 and n % 5 != 0:
            k = (n - 5) // 5
            m = R @ np.array([u_normals[k][0], 0.0, u_normals[k][1]])
            r["ddu"] = gx * m[0] + gy * m[1] - m[2]
        up = n - 1 if v_belt >= 0.0 else n + 1
        pp = ps_prev[n]
        if 0 <= up < 28:
            f = min(1.0, abs(v_belt) * dt / math.hypot(xz[n][0] - xz[up][0], xz[n][1] - xz[up][1]))
            pp = (1.0 - f) * ps_prev[n] + f * ps_prev[up]
        p, ps, yld = contact_pressure(d, rr, sp.n, keq, ku, sp.rigid, sp.damping, pp, dt)
        r.update(p=p, ps=ps, pl=ps, ps_prev=pp, yld=float(yld),
                 dpdd=soil_pressure(d, rr, sp.n, keq, ku, sp.rigid)[1])
        res.append(r)
    return res


# =========================================================================================================
# Contact: the soil's forces on one side's track nodes, shear transport and the multi-pass write
# =========================================================================================================
def rut_write_points(x, y, lateral, half_width, x0, y0, cell, nx, ny):
    """Grid nodes the multi-pass write at the world point (x, y) touches: one sample every grid cell across
    the track width along the hull's horizontal lateral unit vector, at the offsets m cell with |m| cell <=
    half_width (m = ..., -1, 0, 1, ... in that order, from -lateral to +lateral), each taken to its nearest
    grid node (ties to the higher index); samples whose nearest node lies outside the grid are skipped."""
    out = []
    m_max = int(half_width / cell) + 2
    for m in range(-m_max, m_max + 1):
        if abs(m) * cell > half_width:
            continue
        xx = x + m * cell * lateral[0]
        yy = y + m * cell * lateral[1]
        i = math.floor((xx - x0) / cell + 0.5)
        j = math.floor((yy - y0) / cell + 0.5)
        if 0 <= i < nx and 0 <= j < ny:
            out.append((i, j))
    return out


def _inward_normal(a, b):
    """Unit normal (hull x, z) of the track segment from a to b (walked front to rear) on the wheels' side:
    (dz, -dx) / |d|, which points up on a bottom run that runs rearward."""
    d = np.asarray(b, float) - np.asarray(a, float)
    return np.array([d[1], -d[0]]) / math.hypot(d[0], d[1])


def node_forces(R, pos, vel, omega, y_side, b, dt, heading, lateral, sprocket_bottom, v_belt, nodes, j_old,
                grid, pool, tight=True, carry_prev=None):
    """Forces of the soil on the 28 track nodes of one side, the shear-displacement transport and the
    multi-pass write (what ``contact.node_forces`` is meant to compute), from the definitions.

    Inputs: ``R`` (3, 3) body->world, ``pos`` (3,) CG [m], ``vel`` (3,) CG velocity (world) [m/s], ``omega``
    (3,) angular velocity (body) [rad/s]; ``y_side`` the side's body y [m]; ``b`` track width [m]; ``dt`` [s];
    ``heading`` / ``lateral`` the hull's horizontal heading and lateral unit vectors (world x, y);
    ``sprocket_bottom`` (Sx, Sz) hull frame [m]; ``v_belt`` belt speed [m/s] (> 0: the bottom run moves
    rearward relative to the hull, i.e. the vehicle drives forward); ``nodes`` 28 dicts keyed by the NODE
    row names (hf, hr, delta, p, yld, soil, k_u, rigid, coh, tan_phi, k_shear, w_front, w_rear, gnx, gny,
    gnz, x, z); ``j_old`` (28, 2) shear displacement of the last substep (along the track, lateral) [m];
    ``grid`` (x0, y0, cell, nx, ny); ``pool`` a ``TilePool`` holding the vehicle's multi-pass state (written
    in place).

    Definitions (layout docstring: node 0 the sprocket bottom, 0..5 the straight front run, node 5 (w + 1)
    the vertex of wheel w, 26 and 27 on the rear wheel's wrap):

    * Walk.  Nodes are visited in the belt's direction of travel: front to rear for v_belt >= 0, rear to
      front otherwise.  Off the map (soil < 0) there is no soil: j = 0, no force.  Ahead of the first loaded
      node (p > 0) of the walk the belt has not touched the soil yet: j = 0 (Wong: j accumulates from the
      first contact point).  From there on j is transported through unloaded gaps too (the belt keeps
      slipping against the soil it first touched), but only loaded nodes carry force.
    * Slip velocity of the belt at node r = (x, y_side, z): v + R (omega x r) + v_belt t, with t the unit
      belt tangent (front -> rear, hull x-z plane, rotated to the world); its components along t and along
      the hull's lateral axis R e_y.
    * Transport, the implicit upwind scheme of dj/dt + |v_b| dj/ds = slip along the walk:
      (j - j_old)/dt + |v_b| (j - j_up)/ds = slip, j_up the value just computed at the upstream node (the
      previous one of the walk).
    * Janosi-Hanamoto: tau = (c + p tan phi)(1 - exp(-|j|/K)), acting against the vector j = j_long t +
      j_lat e_y over the bearing area A = b (w_front hf + w_rear hr).
    * Normal force: on soil p b sum over the two half segments of (bearing length) x (unit normal of that
      segment), i.e. normal to the track; on a rigid surface p A along the surface normal (gnx, gny, gnz).
    * Outputs: thrust += shear . heading; normal_drag -= normal . heading; ground_force += normal + shear;
      belt_force += shear . t; contact sums over loaded nodes: wsum += bearing length, sink_max the largest delta;
      sink_tot / sink_w: max(delta, 0) weighted by the node length hf + hr over the bottom run's nodes on
      the map (nodes 5..25), loaded or not.
    * Distribution: a wheel vertex node's normal force to its wheel; a node on the rear wheel's wrap to the
      rear wheel; a front-run node at fraction f of the way from the sprocket bottom to the first wheel
      vertex sends f of its normal force to wheel 0 and 1 - f to the hull at the sprocket bottom (lever
      rule); a catenary interior node's normal force to the hull at the node; the lateral shear to the hull at
      the node; the shear along the belt (``tight``): to the wheel at a vertex or the wrap, to the hull at a
      span interior node, to nobody on the front run (it is in the tension, ``tension_forces``), else to the
      hull at the node; ``fl`` (28,) it along the belt tangent [N].  A force f (world) at the body point r adds f to the hull force and r x (R^T f) to its body torque.
    * Multi-pass: where a loaded node yields (yld), the plastic sinkage delta - p / max(k_u, k_u0 + a_u
      delta) (Wong's unloading line through the new largest sinkage delta, never softer than the node's
      line) is written with max semantics at
      ``rut_write_points`` (half width b / 2) of the node's world point (the second record, 0, leaves the
      shear memory as it is).  A write into a tile the full pool cannot allocate is dropped and reported
      (``full``).  In motion the write follows the node's path over the step: the displacement D = u dt, u
      the horizontal part of its point's velocity vel + R (omega x r) (its own: in a turn each track's and
      each end's differs), from the node's point less D to the point, the plastic sinkage rising from z0
      (the node's record of the step before, ``carry_prev``; where that is <= 0, z now) to z now.  Per
      lateral offset m (m = -M..M, M = int((b / 2) / (cell / 2))) a line from (point - D + m (cell / 2)
      lateral) along D, sampled at
      q / n of it (q = 0..n, n = int(|D| / (cell / 2)) + 2); each sample's nearest memory node whose position
      projects at s in (0, 1] of the line (s = (node - line start) . D / |D|^2) takes z0 + s (z - z0).  At
      rest (|D| < cell / 1000) the same lines along the node's own length of track instead, from hr behind
      its point to hf ahead of it along the heading, all at z now (the point write above where hf + hr is
      below cell / 1000).
    * Record writes: the rut's exit node (the last loaded node on soil, not rigid, downstream of the ground's
      flow along the track: the velocity of the body point (0, y_side, 0) along the heading, when it moves
      more than cell / 1000 in the step), and every loaded soil node that does not yield but moves sideways
      over the ground faster than 0.05 m/s, write their record (below, after the yield) along their path,
      from the record of the step before (where that is <= 0, the record now) to the record now.
    * Rut carry: every node's record for the next step is the larger of its ``rut`` and ``rut_cr``, raised to
      the plastic sinkage where it yields, where it is below the original surface on soil (delta > 0, not
      rigid, on the map); -1 (none) elsewhere (``rut_carry`` (28,) in the result).
    * Repetitive shear (j_rep > 0, soil): the shear displacement of the soil element is
      ``repeated_shear(|j|, j_r, j_rep)``, j_r the pool's second record at the grid node nearest the node's
      world point (rounded as ``rut_write_points`` rounds); Janosi-Hanamoto takes it, the direction stays
      j's.  The exit node, the loaded node (p > 0, on the map) of the largest index when the hull moves
      forward over the ground (v = velocity . heading > 0.05 m/s; of the smallest index for v < -0.05 m/s;
      none in between), if it is at the track's end (index >= 25 forward, <= 5 reversing), writes its value
      as the second record (rut 0) at ``rut_write_points`` of its world point moved by two cells against
      (forward: behind) the heading.

    Conventions the docstrings leave open, taken from the kernel: the tangent at a node is the chord between
    its neighbours (one-sided at the ends of the array); ds is the belt length between the node and its
    upstream neighbour, the sum of the two half segments between them (hr of the front one + hf of the rear
    one; on the rear wrap these are arc lengths); at the first node of the array in the walk (no upstream
    node, ds = 0) the transport term is dropped; below |j| = 1e-12 m there is no shear (no direction);
    the normal of a segment is taken on the wheels' side as walked front to rear, and when the weighted sum
    points down (a fold in the line) it is turned up: the ground pushes the track up; the hull's lateral
    axis for the lateral slip and shear is the body y axis R e_y (not its horizontal projection); the
    ps_prev record is the node's elastic-plastic pressure ps for every node, also off the map.

    Returns a dict: ``j`` (28, 2), ``ps_prev`` (28,), ``Fw`` (5, 3) world force increments per wheel of
    this side, ``Fh`` (3,), ``Th`` (3,), ``belt_force``, ``wsum``, ``sink_tot``, ``sink_w``, ``sink_max``
    (-inf without a loaded node), ``thrust``, ``normal_drag``, ``ground_force`` (3,), ``full``; and the
    rounding scales ``scale_F`` (sum of |force| [N]), ``scale_T`` (sum of |force| |r| [N m]), ``scale_j``
    (28,) [m].
    """
    R = np.asarray(R, float)
    pos = np.asarray(pos, float)
    vel = np.asarray(vel, float)
    omega = np.asarray(omega, float)
    n_nodes = len(nodes)
    # the elevation grid (the exit write's offset) and the memory grid (every write and read of the pool)
    x0, y0, cell, nx, ny = grid[:5]
    mcell, mnx, mny = (grid[5], int(grid[6]), int(grid[7])) if len(grid) > 5 else (cell, nx, ny)
    ey_w = R[:, 1]
    Sx, Sz = sprocket_bottom
    xz = [np.array([nd["x"], nd["z"]], float) for nd in nodes]
    body = [np.array([nd["x"], y_side, nd["z"]], float) for nd in nodes]

    def world_xz(v):
        return R @ np.array([v[0], 0.0, v[1]])

    res = dict(j=np.zeros((n_nodes, 2)), ps_prev=np.array([nd["ps"] for nd in nodes], float),
               Fw=np.zeros((5, 3)), Fh=np.zeros(3), Th=np.zeros(3), fl=np.zeros(28), belt_force=0.0, wsum=0.0,
               sink_tot=0.0,
               sink_w=0.0, sink_max=-math.inf, thrust=0.0, normal_drag=0.0, ground_force=np.zeros(3),
               full=False, scale_F=0.0, scale_T=0.0, scale_j=np.zeros(n_nodes),
               rut_carry=np.array([max(nd.get("rut", 0.0), nd.get("rut_cr", 0.0))
                                   if nd["soil"] >= 0 and nd["rigid"] < 0.5 and nd["delta"] > 0.0 else -1.0
                                   for nd in nodes], float))

    def line_write(end, dpath, z0, z1, wpt):
        """The lines across the width along dpath ending at ``end``, z from z0 to z1 (or the point write)."""
        ds = float(np.linalg.norm(dpath))
        if ds < 1e-3 * mcell:
            for i, jj in rut_write_points(wpt[0], wpt[1], lateral, 0.5 * b, x0, y0, mcell, mnx, mny):
                if not pool.write_max(i, jj, z1, 0.0):
                    res["full"] = True
            return
        n_s = int(ds / (0.5 * mcell)) + 2
        m_max = int(0.5 * b / (0.5 * mcell))
        for m in range(-m_max, m_max + 1):
            start = end - dpath + m * 0.5 * mcell * np.array([lateral[0], lateral[1]], float)
            for q in range(n_s + 1):
                pt = start + (q / n_s) * dpath
                i = math.floor((pt[0] - x0) / mcell + 0.5)
                jj = math.floor((pt[1] - y0) / mcell + 0.5)
                if not (0 <= i < mnx and 0 <= jj < mny):
                    continue
                sf = float((np.array([x0 + i * mcell, y0 + jj * mcell]) - start) @ dpath) / (ds * ds)
                if 0.0 < sf <= 1.0 and not pool.write_max(i, jj, z0 + sf * (z1 - z0), 0.0):
                    res["full"] = True

    def on_hull(r, f):
        res["Fh"] += f
        res["Th"] += _cross(r, R.T @ f)
        res["scale_T"] += np.linalg.norm(f) * np.linalg.norm(r)

    forward = v_belt >= 0.0
    walk = list(range(n_nodes)) if forward else list(range(n_nodes - 1, -1, -1))
    touched = False
    v_ground = vel[0] * heading[0] + vel[1] * heading[1]
    ahead_over_ground = v_ground >= 0.0
    loaded = [n for n in range(n_nodes) if nodes[n]["p"] > 0.0 and nodes[n]["soil"] >= 0]
    n_exit = (max(loaded) if ahead_over_ground else min(loaded)) if loaded else -1
    if abs(v_ground) <= 0.05 or (ahead_over_ground and n_exit < 25) or (not ahead_over_ground and n_exit > 5):
        n_exit = -1                                       # standing, or the soil does not leave the track here
    d_exit = -2.0 * cell if ahead_over_ground else 2.0 * cell
    # the rut's exit node: the last loaded node on soil (not rigid) in the direction the ground flows along
    # this track, i.e. of the velocity of the body point (0, y_side, 0) along the heading, when that moves
    # more than a thousandth of a memory cell in the step
    u_side = float((vel + R @ _cross(omega, np.array([0.0, y_side, 0.0])))[:2] @ np.asarray(heading[:2], float))
    on_soil = [n for n in loaded if nodes[n]["rigid"] < 0.5]
    n_rut_exit = -1
    if on_soil and abs(u_side) * dt > 1e-3 * mcell:
        n_rut_exit = max(on_soil) if u_side >= 0.0 else min(on_soil)
    for k, n in enumerate(walk):
        nd = nodes[n]
        p = nd["p"]
        if 5 <= n <= 25 and nd["soil"] >= 0:
            # mean sinkage of the bottom run: positive sinkage over every node's length
            seg = (nd["hf"] if n > 5 else 0.0) + (nd["hr"] if n < 25 else 0.0)   # the run between the vertices
            res["sink_tot"] += max(nd["delta"], 0.0) * seg
            res["sink_w"] += seg
        if nd["soil"] < 0 or (p <= 0.0 and not touched):
            res["j"][n] = 0.0
            continue
        touched = True
        ia, ib = max(n - 1, 0), min(n + 1, n_nodes - 1)
        t_w = world_xz(_unit(xz[ib] - xz[ia]))
        lf = nd["w_front"] * nd["hf"]
        lr = nd["w_rear"] * nd["hr"]
        area = b * (lf + lr)
        # slip and transport
        v_point = vel + R @ _cross(omega, body[n]) + v_belt * t_w
        slip = np.array([v_point @ t_w, v_point @ ey_w])
        if k == 0:
            c, j_up = 0.0, np.zeros(2)
        else:
            up = walk[k - 1]
            ds = math.hypot(*(xz[n] - xz[up]))               # the nodes' spacing
            c = abs(v_belt) / ds if ds > 1e-9 else 0.0
            j_up = res["j"][up]
        # (j - j_old)/dt + c (j - j_up) = slip, solved for j
        j = (np.asarray(j_old[n], float) / dt + slip + c * j_up) / (1.0 / dt + c)
        res["j"][n] = j
        res["scale_j"][n] = np.abs(j_old[n]).sum() + dt * np.abs(slip).sum() + np.abs(j_up).sum()
        if p <= 0.0:
            continue
        # contact sums
        res["wsum"] += lf + lr
        res["sink_max"] = max(res["sink_max"], nd["delta"])
        # multi-pass
        if nd["yld"] > 0.5:
            wpt = pos + R @ body[n]
            # the elastic-plastic pressure only (damping is kept out of the multi-pass state)
            z_plastic = nd["delta"] - nd["ps"] / max(nd["k_u"], nd["k_u0"] + nd["a_u"] * nd["delta"])
            res["rut_carry"][n] = max(res["rut_carry"][n], z_plastic)
            # the node's own path over the ground in the step: its point's horizontal velocity times dt
            dpath = (vel + R @ _cross(omega, body[n]))[:2] * dt
            zprev = -1.0 if carry_prev is None else float(carry_prev[n])
            if np.linalg.norm(dpath) < 1e-3 * mcell:
                # standing: the node's own length of track, from hr behind it to hf ahead along the heading,
                # at its sinkage now
                hh = np.array([heading[0], heading[1]], float)
                line_write(wpt[:2] + nd["hf"] * hh, (nd["hf"] + nd["hr"]) * hh, z_plastic, z_plastic, wpt)
            else:
                line_write(wpt[:2], dpath, zprev if zprev > 0.0 else z_plastic, z_plastic, wpt)
        u_pt = (vel + R @ _cross(omega, body[n]))[:2]
        sideways = abs(float(u_pt @ np.array([-heading[1], heading[0]], float))) > 0.05
        if n == n_rut_exit or (nd["rigid"] < 0.5 and nd["yld"] <= 0.5 and sideways):
            # the soil leaving the track keeps the record of its last loaded node; turning, a loaded node that
            # does not yield but moves sideways over the ground (faster than 0.05 m/s) writes its record too
            wpt = pos + R @ body[n]
            rec = res["rut_carry"][n]
            zprev = -1.0 if carry_prev is None else float(carry_prev[n])
            line_write(wpt[:2], (vel + R @ _cross(omega, body[n]))[:2] * dt, zprev if zprev > 0.0 else rec, rec,
                       wpt)
        # shear
        jm = math.hypot(j[0], j[1])
        f_s = np.zeros(3)
        if jm > 1e-12:
            j_soil = jm
            if nd["j_rep"] > 0.0:
                wpt = pos + R @ body[n]
                ii = math.floor((wpt[0] - x0) / mcell + 0.5)
                jj = math.floor((wpt[1] - y0) / mcell + 0.5)
                j_res = pool.value(ii, jj, 1) if (0 <= ii < mnx and 0 <= jj < mny) else 0.0
                j_soil = repeated_shear(jm, j_res, nd["j_rep"])
                if n == n_exit:
                    xw, yw = wpt[0] + d_exit * heading[0], wpt[1] + d_exit * heading[1]
                    for i, jj in rut_write_points(xw, yw, lateral, 0.5 * b, x0, y0, mcell, mnx, mny):
                        if not pool.write_max(i, jj, 0.0, j_soil):
                            res["full"] = True
            tau = janosi_hanamoto(p, j_soil, nd["coh"], nd["tan_phi"], nd["k_shear"])
            f_s = -tau * area * (j[0] * t_w + j[1] * ey_w) / jm
            res["fl"][n] = -tau * area * j[0] / jm
            res["belt_force"] += f_s @ t_w
            res["thrust"] += f_s[0] * heading[0] + f_s[1] * heading[1]
        # normal
        if nd["rigid"] > 0.5:
            f_n = p * area * np.array([nd["gnx"], nd["gny"], nd["gnz"]], float)
        else:
            nrm = np.zeros(2)
            if ia < n:
                nrm += lf * _inward_normal(xz[ia], xz[n])
            if ib > n:
                nrm += lr * _inward_normal(xz[n], xz[ib])
            if nrm[1] < 0.0:
                nrm = -nrm
            f_n = p * b * world_xz(nrm)
        res["normal_drag"] -= f_n[0] * heading[0] + f_n[1] * heading[1]
        res["ground_force"] += f_n + f_s
        res["scale_F"] += np.linalg.norm(f_n) + np.linalg.norm(f_s)
        # distribution.  With the tight side the shear along the belt, f_l = (f_s . t) t, is in the track
        # tension (``tension_forces``): at a wheel's vertex or wrap the wheel takes it (the belt there balances
        # it against the tension step), at a span interior the hull (its tension pairs are the hull's), on
        # the front run nobody (the run's tension changes along it).  Without: all shear on the hull.
        f_l = (f_s @ t_w) * t_w
        f_lat = f_s - f_l
        on_wheel = (n % 5 == 0 and 5 <= n <= 25) or n > 25
        if tight:
            extra_wheel = f_l if on_wheel else np.zeros(3)
            extra_hull = f_l if (5 < n < 25 and not on_wheel) else np.zeros(3)
        else:
            extra_wheel = np.zeros(3)
            extra_hull = f_l
        if n % 5 == 0 and 5 <= n <= 25:
            res["Fw"][n // 5 - 1] += f_n + extra_wheel
        elif n > 25:
            res["Fw"][4] += f_n + extra_wheel
        elif n < 5:
            S = np.array([Sx, Sz], float)
            V = xz[5]
            f = float((xz[n] - S) @ (V - S) / ((V - S) @ (V - S)))
            res["Fw"][0] += f * f_n
            on_hull(np.array([Sx, y_side, Sz], float), (1.0 - f) * f_n)
        else:
            on_hull(body[n], f_n)
        on_hull(body[n], f_lat + extra_hull)
    return res
