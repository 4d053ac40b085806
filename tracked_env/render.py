"""``rgb_array`` frames with numpy only (no matplotlib in the loop, so RecordVideo stays cheap).

Left half: side view along the heading, 10 m wide: original surface and the current one (with the rut)
under the left track, the hull, the road wheels and the sprocket, the track line through the wheel
vertices.  Right half: top view, 12 m x 12 m around the vehicle: the rut depth of the terrain's multi-pass
state (darker = deeper), the course, and the hull outline.

What the views show is computed in metres by ``side_view`` and ``top_view`` (vectorised terrain sampling:
``heights``, ``ruts``); ``frame`` rasterises it with numpy, the pygame window of ``tracked_env.drive``
(``tracked_env.hud``) draws the same geometry with ``pygame.draw``.
"""
from __future__ import annotations

import math

import numpy as np

from tracked_env.params import VehicleParams, wheel_geometry
from tracked_env.sim import layout as L

H, W = 240, 640
SKY = np.array([235, 240, 245], np.uint8)


def _line(img, x0, y0, x1, y1, color, width=1):
    n = int(max(abs(x1 - x0), abs(y1 - y0)) * 1.5) + 2
    xs = np.linspace(x0, x1, n).round().astype(int)
    ys = np.linspace(y0, y1, n).round().astype(int)
    _plot(img, xs, ys, color, width)


