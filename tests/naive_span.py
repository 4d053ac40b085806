"""Slow reference for one catenary span's equilibrium (the kernel ``track.span_newton``), written again from
the equations in plain numpy / scipy: no numba, nothing imported from ``tracked_env.sim.track`` or
``tracked_env.sim.soil``.

A span has 6 points x_i = i ds (i = 0..5); the end offsets are the wheel vertices, u_0 = u_5 = 0, the four
interior offsets u_1..u_4 (here ``u[0..3]``) are the unknowns.  At node i

    sinkage   d_i(u) = delta_i + ddu_i (u_i - ustart_i)                       (ddu_i < 0)
    static    p_s(d) = rigid: k_eq d (d > 0) else 0
                       deformable: 0 if d <= rut, else min(k_eq d^n, k_u (d - rut))
    damped    rate = (p_s - ps_prev) / (k_u dt) (the elastic rate; k_u = k_eq when rigid), g = min(1, p_s / P_RAMP);
              ps_prev defaults to p_s(delta_prev - vconv dt), the pressure a step before
              p = max(0, p_s + g damp rate)  (p = p_s when dt <= 0;  p = 0 when p_s = 0)
    residual  r_i = (T / ds) (u_{i-1} - 2 u_i + u_{i+1}) + b ds w_span_i p_i.

-r is the gradient of the strictly convex energy

    E(u) = T / (2 ds) sum_{i=0..4} (u_{i+1} - u_i)^2 - sum_i b ds w_span_i int_{ustart_i}^{u_i} p_i(v) dv,

whose quadratic part alone has the smallest Hessian eigenvalue LAMBDA (T / ds), LAMBDA = 2 - 2 cos(pi / 5);
the pressure part is convex (p_i is nondecreasing in d_i, d_i decreasing in u_i).  So E is LAMBDA T / ds
strongly convex and for any u:  |u - u*|_2 <= |r(u)|_2 / (LAMBDA T / ds).

Bounds u_i <= u_max_i (a node meeting a wheel's shoe or arc; +inf: free) make it the convex problem
min E subject to u <= u_max, with the KKT conditions r_i = 0 (u_i < u_max_i) or r_i >= 0 (u_i = u_max_i:
the node is held, its reaction r_i goes to the wheel).  The projected residual pi_i = r_i, except 0 for a
held node with r_i > 0, replaces r in the bound: |u - u*|_2 <= |pi(u)|_2 / (LAMBDA T / ds) for feasible u
(strong monotonicity plus grad E(u*) . (u - u*) >= 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import integrate, optimize
from scipy.linalg import solve_banded

P_RAMP = 2000.0                          # [Pa]
N = 4                                    # interior nodes of a span
LAMBDA = 2.0 - 2.0 * math.cos(math.pi / 5.0)   # smallest eigenvalue of the 4x4 (-1, 2, -1) matrix


@dataclass
class Span:
    T: float
    ds: float
    b: float
    dt: float
    ustart: np.ndarray
    delta: np.ndarray
    ddu: np.ndarray
    rut: np.ndarray
    n: np.ndarray
    keq: np.ndarray
    ku: np.ndarray
    rigid: np.ndarray            # bool
    damp: np.ndarray
    delta_prev: np.ndarray
    vconv: np.ndarray
    w_span: np.ndarray
    u_max: np.ndarray = None     # +inf: free
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.u_max is None:
            self.u_max = np.full(N, np.inf)

    @property
    def ps_prev(self):
        """The elastic-plastic pressure a step before [Pa]: the static law at delta_prev - vconv dt."""
        dt = self.dt if self.dt > 0 else 1e-3
        return np.array([static_pressure(self.delta_prev[i] - self.vconv[i] * dt, self.rut[i], self.n[i],
                                         self.keq[i], self.ku[i], bool(self.rigid[i]))[0] for i in range(N)])

    @property
    def kt(self):
        return self.T / self.ds

    @property
    def mu(self):
        """Strong convexity constant of E [N/m]."""
        return LAMBDA * self.T / self.ds


# ---------------------------------------------------------------------------------------------------------
# pressure law
# ---------------------------------------------------------------------------------------------------------
def static_pressure(d, rut, n, keq, ku, rigid):
    """(p_s [Pa], yields): the elastic-plastic law."""
    if rigid:
        return (keq * d if d > 0.0 else 0.0), False
    if d <= rut:
        return 0.0, False
    virgin = keq * d ** n
    reload = ku * (d - rut)
    if virgin < reload:
        return virgin, True
    return reload, False


def node_pressure(sp: Span, i: int, d: float):
    """(p, p_s, yields) of node i at sinkage d."""
    ps, yl = static_pressure(d, sp.rut[i], sp.n[i], sp.keq[i], sp.ku[i], bool(sp.rigid[i]))
    if ps == 0.0 or sp.dt <= 0.0 or sp.damp[i] == 0.0:
        return ps, ps, yl
    ku = sp.keq[i] if sp.rigid[i] else sp.ku[i]
    rate = (ps - sp.ps_prev[i]) / (ku * sp.dt)
    g = min(1.0, ps / P_RAMP)
    return max(0.0, ps + g * sp.damp[i] * rate), ps, yl


def sinkage(sp: Span, u):
    return sp.delta + sp.ddu * (np.asarray(u, float) - sp.ustart)


def pressures(sp: Span, u):
    """Arrays (p, p_s, yld) at the offsets u."""
    d = sinkage(sp, u)
    out = np.array([node_pressure(sp, i, d[i]) for i in range(N)], dtype=float)
    return out[:, 0], out[:, 1], out[:, 2]


def residual(sp: Span, u):
    u = np.asarray(u, float)
    full = np.concatenate([[0.0], u, [0.0]])
    p = pressures(sp, u)[0]
    return sp.kt * (full[:-2] - 2.0 * full[1:-1] + full[2:]) + sp.b * sp.ds * sp.w_span * p


def projected_residual(sp: Span, u, r=None):
    """pi: r, with 0 for a node on its bound that r presses against it (u_i >= u_max_i and r_i > 0)."""
    u = np.asarray(u, float)
    r = residual(sp, u) if r is None else r
    return np.where((u >= sp.u_max) & (r > 0.0), 0.0, r)


def max_residual(sp: Span, u):
    """The equilibrium's error measure [N]: max |pi_i| (max |r_i| without bounds)."""
    return float(np.max(np.abs(projected_residual(sp, u))))


