"""Scalar soil kernels: terrain lookup, Bekker pressure with Wong's unload/reload line, Janosi-Hanamoto shear
with the repetitive-shear memory.

Soil memory (Wong, *Theory of Ground Vehicles*, Sec. 2.5 "response to repetitive loading"; Wong 1989,
*Terramechanics and Off-Road Vehicles*): loaded to (z_u, p_u) on the virgin curve p = k_eq z^n, the soil
unloads along p = p_u - k_u (z_u - z) with k_u = k_0 + A_u z_u, reloads along the same line back to (z_u,
p_u) and then follows the virgin curve again.  The line reaches p = 0 at the plastic sinkage (the rut)
z_r = z_u - p_u / k_u.  Only z_r is stored (the multi-pass tiles' ``rut``): with p_u = k_eq z_u^n on the
virgin curve, z_u (and so k_u) follows from z_r (``reload_stiffness``), and the reload line is
p = k_u (z - z_r): the largest-pressure record is not needed.  Elastic spring-back of the surface is not
modelled: the surface is the plastic rut (the elastic part p / k_u recovers under the track only).
"""
import math

from tracked_env.params import SC
from tracked_env.jit import njit_inline
from tracked_env.sim.lut import exp_neg, power


@njit_inline
def _cell_of(x0, y0, cell, nx, ny, x, y):
    """Lower-left node (i, j) and fractions (tx, ty) of (x, y) on the grid of origin (x0, y0), ``cell``, nx x ny
    nodes; i = -1 when off the map."""
    fx = (x - x0) / cell
    fy = (y - y0) / cell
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
def grid_cell(gv, x, y):
    """Lower-left node (i, j) and fractions (tx, ty) of (x, y); i = -1 when off the map."""
    return _cell_of(gv[0], gv[1], gv[2], int(gv[3]), int(gv[4]), x, y)


@njit_inline
def memory_cell(gv, x, y):
    """``grid_cell`` on the memory grid (the multi-pass tiles: ``gv[5:8]``, the elevation grid's origin)."""
    return _cell_of(gv[0], gv[1], gv[5], int(gv[6]), int(gv[7]), x, y)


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
def soil_pressure(delta, rut, n, keq, ku, rigid, lut=False):
    """Normal pressure [Pa], its derivative dp/d(delta) [Pa/m] and whether the soil yields.

    ``delta``: sinkage below the original surface [m]; ``rut``: plastic sinkage already there [m].
    Virgin loading follows Bekker ``keq * delta**n`` (keq = k_c/b + k_phi, z0 = 1 m); below the virgin curve
    the soil reloads along Wong's line ``ku * (delta - rut)`` (``ku`` = ``reload_stiffness`` of the rut, which
    meets the virgin curve at the largest sinkage z_u); the pressure is the smaller of the two, and it yields
    where the virgin curve is the smaller: then the plastic sinkage becomes ``delta - p / k_u(delta)`` with
    the stiffness of the new z_u = delta (``plastic_sinkage``; the caller writes it into the multi-pass state).
    The smaller of two continuous nondecreasing functions: continuous and nondecreasing in delta for any
    ku > 0 (the span Newton relies on it), whatever the stored state.  On virgin soil (rut 0) the line is
    k_0 delta: an elastic toe up to where k_0 delta meets the virgin curve (0.01 mm on sandy loam).
    A rigid surface is the penalty ``keq * delta``.  ``lut``: the power from the table (``sim.lut``,
    relative error <= ``lut.pow_bound(n)``), else libm.
    """
    if rigid:
        if delta <= 0.0:
            return 0.0, 0.0, False
        return keq * delta, keq, False
    if delta <= rut:
        return 0.0, 0.0, False
    p_reload = ku * (delta - rut)
    p_virgin = keq * power(delta, n, lut)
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
def contact_pressure(delta, rut, n, keq, ku, rigid, damp, ps_prev, inv_dt, lut=False):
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
    ps, dps, yl = soil_pressure(delta, rut, n, keq, ku, rigid, lut)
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
def reload_stiffness(rut, n, keq, k0, a_u, lut=False):
    """Wong's unload/reload stiffness k_u = k_0 + A_u z_u [Pa/m] of soil with the plastic sinkage ``rut`` [m].

    z_u = rut + e, the largest sinkage reached, has its unloading line end at the rut: the elastic part e
    solves F(e) = e (a + A_u e) - keq (rut + e)^n = 0 with a = k_0 + A_u rut (p_u = keq z_u^n: the soil
    yielded on the virgin curve there).  One Newton step from e0 = keq rut^n / a, with (1 + x)^n, x = e0 / rut
    (capped at 1), from its cubic Taylor polynomial (one power in all); where F' <= a / 2 (a line hardly
    stiffer than the virgin curve: mm ruts) a fixed-point step instead.  Within 5e-5 of the exact root on the
    named soils at ruts of 2 mm - 20 cm (tests/sim/test_soil_memory.py): e is ~2 % of k_u / A_u, so k_u is
    insensitive to it.  rut <= 0 or A_u = 0: k_0.  Always >= k_0 > 0."""
    if rut <= 0.0 or a_u == 0.0:
        return k0
    a = k0 + a_u * rut
    p_r = keq * power(rut, n, lut)
    e0 = p_r / a
    x = e0 / rut
    if x > 1.0:
        x = 1.0
    g = 1.0 + n * x * (1.0 + 0.5 * (n - 1.0) * x * (1.0 + (n - 2.0) / 3.0 * x))     # (1 + x)^n
    dg = n * (1.0 + (n - 1.0) * x * (1.0 + 0.5 * (n - 2.0) * x))                      # its derivative
    dF = a + 2.0 * a_u * e0 - p_r * dg / rut
    if dF > 0.5 * a:
        e = e0 - (e0 * (a + a_u * e0) - p_r * g) / dF
    else:
        e = p_r * g / (a + a_u * e0)
    if e < 0.0:
        e = 0.0
    return a + a_u * e


