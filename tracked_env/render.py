"""``rgb_array`` frames with numpy only (no matplotlib in the loop, so RecordVideo stays cheap).

Left half: side view along the heading, 10 m wide: original surface and the current one (with the rut)
under the left track, the hull, the road wheels and the sprocket, the track line through the wheel
vertices.  Right half: top view, 12 m x 12 m around the vehicle: the rut depth of the terrain's multi-pass
state (darker = deeper), the course, and the hull outline.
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
    for dx in range(-(width // 2), width - width // 2):
        for dy in range(-(width // 2), width - width // 2):
            xx, yy = xs + dx, ys + dy
            ok = (xx >= 0) & (xx < img.shape[1]) & (yy >= 0) & (yy < img.shape[0])
            img[yy[ok], xx[ok]] = color


def _polygon(img, pts, color):
    pts = np.asarray(pts, float)
    x0, x1 = int(max(0, pts[:, 0].min())), int(min(img.shape[1] - 1, pts[:, 0].max()))
    y0, y1 = int(max(0, pts[:, 1].min())), int(min(img.shape[0] - 1, pts[:, 1].max()))
    if x1 < x0 or y1 < y0:
        return
    X, Y = np.meshgrid(np.arange(x0, x1 + 1), np.arange(y0, y1 + 1))
    inside = np.zeros(X.shape, bool)
    n = len(pts)
    for i in range(n):
        xa, ya = pts[i]
        xb, yb = pts[(i + 1) % n]
        cond = (ya > Y) != (yb > Y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = xa + (Y - ya) * (xb - xa) / (yb - ya)
        inside ^= cond & (X < xint)
    img[Y[inside], X[inside]] = color


def _circle(img, cx, cy, r, color, width=2):
    t = np.linspace(0, 2 * np.pi, max(16, int(6 * r)))
    px, py = cx + r * np.cos(t), cy + r * np.sin(t)
    for i in range(len(t) - 1):
        _line(img, px[i], py[i], px[i + 1], py[i + 1], color, width)


def frame(sim, terrain, vp: VehicleParams, env: int = 0) -> np.ndarray:
    """The (240, 640, 3) uint8 frame of vehicle ``env`` of ``sim`` on ``terrain`` (its terrain slot)."""
    img = np.empty((H, W, 3), np.uint8)
    img[:] = SKY
    st, out = sim.state[env], sim.out[env]
    stt = sim.state_of(env)
    x, y, z = st[L.ST.pos:L.ST.pos + 3]
    roll, pitch, yaw = out[L.OT.euler:L.OT.euler + 3]
    cy_, sy_ = math.cos(yaw), math.sin(yaw)
    g = 0.5 * vp.track_gauge
    xmin, xmax, ymin, ymax = terrain.bounds

    # ---- side view ---------------------------------------------------------------------------------
    half = W // 2
    scale = half / 10.0                       # px per m
    zc = z - 0.3                              # view centre height

    def sv(s, h):                             # along-heading distance, height -> pixel
        return half / 2 + s * scale, H / 2 - (h - zc) * scale

    ss = np.linspace(-5, 5, 200)
    orig, cur = [], []
    for s in ss:
        px, py = x + s * cy_ - g * sy_, y + s * sy_ + g * cy_
        if xmin <= px <= xmax and ymin <= py <= ymax:
            h0 = terrain.height(px, py)
            orig.append(sv(s, h0))
            cur.append(sv(s, h0 - terrain.rut_at(px, py, stt)))
    if cur:
        poly = cur + [(cur[-1][0], H), (cur[0][0], H)]
        _polygon(img, poly, np.array([170, 140, 100], np.uint8))
        for a, b in zip(orig, orig[1:]):
            _line(img, *a, *b, np.array([120, 90, 60], np.uint8))
    c, s_ = math.cos(pitch), math.sin(pitch)

    def body(bx, bz):                         # hull-frame (x, z) -> pixel (pitch positive = nose down)
        return sv(bx * c + bz * s_, z - bx * s_ + bz * c)

    a, wdt, hgt = vp.hull_box
    hull = [body(-a / 2, -0.35), body(a / 2, -0.35), body(a / 2 - 0.4, 0.6), body(-a / 2, 0.6)]
    _polygon(img, hull, np.array([90, 110, 80], np.uint8))
    geom = wheel_geometry(vp)
    centres = []
    for w in range(5):
        q = st[L.ST.q + w]
        if w < 4:
            px, pz = geom["pivots"][w]
            cxh, czh = px - vp.arm_length * math.cos(q), pz - vp.arm_length * math.sin(q)
        else:
            cxh, czh = geom["centres"][4] + q * geom["tensioner_dir"]
        centres.append((cxh, czh, geom["radii"][w]))
    verts = [body(cxh, czh - r) for cxh, czh, r in centres]
    spr = body(vp.sprocket_x, vp.sprocket_z - vp.sprocket_radius)
    track = [spr] + verts
    for p0, p1 in zip(track, track[1:]):
        _line(img, *p0, *p1, np.array([40, 40, 40], np.uint8), 2)
    for cxh, czh, r in centres:
        _circle(img, *body(cxh, czh), r * scale, np.array([30, 30, 30], np.uint8))
    _circle(img, *body(vp.sprocket_x, vp.sprocket_z), vp.sprocket_radius * scale, np.array([80, 30, 30], np.uint8))

    # ---- top view with ruts -----------------------------------------------------------------------------
    tv = img[:, half:]
    n = H
    span = 12.0
    gx = x + np.linspace(-span / 2, span / 2, n)
    gy = y + np.linspace(span / 2, -span / 2, n)
    cell = terrain.cell_m
    ii = np.clip(((gx - xmin) / cell).round().astype(int), 0, terrain.shape[0] - 1)
    jj = np.clip(((gy - ymin) / cell).round().astype(int), 0, terrain.shape[1] - 1)
    tm = stt.tile_map
    I, J = np.meshgrid(ii, jj)
    slot = tm[I >> 5, J >> 5]
    rut = np.where(slot >= 0, stt.rut[np.maximum(slot, 0), I & 31, J & 31], 0.0)
    off = ((gx[None, :] < xmin) | (gx[None, :] > xmax) | (gy[:, None] < ymin) | (gy[:, None] > ymax))
    shade = np.clip(1.0 - rut / 0.15, 0.0, 1.0)
    base = np.array([200, 180, 140], float)
    tile = (base[None, None, :] * (0.35 + 0.65 * shade[:, :, None])).astype(np.uint8)
    tile[off] = SKY
    x0 = (W - half - n) // 2
    tv[:, x0:x0 + n] = tile

    def top(px, py):                          # -> pixel in the top-view half
        return x0 + (px - x + span / 2) / span * n, (y + span / 2 - py) / span * n

    if terrain.course is not None:
        cpts = [top(*p) for p in terrain.course]
        for p0, p1 in zip(cpts, cpts[1:]):
            _line(tv, *p0, *p1, np.array([60, 60, 200], np.uint8))
    corners = [(a / 2, wdt / 2), (a / 2, -wdt / 2), (-a / 2, -wdt / 2), (-a / 2, wdt / 2)]
    pts = [top(x + bx * cy_ - by * sy_, y + bx * sy_ + by * cy_) for bx, by in corners]
    for p0, p1 in zip(pts, pts[1:] + pts[:1]):
        _line(tv, *p0, *p1, np.array([20, 60, 20], np.uint8), 2)
    return img