def bounded(sp: Span):
    return bool(np.any(np.isfinite(sp.u_max)))


def force_scale(sp: Span, u):
    """Size of the terms that cancel in r [N] (for round-off allowances)."""
    u = np.asarray(u, float)
    p = pressures(sp, u)[0]
    return float(np.max(4.0 * sp.kt * np.abs(u) + sp.b * sp.ds * sp.w_span * p))


def stiffness(sp: Span, u, h=1e-9):
    """Largest |d r_i / d u_i| near u [N/m] (pressure slope by central differences)."""
    d = sinkage(sp, u)
    s = [abs(node_pressure(sp, i, d[i] + h)[0] - node_pressure(sp, i, d[i] - h)[0]) / (2 * h)
         * sp.b * sp.ds * sp.w_span[i] * abs(sp.ddu[i]) for i in range(N)]
    return 2.0 * sp.kt + max(s)


def residual_floor(sp: Span, u):
    """Round-off level of r at u [N]: the terms' size and the stiffness times the spacing of the offsets
    and sinkages at hand (an offset known to one ulp moves r by the stiffness times that ulp)."""
    u = np.asarray(u, float)
    mag = float(np.max(np.abs(u)) + np.max(np.abs(sp.ustart)) + np.max(np.abs(sp.delta))
                + np.max(np.abs(sp.delta_prev)))
    return 16.0 * np.finfo(float).eps * (force_scale(sp, u) + stiffness(sp, u) * mag)


# ---------------------------------------------------------------------------------------------------------
# solver 1: root of r by coordinate solves (nonlinear Gauss-Seidel, brentq per node) polished by hybr
# ---------------------------------------------------------------------------------------------------------
def _contact_threshold(sp: Span, i):
    return 0.0 if sp.rigid[i] else sp.rut[i]


def _coordinate_root(sp: Span, u, i):
    """u_i minimising E over u_i <= u_max_i with its neighbours fixed: the root of r_i (strictly decreasing
    in u_i), clipped at the bound."""
    return min(_coordinate_root_free(sp, u, i), sp.u_max[i])


