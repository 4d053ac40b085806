"""Slow, obvious references for the numba kernels (stumpy's tests/naive.py habit)."""
from __future__ import annotations

import math

import numpy as np


def soil_pressure(delta, rut, n, keq, ku, rigid):
    if rigid:
        return (keq * delta, keq, False) if delta > 0 else (0.0, 0.0, False)
    if delta <= rut:
        return 0.0, 0.0, False
    candidates = [(keq * delta ** n, "virgin"), (ku * (delta - rut), "reload")]
    p, branch = min(candidates, key=lambda c: c[0])
    dp = n * keq * delta ** (n - 1) if branch == "virgin" else ku
    return p, dp, branch == "virgin"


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


def preview(x, y, z_cg, yaw, ground_z, x_first, gauge, n_points, step_m, elevation, rut, x0, y0, cell):
    """Surface height (original less the rut) ahead of the left (+y) and right track, relative to the hull's
    ground line (z_cg + ground_z), at the points x_first + (i+1) step_m ahead of the CG along the heading;
    0 off the map.  Returns (2 n_points,): left points then right."""
    res = []
    ex, ey = math.cos(yaw), math.sin(yaw)              # heading
    lx, ly = -math.sin(yaw), math.cos(yaw)             # left
    for side in (+1.0, -1.0):
        for i in range(n_points):
            d = x_first + (i + 1) * step_m
            px = x + d * ex + side * 0.5 * gauge * lx
            py = y + d * ey + side * 0.5 * gauge * ly
            h = bilinear_at(elevation, x0, y0, cell, px, py)
            res.append(0.0 if h is None else h - bilinear_at(rut, x0, y0, cell, px, py) - (z_cg + ground_z))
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
