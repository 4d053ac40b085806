"""Scalar soil kernels: terrain lookup, Bekker pressure with unload/reload, Janosi-Hanamoto shear."""
import math

from tracked_env.params import SC
from tracked_env.jit import njit_inline


@njit_inline
def grid_cell(gv, x, y):
    """Lower-left node (i, j) and fractions (tx, ty) of (x, y); i = -1 when off the map."""
    cell = gv[2]
    nx = int(gv[3])
    ny = int(gv[4])
    fx = (x - gv[0]) / cell
    fy = (y - gv[1]) / cell
    if not (fx >= 0.0 and fx <= nx - 1 and fy >= 0.0 and fy <= ny - 1):
        return -1, -1, 0.0, 0.0
    i = int(fx)
    j = int(fy)
    if i > nx - 2:
        i = nx - 2
    if j > ny - 2:
        j = ny - 2
    return i, j, fx - i, fy - j


@njit_inline
def bilinear(grid, i, j, tx, ty):
    """Bilinear value at the fractions (tx, ty) of cell (i, j)."""
    return ((1.0 - tx) * (1.0 - ty) * grid[i, j] + tx * (1.0 - ty) * grid[i + 1, j]
            + (1.0 - tx) * ty * grid[i, j + 1] + tx * ty * grid[i + 1, j + 1])


@njit_inline
def bilinear_grad(grid, i, j, tx, ty, cell):
    """(dh/dx, dh/dy) of the bilinear surface."""
    gx = ((1.0 - ty) * (grid[i + 1, j] - grid[i, j]) + ty * (grid[i + 1, j + 1] - grid[i, j + 1])) / cell
    gy = ((1.0 - tx) * (grid[i, j + 1] - grid[i, j]) + tx * (grid[i + 1, j + 1] - grid[i + 1, j])) / cell
    return gx, gy


@njit_inline
def soil_pressure(delta, rut, n, keq, ku, rigid):
    """Normal pressure [Pa], its derivative dp/d(delta) [Pa/m] and whether the soil yields.

    ``delta``: sinkage below the original surface [m]; ``rut``: plastic sinkage already there [m].
    Virgin loading follows Bekker ``keq * delta**n`` (keq = k_c/b + k_phi, z0 = 1 m); below the virgin curve
    the soil reloads along the stiff line ``ku * (delta - rut)`` (Wong's repetitive loading); the pressure is
    the smaller of the two, and it yields where the virgin curve is the smaller: then the plastic sinkage
    becomes ``delta - p / ku`` (the caller writes it into the multi-pass state).
    A rigid surface is the penalty ``keq * delta``.
    """
    if rigid:
        if delta <= 0.0:
            return 0.0, 0.0, False
        return keq * delta, keq, False
    if delta <= rut:
        return 0.0, 0.0, False
    p_reload = ku * (delta - rut)
    p_virgin = keq * delta ** n
    if p_virgin < p_reload:
        return p_virgin, n * p_virgin / delta, True
    return p_reload, ku, False


# [Pa] the soil / pad damping is ramped in over the first P_RAMP of elastic pressure, so the contact
# pressure is continuous (and nondecreasing) in the sinkage: below P_RAMP the law is Hunt-Crossley's
# p_s (1 + c rate / P_RAMP), above it p_s + c rate.  With damping that switches on at first contact the
# span equilibrium has no root near the contact boundary and Newton cycles (measured: 12-21 % of span
# solves on sandy loam); 2 kPa is 5 % of the vehicle's mean ground pressure.
P_RAMP = 2.0e3


@njit_inline
def contact_pressure(delta, rut, n, keq, ku, rigid, damp, ps_prev, inv_dt):
    """Contact pressure with damping: (p, dp/d delta, p_static, yields).

    ``p_static`` is the elastic-plastic pressure of ``soil_pressure`` (the only one the multi-pass state
    sees).  The damping ``damp`` [Pa s/m] is a dashpot in parallel with the soil's elastic spring only (a
    Kelvin-Voigt element in series with Bekker's plastic flow): it acts on the elastic sinkage rate of the belt,
    (p_s - ``ps_prev``) / (k_u dt) [m/s] with ``ps_prev`` the elastic-plastic pressure the same piece of belt
    had a step before (the caller transports it with the belt), which is the full sinkage rate on the reload
    line and nearly nothing while the soil yields (dp_s / d delta << k_u), so rolling into virgin soil costs
    no viscous drag; ramped in over P_RAMP.  p = max(0, p_s + min(1, p_s / P_RAMP) damp rate_e): continuous
    and nondecreasing in delta (Newton on the span equilibrium converges).  ``inv_dt`` = 1 / dt [1/s].
    """
    ps, dps, yl = soil_pressure(delta, rut, n, keq, ku, rigid)
    p, dp = damped_pressure(ps, dps, damp, (ps - ps_prev) / ku * inv_dt, dps / ku * inv_dt)
    return p, dp, ps, yl


@njit_inline
def damped_pressure(ps, dps, damp, rate, drate):
    """The damping of ``contact_pressure`` on an elastic-plastic pressure ``ps`` [Pa] (its derivative
    ``dps`` [Pa/m]) for the elastic sinkage ``rate`` [m/s] (its derivative ``drate`` [1/s]):
    (p, dp/d delta).  Nondecreasing in delta for any nondecreasing ps and rate: where the damped value
    is positive its slope is positive, elsewhere it is 0."""
    if ps <= 0.0 or damp == 0.0:
        return ps, dps
    if ps < P_RAMP:
        g = ps / P_RAMP
        dg = dps / P_RAMP
    else:
        g = 1.0
        dg = 0.0
    p = ps + g * damp * rate
    if p <= 0.0:
        return 0.0, 0.0
    return p, dps + damp * (dg * rate + g * drate)


@njit_inline
def soil_row(table, k, b):
    """(n, keq, ku, rigid, c, tan_phi, K, damping) of soil k for track width b."""
    n = table[k, SC.n]
    keq = table[k, SC.k_c] / b + table[k, SC.k_phi]
    return (n, keq, table[k, SC.k_u], table[k, SC.rigid] > 0.5, table[k, SC.c],
            table[k, SC.tan_phi], table[k, SC.K], table[k, SC.damping])


@njit_inline
def janosi_hanamoto(p, j_mag, c, tan_phi, K):
    """Shear stress magnitude [Pa] at pressure p and shear displacement magnitude j_mag."""
    return (c + p * tan_phi) * (1.0 - math.exp(-j_mag / K))


@njit_inline
def nearest_node(i, j, tx, ty):
    """The grid node nearest the point at fractions (tx, ty) of cell (i, j)."""
    return (i + 1 if tx >= 0.5 else i), (j + 1 if ty >= 0.5 else j)
