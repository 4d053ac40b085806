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
