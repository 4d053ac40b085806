"""ISO 8608 road roughness as 2-D random fields.

ISO 8608 gives the one-sided displacement PSD of a longitudinal profile, ``G_d(n) = G_d(n0) (n/n0)^-2``
with n0 = 0.1 cycles/m and the class means of G_d(n0) below (A..H, each class 4x the previous), valid for
0.011 <= n <= 2.83 cycles/m.  A 2-D field is needed so that the two tracks, 1.6 m apart, see correlated
but not identical profiles, and the correlation has to come from the field itself.  The field is built in
the wavenumber plane with an isotropic shape ``(kx^2 + ky^2)^(-3/2)`` (whose sections have the n^-2 slope),
and each longitudinal wavenumber kx is then scaled so that a profile along x has exactly ISO's PSD
integrated over its frequency bin, in expectation, within the band [n1, n2]; outside the band it is zero.
The elevation variance is therefore ``G_d(n0) n0^2 (1/n1 - 1/n2)``.
"""
from __future__ import annotations

import math

import numpy as np

N0 = 0.1                     # reference spatial frequency [cycles/m]
ISO_N_MIN, ISO_N_MAX = 0.011, 2.83   # ISO 8608 validity band [cycles/m]
ISO8608_CLASSES = {c: 16e-6 * 4 ** k for k, c in enumerate("ABCDEFGH")}   # G_d(n0) [m^3], class means


def class_gd0(road_class: str) -> float:
    if not isinstance(road_class, str) or road_class.upper() not in ISO8608_CLASSES:
        raise ValueError(f"road_class = {road_class!r} is not an ISO 8608 class; valid: A..H")
    return ISO8608_CLASSES[road_class.upper()]


def band(length_m: float, cell_m: float) -> tuple[float, float]:
    """The generated band: ISO's, limited by the field length and the grid's Nyquist frequency."""
    return max(ISO_N_MIN, 1.0 / length_m), min(ISO_N_MAX, 0.5 / cell_m)


def rms_expected(gd0: float, n1: float, n2: float) -> float:
    """sqrt(G_d(n0) n0^2 (1/n1 - 1/n2)) [m]."""
    return math.sqrt(gd0 * N0 * N0 * (1.0 / n1 - 1.0 / n2))


def _fast_len(n: int) -> int:
    """Smallest m >= n whose prime factors are 2, 3, 5 (fast FFT sizes)."""
    m = n
    while True:
        k = m
        for p in (2, 3, 5):
            while k % p == 0:
                k //= p
        if k == 1:
            return m
        m += 1


def iso8608_field(road_class: str, shape: tuple[int, int], cell_m: float, rng: np.random.Generator,
                  n_band: tuple[float, float] | None = None) -> np.ndarray:
    """Zero-mean elevation field (nx, ny) [m], first axis along x, with ISO 8608 class ``road_class``."""
    gd0 = class_gd0(road_class)
    nx, ny = shape
    if nx < 8 or ny < 2:
        raise ValueError(f"iso8608_field: shape {shape} too small (need at least 8 x 2 nodes)")
    if not (math.isfinite(cell_m) and cell_m > 0):
        raise ValueError(f"iso8608_field: cell_m = {cell_m!r} must be > 0")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"iso8608_field: rng must be a numpy.random.Generator, got {type(rng).__name__}")
    n1, n2 = band((nx - 1) * cell_m, cell_m) if n_band is None else n_band
    if not (0 < n1 < n2):
        raise ValueError(f"iso8608_field: band ({n1}, {n2}) must satisfy 0 < n1 < n2")
    Nx, Ny = _fast_len(nx), _fast_len(max(ny, 2))
    dkx, dky = 1.0 / (Nx * cell_m), 1.0 / (Ny * cell_m)
    kx = np.fft.fftfreq(Nx, d=cell_m)
    ky = np.fft.fftfreq(Ny, d=cell_m)
    k2 = kx[:, None] ** 2 + ky[None, :] ** 2
    with np.errstate(divide="ignore"):
        shape_s = np.where(k2 > 0, k2 ** -1.5, 0.0)
    col = shape_s.sum(axis=1) * dky                     # sum over ky of the shape, per kx
    # two-sided profile PSD P1(n) = G_d(n0) n0^2 / (2 n^2), integrated over each kx bin within [n1, n2]
    a = np.clip(np.abs(kx) - 0.5 * dkx, n1, n2)
    b = np.clip(np.abs(kx) + 0.5 * dkx, n1, n2)
    with np.errstate(divide="ignore", invalid="ignore"):
        p_bin = np.where(b > a, 0.5 * gd0 * N0 * N0 * (1.0 / a - 1.0 / b), 0.0)   # = integral of P1 over bin
        scale = np.where(col > 0, p_bin / (col * dkx), 0.0)
    spec = shape_s * scale[:, None]                     # two-sided density with the right profile PSD
    amp = np.sqrt(spec * dkx * dky)
    coef = amp * (rng.standard_normal((Nx, Ny)) + 1j * rng.standard_normal((Nx, Ny)))
    field = np.fft.ifft2(coef).real * (Nx * Ny)
    out = field[:nx, :ny]
    return out - out.mean()
