"""The discretised catenary of one span between two road wheels (Garber & Wong's ODE ``T z'' = q`` in the
real-time model's discrete form).

The span's pressure is lumped into 6 point forces at x_i = i L / 5 (i = 0..5; the end forces belong to the
wheels).  Between them the track is a straight line under the mean tension T: integrating ``T z'' = -sum F_i
delta(x - x_i)`` twice gives a piecewise-linear line whose slope jumps by -F_i / T at each interior point;
the two integration constants follow from the line passing through both wheel vertices (u_0 = u_5 = 0).
The interior forces depend on the line itself (the sinkage at x_i), so the four offsets u_i along the
chord normal solve the nonlinear equilibrium

    T (u_{i+1} - 2 u_i + u_{i-1}) / ds + F_i(u_i) = 0,   F_i = b ds p(delta_i(u_i)),   i = 1..4,

by Newton on the tridiagonal Jacobian (u >= 0: a weightless track under tension cannot sag below its
chord).  The simulator warm-starts from the previous step's offsets, so one or two iterations per step
track the quasi-static shape.
"""
import numpy as np

from tracked_env.sim.jit import njit
from tracked_env.sim.soil import soil_pressure


@njit
def span_newton(u, tension, ds, b, delta0, ddelta_du, rut, n, keq, ku, rigid, damping, delta_prev, dt,
                n_iter, p_out):
    """Newton iterations for the 4 interior offsets of one span, in place.

    ``u`` (4,) offsets [m] (start values in, solution out); ``delta0`` (4,) sinkage at the start offsets;
    ``ddelta_du`` (4,) d(sinkage)/d(offset) (negative: lifting the line reduces sinkage); per-node soil
    arrays ``rut, n, keq, ku, rigid, damping``; ``delta_prev`` for the damping rate (dt <= 0: no damping).
    ``p_out`` (4,) receives the pressures at the returned offsets.  Returns the residual max-norm [N].
    """
    u0 = np.empty(4)
    for i in range(4):
        u0[i] = u[i]
    kt = tension / ds
    r = np.empty(4)
    dg = np.empty(4)
    cp = np.empty(4)
    dp = np.empty(4)
    res = 0.0
    for it in range(n_iter + 1):
        res = 0.0
        for i in range(4):
            d = delta0[i] + ddelta_du[i] * (u[i] - u0[i])
            p, dpdd, _ = soil_pressure(d, rut[i], n[i], keq[i], ku[i], rigid[i])
            if p > 0.0 and dt > 0.0:
                p += damping[i] * (d - delta_prev[i]) / dt
                dpdd += damping[i] / dt
                if p < 0.0:
                    p = 0.0
                    dpdd = 0.0
            p_out[i] = p
            left = u[i - 1] if i > 0 else 0.0
            right = u[i + 1] if i < 3 else 0.0
            r[i] = kt * (left - 2.0 * u[i] + right) + b * ds * p
            dg[i] = -2.0 * kt + b * ds * dpdd * ddelta_du[i]
            if abs(r[i]) > res:
                res = abs(r[i])
        if it == n_iter:
            break
        # Thomas algorithm for J du = -r, J tridiagonal with diag dg and off-diagonals kt
        for i in range(4):
            cp[i] = dg[i]
            dp[i] = -r[i]
        for i in range(1, 4):
            w = kt / cp[i - 1]
            cp[i] -= w * kt
            dp[i] -= w * dp[i - 1]
        dp[3] /= cp[3]
        for i in range(2, -1, -1):
            dp[i] = (dp[i] - kt * dp[i + 1]) / cp[i]
        for i in range(4):
            step = dp[i]
            # safeguard for concave soils (n < 1, dp/dz -> inf at z -> 0): a step may lift a node at most
            # 90 % of the way out of the soil, so the iterate never jumps over the contact boundary
            d = delta0[i] + ddelta_du[i] * (u[i] - u0[i])
            if d > 0.0 and ddelta_du[i] < 0.0 and step > 0.0:
                lim = 0.9 * d / (-ddelta_du[i])
                if step > lim:
                    step = lim
            v = u[i] + step
            u[i] = v if v > 0.0 else 0.0
    return res