def _plot(img, xs, ys, color, width=1):
    """Set the pixels (xs, ys), thickened to ``width``, that fall inside ``img``."""
    for dx in range(-(width // 2), width - width // 2):
        for dy in range(-(width // 2), width - width // 2):
            xx, yy = xs + dx, ys + dy
            ok = (xx >= 0) & (xx < img.shape[1]) & (yy >= 0) & (yy < img.shape[0])
            img[yy[ok], xx[ok]] = color


def _polyline(img, pts, color, width=1, closed=False):
    """The segments of the polyline ``pts`` (m, 2) [px] in one call: the pixels of ``_line`` on each segment
    whose bounding box meets the image (the others draw nothing)."""
    pts = np.asarray(pts, float)
    if closed:
        pts = np.concatenate([pts, pts[:1]])
    if len(pts) < 2:
        return
    a, b = pts[:-1], pts[1:]
    pad = width
    keep = ((np.maximum(a[:, 0], b[:, 0]) >= -pad) & (np.minimum(a[:, 0], b[:, 0]) < img.shape[1] + pad)
            & (np.maximum(a[:, 1], b[:, 1]) >= -pad) & (np.minimum(a[:, 1], b[:, 1]) < img.shape[0] + pad))
    a, b = a[keep], b[keep]
    if len(a) == 0:
        return
    n = (np.maximum(np.abs(b[:, 0] - a[:, 0]), np.abs(b[:, 1] - a[:, 1])) * 1.5).astype(int) + 2
    seg = np.repeat(np.arange(len(a)), n)
    k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    f = k / (n[seg] - 1)
    xs = (a[seg, 0] + f * (b[seg, 0] - a[seg, 0])).round().astype(int)
    ys = (a[seg, 1] + f * (b[seg, 1] - a[seg, 1])).round().astype(int)
    _plot(img, xs, ys, color, width)


def _polygon(img, pts, color):
    """Fill ``pts`` (m, 2) [px] by the even-odd rule at the pixel centres (per row, the crossings of all edges
    at once)."""
    pts = np.asarray(pts, float)
    x0, x1 = int(max(0, pts[:, 0].min())), int(min(img.shape[1] - 1, pts[:, 0].max()))
    y0, y1 = int(max(0, pts[:, 1].min())), int(min(img.shape[0] - 1, pts[:, 1].max()))
    if x1 < x0 or y1 < y0:
        return
    xa, ya = pts[:, 0], pts[:, 1]
    xb, yb = np.roll(xa, -1), np.roll(ya, -1)
    Y = np.arange(y0, y1 + 1, dtype=float)[:, None]                       # (rows, 1)
    cond = (ya[None, :] > Y) != (yb[None, :] > Y)                          # (rows, edges)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = xa[None, :] + (Y - ya[None, :]) * (xb - xa)[None, :] / (yb - ya)[None, :]
    xint = np.where(cond, xint, -np.inf)
    xint.sort(axis=1)
    X = np.arange(x0, x1 + 1, dtype=float)
    for r in range(xint.shape[0]):
        row = xint[r]
        row = row[row > -np.inf]
        if row.size == 0:
            continue
        inside = ((row.size - np.searchsorted(row, X, side="right")) & 1).astype(bool)   # crossings right of X
        img[y0 + r, x0:x1 + 1][inside] = color


def _circle(img, cx, cy, r, color, width=2):
    t = np.linspace(0, 2 * np.pi, max(16, int(6 * r)))
    _polyline(img, np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], 1), color, width)


# ---- geometry: what the views show, in metres (shared by ``frame`` and the pygame window of drive.py) ----
def _bilinear(terrain, xs, ys, corner, memory: bool = False):
    """Bilinear interpolation of ``corner(i, j)`` (grid-node values; ``memory``: of the memory grid) at the
    points (xs, ys) [m], as the terrain's own lookups; returns (values, on the map)."""
    x0, y0, cell, nx, ny = terrain.grid_vector()[:5]
    if memory:
        cell, (nx, ny) = terrain.memory_cell_m, terrain.memory_shape
    fx, fy = (np.asarray(xs, float) - x0) / cell, (np.asarray(ys, float) - y0) / cell
    on = (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)
    fx, fy = np.where(on, fx, 0.0), np.where(on, fy, 0.0)
    i = np.minimum(fx.astype(int), int(nx) - 2)
    j = np.minimum(fy.astype(int), int(ny) - 2)
    tx, ty = fx - i, fy - j
    v = ((1 - tx) * (1 - ty) * corner(i, j) + tx * (1 - ty) * corner(i + 1, j) + (1 - tx) * ty * corner(i, j + 1)
         + tx * ty * corner(i + 1, j + 1))
    return v, on


def heights(terrain, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Original surface height [m] at the points (xs, ys) [m], bilinear as ``Terrain.height``; NaN off the map."""
    g = terrain.elevation
    h, on = _bilinear(terrain, xs, ys, lambda i, j: g[i, j])
    return np.where(on, h, np.nan)


def _node_ruts(state, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    return state.values(i, j, "rut")           # own ruts over the terrain's old ones (``state.base``)


def ruts(terrain, state, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Plastic sinkage [m] of the multi-pass ``state`` at (xs, ys) [m], bilinear as ``Terrain.rut_at``; 0 off
    the map."""
    v, on = _bilinear(terrain, xs, ys, lambda i, j: _node_ruts(state, i, j), memory=True)
    return np.where(on, v, 0.0)


def pose(sim, env: int = 0) -> dict:
    """Vehicle ``env``'s x, y, z [m], roll, pitch, yaw [rad] and forward speed [m/s]."""
    st, out = sim.state[env], sim.out[env]
    x, y, z = (float(v) for v in st[L.ST.pos:L.ST.pos + 3])
    roll, pitch, yaw = (float(v) for v in out[L.OT.euler:L.OT.euler + 3])
    return {"x": x, "y": y, "z": z, "roll": roll, "pitch": pitch, "yaw": yaw,
            "speed": float(out[L.OT.forward_speed])}


def side_view(sim, terrain, vp: VehicleParams, env: int = 0, span: float = 10.0, n: int = 200) -> dict:
    """The side view along the heading under the left track, in (s, h) [m]: s along the heading from the hull
    reference point, h world height.  Keys: ``s`` (n,), ``ground0`` original surface and ``ground`` current
    surface (with the rut) (n,) [m] (NaN off the map); ``hull`` (4, 2); ``wheels`` (5, 3) centre s, h and
    radius; ``sprocket`` (3,); ``track`` (6, 2) the sprocket's bottom and the wheels' bottom points; ``z`` the
    hull reference height [m]."""
    st = sim.state[env]
    stt = sim.state_of(env)
    p = pose(sim, env)
    x, y, z, pitch, yaw = p["x"], p["y"], p["z"], p["pitch"], p["yaw"]
    cy_, sy_ = math.cos(yaw), math.sin(yaw)
    g = 0.5 * vp.track_gauge
    ss = np.linspace(-span / 2, span / 2, n)
    px, py = x + ss * cy_ - g * sy_, y + ss * sy_ + g * cy_
    h0 = heights(terrain, px, py)
    cur = h0 - ruts(terrain, stt, px, py)
    c, s_ = math.cos(pitch), math.sin(pitch)

    def body(bx, bz):                         # hull-frame (x, z) -> (s, h) (pitch positive = nose down)
        return (bx * c + bz * s_, z - bx * s_ + bz * c)

    a = vp.hull_box[0]
    hull = np.array([body(-a / 2, -0.35), body(a / 2, -0.35), body(a / 2 - 0.4, 0.6), body(-a / 2, 0.6)])
    geom = wheel_geometry(vp)
    wheels, bottoms = [], []
    for w in range(5):
        q = st[L.ST.q + w]
        if w < 4:
            pvx, pvz = geom["pivots"][w]
            cxh, czh = pvx - vp.arm_length * math.cos(q), pvz - vp.arm_length * math.sin(q)
        else:
            cxh, czh = geom["centres"][4] + q * geom["tensioner_dir"]
        r = geom["radii"][w]
        wheels.append((*body(cxh, czh), r))
        bottoms.append(body(cxh, czh - r))
    track = np.array([body(vp.sprocket_x, vp.sprocket_z - vp.sprocket_radius)] + bottoms)
    return {"s": ss, "ground0": h0, "ground": cur, "hull": hull, "wheels": np.array(wheels),
            "sprocket": np.array([*body(vp.sprocket_x, vp.sprocket_z), vp.sprocket_radius]), "track": track,
            "z": z}


def top_view(sim, terrain, vp: VehicleParams, env: int = 0, span: float = 12.0, n: int = 240,
             heading_up: bool = False) -> dict:
    """The top view, ``span`` x ``span`` [m] around the vehicle, north up (``heading_up``: the heading up, the
    vehicle's right to the right).  Keys: ``rut`` (n, n) rut depth [m] of the memory grid's nodes nearest the pixel
    centres (row 0 at the top), ``off`` (n, n) bool off the map; ``course`` (m, 2) (None without a course) and
    ``hull`` (4, 2) in metres right / up of the vehicle in the image (east / north when north up)."""
    p = pose(sim, env)
    x, y, yaw = p["x"], p["y"], p["yaw"]
    stt = sim.state_of(env)
    xmin, xmax, ymin, ymax = terrain.bounds
    cell = terrain.memory_cell_m
    mnx, mny = terrain.memory_shape
    u = np.linspace(-span / 2, span / 2, n)            # image right [m]
    v = np.linspace(span / 2, -span / 2, n)            # image up [m], row 0 at the top
    cy_, sy_ = math.cos(yaw), math.sin(yaw)
    if heading_up:
        ex, ey = np.array([sy_, -cy_]), np.array([cy_, sy_])       # world directions of image right / up
        gx = x + u[None, :] * ex[0] + v[:, None] * ey[0]
        gy = y + u[None, :] * ex[1] + v[:, None] * ey[1]
        I = np.clip(((gx - xmin) / cell).round().astype(int), 0, mnx - 1)
        J = np.clip(((gy - ymin) / cell).round().astype(int), 0, mny - 1)
        off = (gx < xmin) | (gx > xmax) | (gy < ymin) | (gy > ymax)
    else:
        ex, ey = np.array([1.0, 0.0]), np.array([0.0, 1.0])
        gx, gy = x + u, y + v
        ii = np.clip(((gx - xmin) / cell).round().astype(int), 0, mnx - 1)
        jj = np.clip(((gy - ymin) / cell).round().astype(int), 0, mny - 1)
        I, J = np.meshgrid(ii, jj)
        off = ((gx[None, :] < xmin) | (gx[None, :] > xmax) | (gy[:, None] < ymin) | (gy[:, None] > ymax))
    rut = _node_ruts(stt, I, J)

    def img(d):                                         # world offsets (m, 2) -> image right / up [m]
        return np.stack([d @ ex, d @ ey], -1) if heading_up else d

    course = None if terrain.course is None else img(np.asarray(terrain.course, float) - np.array([x, y]))
    a, wdt = vp.hull_box[0], vp.hull_box[1]
    corners = [(a / 2, wdt / 2), (a / 2, -wdt / 2), (-a / 2, -wdt / 2), (-a / 2, wdt / 2)]
    hull = img(np.array([(bx * cy_ - by * sy_, bx * sy_ + by * cy_) for bx, by in corners]))
    return {"rut": rut, "off": off, "course": course, "hull": hull}


def frame(sim, terrain, vp: VehicleParams, env: int = 0) -> np.ndarray:
    """The (240, 640, 3) uint8 frame of vehicle ``env`` of ``sim`` on ``terrain`` (its terrain slot)."""
    img = np.empty((H, W, 3), np.uint8)
    img[:] = SKY

    # ---- side view ---------------------------------------------------------------------------------
    half = W // 2
    scale = half / 10.0                       # px per m
    sv_ = side_view(sim, terrain, vp, env, span=10.0, n=200)
    zc = sv_["z"] - 0.3                       # view centre height

    def sv(s, h):                             # along-heading distance, height -> pixel
        return np.stack([half / 2 + np.asarray(s) * scale, H / 2 - (np.asarray(h) - zc) * scale], -1)

    ok = np.isfinite(sv_["ground0"])
    if ok.any():
        cur = sv(sv_["s"][ok], sv_["ground"][ok])
        poly = np.concatenate([cur, [(cur[-1][0], H), (cur[0][0], H)]])
        _polygon(img, poly, np.array([170, 140, 100], np.uint8))
        _polyline(img, sv(sv_["s"][ok], sv_["ground0"][ok]), np.array([120, 90, 60], np.uint8))
    _polygon(img, sv(*sv_["hull"].T), np.array([90, 110, 80], np.uint8))
    _polyline(img, sv(*sv_["track"].T), np.array([40, 40, 40], np.uint8), 2)
    for s, h, r in sv_["wheels"]:
        _circle(img, *sv(s, h), r * scale, np.array([30, 30, 30], np.uint8))
    s, h, r = sv_["sprocket"]
    _circle(img, *sv(s, h), r * scale, np.array([80, 30, 30], np.uint8))

    # ---- top view with ruts -----------------------------------------------------------------------------
    tv = img[:, half:]
    n = H
    span = 12.0
    top = top_view(sim, terrain, vp, env, span=span, n=n)
    shade = np.clip(1.0 - top["rut"] / 0.15, 0.0, 1.0)
    base = np.array([200, 180, 140], float)
    tile = (base[None, None, :] * (0.35 + 0.65 * shade[:, :, None])).astype(np.uint8)
    tile[top["off"]] = SKY
    x0 = (W - half - n) // 2
    tv[:, x0:x0 + n] = tile

    def topx(p):                              # metres east / north of the vehicle -> pixel in the top half
        p = np.asarray(p, float)
        return np.stack([x0 + (p[:, 0] + span / 2) / span * n, (span / 2 - p[:, 1]) / span * n], -1)

    if top["course"] is not None:
        _polyline(tv, topx(top["course"]), np.array([60, 60, 200], np.uint8))
    _polyline(tv, topx(top["hull"]), np.array([20, 60, 20], np.uint8), 2, closed=True)
    return img
