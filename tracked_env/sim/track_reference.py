"""The catenary's analytic solution (n = 1) and its discretised form through the simulator's span kernel.

For a span of length L between two wheel vertices at sinkage h on flat soil with linear pressure
p = k w (Bekker, n = 1), the track sinkage w(x) solves T w'' = b k w with w(0) = w(L) = h:
w(x) = h cosh(lambda (x - L/2)) / cosh(lambda L / 2), lambda = sqrt(b k / T); the maximum deflection of
the line from the chord is h (1 - 1 / cosh(lambda L / 2)) at mid-span.
"""
from __future__ import annotations

import math

import numpy as np

from tracked_env.sim.layout import NR
from tracked_env.sim.track import node_block, span_newton


def analytic_deflection(T: float, L: float, b: float, k: float, h: float) -> float:
    lam = math.sqrt(b * k / T)
    return h * (1.0 - 1.0 / math.cosh(lam * L / 2.0))


def discrete_deflection(T: float, L: float, b: float, k: float, h: float, n_iter: int = 20) -> float:
    """Maximum offset of the simulator's discretised catenary (6 point forces) for the same case."""
    u = np.zeros(4)
    nd = node_block(4)
    nd[NR.delta] = h
    nd[NR.ddu] = -1.0
    nd[NR.k_eq] = k
    span_newton(u, T, L / 5.0, b, nd, 0, 0.0, 1e-9, n_iter, np.zeros(32))
    # the line is piecewise linear; its deflection at mid-span is the mean of the two middle offsets
    # (x_2 = 2L/5 and x_3 = 3L/5 straddle L/2), its largest node offset is max(u)
    return float(0.5 * (u[1] + u[2]))