@njit_inline
def plastic_sinkage(delta, p, ku, k0, a_u):
    """Plastic sinkage [m] left where the soil yields at sinkage ``delta`` [m] under the elastic-plastic
    pressure ``p`` [Pa]: the new largest sinkage z_u = delta less the elastic part of Wong's unloading line
    through it, p / (k_0 + A_u delta), never softer than the line ``ku`` [Pa/m] the soil had (it yields
    beyond its old z_u, so k_0 + A_u delta >= ku but for the interpolation between grid nodes; with A_u = 0
    and ku = k_0 it is the constant line's delta - p / k_0)."""
    k = k0 + a_u * delta
    if k < ku:
        k = ku
    return delta - p / k


@njit_inline
def soil_row(table, k, b):
    """(n, keq, k_0, rigid, c, tan_phi, K, damping, A_u, shear_reload) of soil k for track width b."""
    n = table[k, SC.n]
    keq = table[k, SC.k_c] / b + table[k, SC.k_phi]
    return (n, keq, table[k, SC.k_u], table[k, SC.rigid] > 0.5, table[k, SC.c],
            table[k, SC.tan_phi], table[k, SC.K], table[k, SC.damping], table[k, SC.A_u],
            table[k, SC.shear_reload])


@njit_inline
def janosi_hanamoto(p, j_mag, c, tan_phi, K, lut=False):
    """Shear stress magnitude [Pa] at pressure p and shear displacement magnitude j_mag (``lut``: exp from
    the table, relative error <= ``lut.exp_bound``)."""
    return (c + p * tan_phi) * (1.0 - exp_neg(j_mag / K, lut))


@njit_inline
def repeated_shear(j_new, j_res, ratio):
    """Shear displacement [m] of a soil element that a pass before left sheared by ``j_res`` [m] when the
    belt has sheared it by ``j_new`` [m] since it touched it: Holm's accumulation (Holm 1969, multi-pass
    tyres; Wong's multi-pass shear: the displacement of the following wheels adds to the soil's), regained
    over j_res / ``ratio`` of new displacement so that the stress is continuous and zero at j_new = 0 (an
    assumption: the residual is plastic, it carries no stress by itself): j_new + min(j_res, ratio j_new).
    Nondecreasing in j_new; ratio = 0 or j_res = 0: j_new."""
    r = ratio * j_new
    return j_new + (j_res if j_res < r else r)


@njit_inline
def nearest_node(i, j, tx, ty):
    """The grid node nearest the point at fractions (tx, ty) of cell (i, j)."""
    return (i + 1 if tx >= 0.5 else i), (j + 1 if ty >= 0.5 else j)
