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

from tracked_env.jit import njit
from tracked_env.sim.soil import soil_pressure


# rows of the per-node block ``nodes[row, node]`` the simulator fills for each side (N_NODES nodes)
(HF, HR, DLT, PR, YLD, SOIL, DDU, RUT, NEXP, KEQ, KU, RIG, DAMP, COH, TANPHI, KSH, DPREV, WF, WR, WT,
 GNX, GNY, GNZ, NXR, NZR) = range(25)
N_ROWS = 25


def node_block(n_nodes: int = 4) -> np.ndarray:
    """An empty per-node block (for tests and references): unit weights, no damping, no rut."""
    nd = np.zeros((N_ROWS, n_nodes))
    nd[WT] = 1.0
    nd[NEXP] = 1.0
    nd[KU] = 1e18
    return nd


@njit
def span_newton(u, tension, ds, b, nodes, o, dt, n_iter, scratch):
    """Newton iterations for the 4 interior offsets of one span, in place.

    ``u`` (4,) offsets [m] (start values in, solution out).  ``nodes`` is the per-node block; the span's
    interior nodes are columns o..o+3, read: DLT (sinkage at the start offsets), DDU (d sinkage / d offset,
    negative: lifting the line reduces sinkage), RUT, NEXP, KEQ, KU, RIG (1.0 rigid), DAMP, DPREV (sinkage
    of the previous step, for the damping rate; dt <= 0: no damping), WT (fraction of the node's length that
    carries pressure); written: PR (pressure at the returned offsets), YLD (1.0 where the soil yields).
    ``scratch`` (>= 20,) work space.  Returns the residual max-norm [N].
    """
    u0 = scratch[0:4]
    for i in range(4):
        u0[i] = u[i]
    kt = tension / ds
    r = scratch[4:8]
    dg = scratch[8:12]
    cp = scratch[12:16]
    dp = scratch[16:20]
    res = 0.0
    for it in range(n_iter + 1):
        res = 0.0
        for i in range(4):
            c = o + i
            d = nodes[DLT, c] + nodes[DDU, c] * (u[i] - u0[i])
            p, dpdd, yl = soil_pressure(d, nodes[RUT, c], nodes[NEXP, c], nodes[KEQ, c], nodes[KU, c],
                                        nodes[RIG, c] > 0.5)
            if p > 0.0 and dt > 0.0:
                p += nodes[DAMP, c] * (d - nodes[DPREV, c]) / dt
                dpdd += nodes[DAMP, c] / dt
                if p < 0.0:
                    p = 0.0
                    dpdd = 0.0
            nodes[PR, c] = p
            nodes[YLD, c] = 1.0 if yl else 0.0
            left = u[i - 1] if i > 0 else 0.0
            right = u[i + 1] if i < 3 else 0.0
            wb = b * ds * nodes[WT, c]
            r[i] = kt * (left - 2.0 * u[i] + right) + wb * p
            dg[i] = -2.0 * kt + wb * dpdd * nodes[DDU, c]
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
            c = o + i
            d = nodes[DLT, c] + nodes[DDU, c] * (u[i] - u0[i])
            if d > 0.0 and nodes[DDU, c] < 0.0 and step > 0.0:
                lim = 0.9 * d / (-nodes[DDU, c])
                if step > lim:
                    step = lim
            v = u[i] + step
            u[i] = v if v > 0.0 else 0.0
    return res