def _coordinate_root_free(sp: Span, u, i):
    left = u[i - 1] if i > 0 else 0.0
    right = u[i + 1] if i < N - 1 else 0.0
    kt, wb = sp.kt, sp.b * sp.ds * sp.w_span[i]

    def ri(v):
        d = sp.delta[i] + sp.ddu[i] * (v - sp.ustart[i])
        return kt * (left - 2.0 * v + right) + wb * node_pressure(sp, i, d)[0]

    lo = 0.5 * (left + right)                       # r_i(lo) = wb p >= 0
    if ri(lo) <= 0.0:
        return lo
    # at and beyond the contact threshold p = 0 and r_i = kt (left + right - 2 v)
    v_free = sp.ustart[i] + (_contact_threshold(sp, i) - sp.delta[i]) / sp.ddu[i]
    hi = max(lo, v_free) + 1e-12 + 1e-9 * abs(v_free)
    step = 1e-6
    while ri(hi) > 0.0:                              # safety (should not happen)
        hi += step
        step *= 2.0
    return optimize.brentq(ri, lo, hi, xtol=1e-16, rtol=4 * np.finfo(float).eps, maxiter=500)


def solve_root(sp: Span, u0=None, tol=1e-9, max_sweeps=400):
    """u* with max |pi| <= max(tol, round-off floor) [N] (raises otherwise).  Projected Gauss-Seidel sweeps
    of exact coordinate minimisations (they converge on the strictly convex energy from any start),
    polished by scipy.optimize.root (hybr) on the equations of the nodes not held by their bound."""
    u = np.minimum(np.array(sp.ustart if u0 is None else u0, float), sp.u_max)
    best = u.copy()
    best_res = max_residual(sp, u)
    tol_in = tol
    sweeps = 0
    while sweeps < max_sweeps:
        for _ in range(8):
            for i in range(N):
                u[i] = _coordinate_root(sp, u, i)
            sweeps += 1
        res = max_residual(sp, u)
        if res < best_res:
            best, best_res = u.copy(), res
        tol = max(tol_in, residual_floor(sp, best))
        if best_res <= tol:
            return best
        r = residual(sp, u)
        held = (u >= sp.u_max) & (r > 0.0)
        free = ~held
        if np.any(free):
            def r_free(v):
                w = u.copy()
                w[free] = v
                return residual(sp, w)[free]
            sol = optimize.root(r_free, u[free], method="hybr", options={"xtol": 1e-15})
            cand = u.copy()
            cand[free] = sol.x
            if np.all(np.isfinite(cand)) and np.all(cand <= sp.u_max):
                res_h = max_residual(sp, cand)
                if res_h < best_res:
                    best, best_res = cand.copy(), res_h
                    u = cand.copy()
        if best_res <= tol:
            return best
    raise RuntimeError(f"reference root not found: max |r| = {best_res:.3g} N")


# ---------------------------------------------------------------------------------------------------------
# solver 2: minimise the energy (numerical integral of the pressure)
# ---------------------------------------------------------------------------------------------------------
def _node_energy(sp: Span, i, v):
    """-b ds w_i int_{ustart_i}^{v} p_i(s) ds along the offset (quad, with the law's kinks as break points)."""
    wb = sp.b * sp.ds * sp.w_span[i]
    a, c = sp.ustart[i], v
    if a == c:
        return 0.0

    def p_of(s):
        return node_pressure(sp, i, sp.delta[i] + sp.ddu[i] * (s - sp.ustart[i]))[0]

    # kinks in the sinkage: contact threshold, end of the ramp, virgin/reload crossing
    kinks_d = [_contact_threshold(sp, i)]
    if not sp.rigid[i]:
        try:
            kinks_d.append(optimize.brentq(lambda d: sp.keq[i] * d ** sp.n[i] - sp.ku[i] * (d - sp.rut[i]),
                                           sp.rut[i] + 1e-15, 10.0))
        except ValueError:
            pass
    kinks_u = [sp.ustart[i] + (kd - sp.delta[i]) / sp.ddu[i] for kd in kinks_d]
    lo, hi = min(a, c), max(a, c)
    pts = [k for k in kinks_u if lo < k < hi]
    val = integrate.quad(p_of, a, c, points=pts or None, epsabs=1e-14, epsrel=1e-13, limit=400)[0]
    return -wb * val


def energy(sp: Span, u):
    u = np.asarray(u, float)
    full = np.concatenate([[0.0], u, [0.0]])
    return 0.5 * sp.kt * float(np.sum(np.diff(full) ** 2)) + sum(_node_energy(sp, i, u[i]) for i in range(N))


