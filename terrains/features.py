"""Terrain features: obstacles, hills, soil patches, mud holes, ruts of earlier vehicles, loop courses.

Every function takes node coordinates (and a ``numpy.random.Generator`` where it draws) and returns a grid or
a profile; ``terrains.presets`` composes them.
"""
from __future__ import annotations

import math

import numpy as np


def obstacle_profile(x: np.ndarray, starts: list[float], height_m: float, length_m: float,
                     shape: str = "cosine") -> np.ndarray:
    """Height of obstacles across the whole width at positions ``x`` [m]: cosine bumps
    ``H/2 (1 - cos(2 pi s / length))`` or trapezoids with 1:2 ramps (``shape='trapezoid'``)."""
    if shape not in ("cosine", "trapezoid"):
        raise ValueError(f"obstacle shape = {shape!r}, valid: 'cosine', 'trapezoid'")
    h = np.zeros_like(x, dtype=np.float64)
    for x0 in starts:
        s = x - x0
        inside = (s >= 0) & (s <= length_m)
        if shape == "cosine":
            h[inside] = np.maximum(h[inside], 0.5 * height_m * (1 - np.cos(2 * np.pi * s[inside] / length_m)))
        else:
            ramp = min(2.0 * height_m, 0.5 * length_m)
            v = np.minimum(np.minimum(s, length_m - s) / ramp, 1.0) * height_m
            h[inside] = np.maximum(h[inside], v[inside])
    return h


def upsample(coarse: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Bilinear interpolation of a coarse grid spanning the same extent onto ``shape`` nodes."""
    cx, cy = coarse.shape
    fx = np.linspace(0, cx - 1, shape[0])
    fy = np.linspace(0, cy - 1, shape[1])
    i = np.minimum(fx.astype(int), cx - 2)
    j = np.minimum(fy.astype(int), cy - 2)
    tx = (fx - i)[:, None]
    ty = (fy - j)[None, :]
    c00 = coarse[np.ix_(i, j)]
    c10 = coarse[np.ix_(i + 1, j)]
    c01 = coarse[np.ix_(i, j + 1)]
    c11 = coarse[np.ix_(i + 1, j + 1)]
    return (1 - tx) * (1 - ty) * c00 + tx * (1 - ty) * c10 + (1 - tx) * ty * c01 + tx * ty * c11


def _coarse_shape(shape: tuple[int, int], cell_m: float, coarse_m: float) -> tuple[int, int]:
    f = max(1, int(coarse_m / cell_m))
    return (max(2, (shape[0] - 1) // f + 1), max(2, (shape[1] - 1) // f + 1))


def smooth_field(shape: tuple[int, int], cell_m: float, corr_m: float, rng: np.random.Generator) -> np.ndarray:
    """A zero-mean, unit-variance Gaussian random field with Gaussian correlation of length ``corr_m``.

    Drawn by FFT on a grid of corr_m / 8 (a smooth field needs no finer one) and interpolated to ``shape``."""
    cs = _coarse_shape(shape, cell_m, corr_m / 8.0)
    if cs != tuple(shape):
        ccell = cell_m * (shape[0] - 1) / (cs[0] - 1)
        return upsample(_smooth_field_direct(cs, ccell, corr_m, rng), shape)
    return _smooth_field_direct(shape, cell_m, corr_m, rng)


def _smooth_field_direct(shape, cell_m, corr_m, rng):
    nx, ny = shape
    kx = np.fft.fftfreq(nx, d=cell_m)
    ky = np.fft.rfftfreq(ny, d=cell_m)
    k2 = kx[:, None] ** 2 + ky[None, :] ** 2
    amp = np.exp(-0.5 * (np.pi * corr_m) ** 2 * k2)
    noise = rng.standard_normal((nx, ny))
    f = np.fft.irfft2(np.fft.rfft2(noise) * amp, s=(nx, ny))
    sd = f.std()
    return f / sd if sd > 0 else f


def hills(X: np.ndarray, Y: np.ndarray, rng: np.random.Generator, n: int, height_m: float,
          radius_m: tuple[float, float]) -> np.ndarray:
    """Sum of ``n`` Gaussian hills (and hollows) of random position, radius and sign (evaluated on a grid of
    a tenth of the smallest radius, interpolated)."""
    cell = float(X[1, 0] - X[0, 0]) if X.shape[0] > 1 else 1.0
    cs = _coarse_shape(X.shape, cell, radius_m[0] / 10.0)
    if cs != X.shape:
        xc = np.linspace(X[0, 0], X[-1, 0], cs[0])
        yc = np.linspace(Y[0, 0], Y[0, -1], cs[1])
        Xc, Yc = np.meshgrid(xc, yc, indexing="ij")
        return upsample(_hills_direct(Xc, Yc, rng, n, height_m, radius_m), X.shape)
    return _hills_direct(X, Y, rng, n, height_m, radius_m)


def _hills_direct(X, Y, rng, n, height_m, radius_m):
    h = np.zeros_like(X)
    x0, x1, y0, y1 = X.min(), X.max(), Y.min(), Y.max()
    for _ in range(n):
        cx, cy = rng.uniform(x0, x1), rng.uniform(y0, y1)
        r = rng.uniform(*radius_m)
        a = height_m * rng.uniform(0.3, 1.0) * rng.choice([-1.0, 1.0])
        h += a * np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * r * r))
    return h


def soil_patches(shape: tuple[int, int], cell_m: float, n_soils: int, patch_m: float,
                 rng: np.random.Generator) -> np.ndarray:
    """Soil index per node: patches of random shape, the arg-max of ``n_soils`` smooth random fields."""
    if n_soils == 1:
        return np.zeros(shape, dtype=np.int64)
    fields = np.stack([smooth_field(shape, cell_m, patch_m, rng) for _ in range(n_soils)])
    return np.argmax(fields, axis=0).astype(np.int64)


def soil_scatter(shape: tuple[int, int], cell_m: float, cov: float, corr_m: float,
                 rng: np.random.Generator) -> np.ndarray:
    """Per-node factor on the Bekker moduli: lognormal with coefficient of variation ``cov`` and correlation
    length ``corr_m`` (median 1; field measurements of k_phi scatter by 20-50 %, Wong Sec. 2.2)."""
    if cov <= 0:
        return np.ones(shape)
    sigma = math.sqrt(math.log(1 + cov * cov))
    return np.exp(sigma * smooth_field(shape, cell_m, corr_m, rng) - 0.5 * sigma * sigma)


def mud_holes(X: np.ndarray, Y: np.ndarray, rng: np.random.Generator, n: int, radius_m: tuple[float, float],
              depth_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Depressions (elevation change) and their mask: soft soil goes where the mask is set."""
    dz = np.zeros_like(X)
    mask = np.zeros(X.shape, dtype=bool)
    x0, x1, y0, y1 = X.min(), X.max(), Y.min(), Y.max()
    for _ in range(n):
        cx, cy = rng.uniform(x0, x1), rng.uniform(y0, y1)
        r = rng.uniform(*radius_m)
        d2 = ((X - cx) ** 2 + (Y - cy) ** 2) / (r * r)
        inside = d2 < 1
        dz[inside] -= depth_m * (1 - d2[inside]) ** 2
        mask |= inside
    return dz, mask


def old_ruts(X: np.ndarray, Y: np.ndarray, rng: np.random.Generator, n: int, depth_m: float,
             gauge_m: float = 1.6, width_m: float = 0.35) -> np.ndarray:
    """Rut depth [m] of ``n`` earlier vehicles: pairs of ruts along gently curving random paths."""
    rut = np.zeros_like(X)
    x0, x1, y0, y1 = X.min(), X.max(), Y.min(), Y.max()
    xs = X[:, 0]
    for _ in range(n):
        yc = rng.uniform(y0 + 0.3 * (y1 - y0), y1 - 0.3 * (y1 - y0))
        amp = rng.uniform(0, 0.15 * (y1 - y0))
        wl = rng.uniform(20, 80)
        ph = rng.uniform(0, 2 * np.pi)
        yline = yc + amp * np.sin(2 * np.pi * xs / wl + ph)
        d = depth_m * rng.uniform(0.5, 1.0)
        for side in (-0.5, 0.5):
            dist = np.abs(Y - (yline[:, None] + side * gauge_m))
            prof = np.clip(1 - (dist / (0.5 * width_m)) ** 2, 0, None)
            rut = np.maximum(rut, d * prof)
    return rut


def loop_course(cx: float, cy: float, half_length: float, half_width: float, n: int = 400,
                figure_eight: bool = True) -> np.ndarray:
    """Waypoints of a closed course: a figure of eight (it crosses itself, so the vehicle meets its own ruts
    every lap) or an ellipse."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    if figure_eight:
        x = cx + half_length * np.sin(t)
        y = cy + half_width * np.sin(t) * np.cos(t)
    else:
        x = cx + half_length * np.cos(t)
        y = cy + half_width * np.sin(t)
    return np.stack([x, y], axis=1)