def solve_min(sp: Span, u0=None):
    """argmin E (over u <= u_max) by scipy.optimize.minimize: Newton-CG without bounds (the exact gradient
    -r, Hessian-vector products by forward differences of it, the line search on the quad-integrated
    energy), L-BFGS-B with them."""
    u = np.minimum(np.array(sp.ustart if u0 is None else u0, float), sp.u_max)

    def grad(v):
        return -residual(sp, v)

    if bounded(sp):
        sol = optimize.minimize(lambda v: energy(sp, v), u, jac=grad, method="L-BFGS-B",
                                bounds=[(None, m if np.isfinite(m) else None) for m in sp.u_max],
                                options={"gtol": 1e-12, "ftol": 1e-16, "maxiter": 2000, "maxls": 60})
        return sol.x

    def hessp(v, p):
        s = float(np.linalg.norm(p))
        if s == 0.0:
            return np.zeros_like(p)
        h = 1e-9 / s
        return (grad(v + h * p) - grad(v)) / h

    sol = optimize.minimize(lambda v: energy(sp, v), u, jac=grad, hessp=hessp, method="Newton-CG",
                            options={"xtol": 1e-14, "maxiter": 500})
    return sol.x


# ---------------------------------------------------------------------------------------------------------
# the continuous string on flat soil: T w'' = b p(w), w(0) = w(L) = h  (offset from the chord u = h - w)
# ---------------------------------------------------------------------------------------------------------
def string_analytic_n1(T, L, b, k, h, x):
    """n = 1: w(x) = h cosh(lam (x - L/2)) / cosh(lam L / 2), lam = sqrt(b k / T)."""
    lam = math.sqrt(b * k / T)
    return h * np.cosh(lam * (np.asarray(x) - L / 2.0)) / math.cosh(lam * L / 2.0)


def string_bvp(T, L, b, k, n, h, tol=1e-8, guess=None):
    """scipy.integrate.solve_bvp of T w'' = b k max(w, 0)^n, w(0) = w(L) = h; returns the callable w(x).
    ``guess`` (x, w): an initial mesh and profile (default: the chord, 201 points)."""
    def f(x, y):
        w = np.maximum(y[0], 0.0)     # out of contact: no pressure
        return np.vstack([y[1], b * k * w ** n / T])

    def bc(ya, yb):
        return np.array([ya[0] - h, yb[0] - h])

    if guess is None:
        x = np.linspace(0.0, L, 201)
        y = np.vstack([np.full_like(x, h), np.zeros_like(x)])
    else:
        x, w0 = guess
        y = np.vstack([w0, np.gradient(w0, x)])
    sol = solve_bvp(f, bc, x, y, tol=tol, max_nodes=100000)
    if not sol.success:
        raise RuntimeError(sol.message)
    return lambda xx: sol.sol(np.asarray(xx))[0]


def solve_bvp(*a, **kw):
    return integrate.solve_bvp(*a, **kw)


def string_fd(T, L, b, k, n, h, m=1000, iters=100):
    """Fine finite differences of the same string (m interior points; p = 0 where w <= 0), Newton on the
    tridiagonal system with step halving on |F|.  Returns (x, w) including the ends."""
    dx = L / (m + 1)
    a = T / dx ** 2

    def F_of(w):
        lap = np.concatenate([[h], w, [h]])
        return a * (lap[:-2] - 2 * lap[1:-1] + lap[2:]) - b * k * np.maximum(w, 0.0) ** n

    w = np.full(m, h)
    F = F_of(w)
    for _ in range(iters):
        J = np.zeros((3, m))
        J[0, 1:] = a
        J[2, :-1] = a
        wp = np.maximum(w, 1e-300)
        J[1] = -2 * a - np.where(w > 0, b * k * n * wp ** (n - 1), 0.0)
        dw = solve_banded((1, 1), J, -F)
        lam = 1.0
        while True:
            w_new = w + lam * dw
            F_new = F_of(w_new)
            if np.linalg.norm(F_new) < np.linalg.norm(F) or lam < 1e-6:
                break
            lam *= 0.5
        w, F = w_new, F_new
        if np.max(np.abs(lam * dw)) < 1e-15:
            break
    return np.linspace(0.0, L, m + 2), np.concatenate([[h], w, [h]])
