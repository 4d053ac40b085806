"""``track.span_newton`` (one catenary span's equilibrium) against the slow reference ``tests/naive_span.py``.

The reference solves r(u) = 0 independently (Gauss-Seidel of exact brentq coordinate solves plus
scipy.optimize.root; cross-checked by minimising the convex energy with scipy.optimize.minimize).  The
energy is LAMBDA T / ds strongly convex, so any offsets u satisfy |u - u*|_2 <= |r(u)|_2 / (LAMBDA T / ds)
(with the wheel-patch bounds u <= u_max: the projected residual): the kernel's answer is compared with the
reference's within that rigorous bound, and at a tight tolerance to 1e-9 m.

Measured on the seeded random set (300 spans, tol 1e-3 N, cap 30; kernel of this writing): mean 3.0
iterations, median 3, one span (#289: T = 141 N, dt = 1e-4, heavy damping) unconverged at 30 (converges in 40);
with N_LINE_SEARCH = 40 instead of 12: mean 2.7, max 8, all converged.  Low tension (100-300 N) with dt 1e-4:
4 of 150 unconverged at 30 (0 with N_LINE_SEARCH = 40).
The 6-point discretisation against the continuous string T w'' = b k w^n (solve_bvp): max_i |u_i - u(x_i)|
<= (chi / 12) max u with chi = (lambda ds)^2, lambda^2 = b p'(h) / T (the second difference's truncation
error: it tends to chi / 12 as ds -> 0); at most 2.4 % of the chord sinkage h for chi <= 2 (4.2 % for
n <= 1 up to chi = 58, measured).
"""
import copy
import functools
import math

import numpy as np
import pytest

import naive_span as R
from tracked_env.sim.layout import NR, N_NODE_ROWS
from tracked_env.sim.track import node_block, span_newton

TOL = 1e-3          # [N]
CAP = 30
N_RANDOM = 300


# ---------------------------------------------------------------------------------------------------------
# problems
# ---------------------------------------------------------------------------------------------------------
def make_span(T, ds, b, dt, ustart, delta, ddu=-1.0, rut=0.0, n=1.0, keq=1e6, ku=5e7, rigid=False, damp=0.0,
              delta_prev=None, vconv=0.0, w_span=1.0, u_max=np.inf):
    f = lambda v: np.broadcast_to(np.asarray(v, float), (4,)).copy()
    delta = f(delta)
    return R.Span(float(T), float(ds), float(b), float(dt), f(ustart), delta, f(ddu), f(rut), f(n), f(keq), f(ku),
                  np.broadcast_to(np.asarray(rigid, bool), (4,)).copy(), f(damp),
                  delta.copy() if delta_prev is None else f(delta_prev), f(vconv), f(w_span), f(u_max))


def random_span(rng):
    """A span from the ranges of the brief: soils n 0.4..1.3, k_eq 1e5..5e6 (or rigid 5e7 with damping
    1.5e5), ruts 0..30 mm, sinkages -10..60 mm (independent per node or smooth along the span), rates up to
    +-0.3 m/s, damping 0..2e5, T 100..3e4 N, ds 0.02..0.1 m, w_span 0.2..1, random warm starts."""
    T = 10 ** rng.uniform(2.0, math.log10(3e4))
    ds = rng.uniform(0.02, 0.1)
    b = rng.uniform(0.2, 0.6)
    dt = float(rng.choice([0.0, 1e-4, 5e-4, 1e-3, 3e-3]))
    mode = rng.random()
    rigid = np.zeros(4, bool)
    if mode < 0.2:
        rigid[:] = True
    elif mode < 0.3:
        rigid = rng.random(4) < 0.5
    per_node = rng.random() < 0.3

    def draw(f):
        return np.array([f() for _ in range(4)]) if per_node else np.full(4, f())

    n = draw(lambda: rng.uniform(0.4, 1.3))
    keq = draw(lambda: 10 ** rng.uniform(5.0, math.log10(5e6)))
    ku = draw(lambda: 10 ** rng.uniform(6.0, 9.0))
    rut = draw(lambda: rng.uniform(0.0, 0.03) * (rng.random() < 0.6))
    damp = draw(lambda: rng.uniform(0.0, 2e5) * (rng.random() < 0.8))
    keq = np.where(rigid, 5e7, keq)
    damp = np.where(rigid, 1.5e5, damp)
    n = np.where(rigid, 1.0, n)
    rut = np.where(rigid, 0.0, rut)
    if rng.random() < 0.5:
        delta = rng.uniform(-0.01, 0.06, 4)
    else:                                   # smooth along the span, sometimes shallow (the damping ramp)
        a, c = rng.uniform(-0.01, 0.06, 2) * (0.05 if rng.random() < 0.3 else 1.0)
        delta = a + (c - a) * np.arange(1, 5) / 5 + rng.normal(0, 0.002, 4)
    rate = rng.uniform(-0.3, 0.3, 4)
    delta_prev = delta - rate * (dt if dt > 0 else 1e-3)
    vconv = rng.uniform(-0.3, 0.3, 4)
    ustart = rng.uniform(-0.005, 0.04, 4) * (rng.random() < 0.8)
    sp = make_span(T, ds, b, dt, ustart, delta, ddu=-rng.uniform(0.6, 1.0, 4), rut=rut, n=n, keq=keq, ku=ku,
                   rigid=rigid, damp=damp, delta_prev=delta_prev, vconv=vconv, w_span=rng.uniform(0.2, 1.0, 4))
    if rng.random() < 0.25:
        # the wheels' patches (kernel row u_max): bounds near and below the free solution, the end nodes
        # sometimes on a shoe (u_max = 0)
        u_free = R.solve_root(sp)
        pick = rng.random(4) < 0.6
        sp.u_max = np.where(pick, u_free * rng.uniform(0.3, 1.1, 4) + rng.uniform(-1e-3, 1e-3, 4), np.inf)
        if rng.random() < 0.5:
            sp.u_max[[0, 3]] = 0.0
    return sp


@functools.lru_cache(maxsize=1)
def _random_spans():
    rng = np.random.default_rng(20240611)
    return tuple(random_span(rng) for _ in range(N_RANDOM))


def random_spans():
    return copy.deepcopy(list(_random_spans()))


def to_block(sp, o=0, n_cols=4, fill=None):
    nd = node_block(n_cols) if fill is None else fill.copy()
    c = slice(o, o + 4)
    nd[NR.delta, c], nd[NR.ddu, c], nd[NR.rut, c], nd[NR.n_exp, c] = sp.delta, sp.ddu, sp.rut, sp.n
    nd[NR.k_eq, c], nd[NR.k_u, c], nd[NR.rigid, c], nd[NR.damp, c] = sp.keq, sp.ku, sp.rigid.astype(float), sp.damp
    nd[NR.ps_prev, c], nd[NR.w_span, c] = sp.ps_prev, sp.w_span
    nd[NR.k_u, c] = np.where(sp.rigid, sp.keq, sp.ku)          # as node_soil writes it: a pad's k_u is k_eq
    nd[NR.u_max, c] = np.where(np.isfinite(sp.u_max), sp.u_max, 1e9)     # 1e9: track.U_FREE
    # no half clipped by a wheel's patch (hf = hr = 0: the pressure is the node's own; the clipped halves'
    # line integral is tested in test_patch.py)
    nd[NR.hf, c] = nd[NR.hr, c] = nd[NR.clip, c] = 0.0
    return nd


SCRATCH = np.zeros(32)


def kernel(sp, tol=TOL, max_iter=CAP, o=0, n_cols=4, fill=None):
    u = sp.ustart.copy()
    nd = to_block(sp, o, n_cols, fill)
    SCRATCH[:] = 0.0
    res, it = span_newton(u, sp.T, sp.ds, sp.b, nd, o, sp.dt, tol, max_iter, SCRATCH)
    return u, res, it, nd


def check(sp, u, res, it, nd, tol=TOL, cap=CAP, o=0, u_ref=None, what=""):
    """The kernel's answer: converged within the cap; its (projected) residual the reference's at u and r
    left in scratch[4:8]; u feasible (<= u_max) and within the strong-convexity bound of the reference
    solution; u >= 0 without bounds (to that bound); rows p / ps / yld right."""
    msg = f"{what}: T={sp.T:.4g} ds={sp.ds:.3g} dt={sp.dt:g} rigid={sp.rigid} res={res:.3g} it={it}"
    assert np.isfinite(res) and np.all(np.isfinite(u)), msg
    assert res <= tol and it <= cap, msg
    assert np.all(u <= sp.u_max), msg
    floor = R.residual_floor(sp, u)
    assert res == pytest.approx(R.max_residual(sp, u), rel=1e-9, abs=floor), msg
    np.testing.assert_allclose(SCRATCH[4:8], R.residual(sp, u), rtol=1e-9, atol=floor, err_msg=msg)
    if u_ref is None:
        u_ref = R.solve_root(sp)
    pi = lambda v: np.linalg.norm(R.projected_residual(sp, v))
    bound = (pi(u) + pi(u_ref) + floor) / sp.mu
    assert np.linalg.norm(u - u_ref) <= bound * (1 + 1e-9) + 1e-15, (msg, u - u_ref, bound)
    if not R.bounded(sp):
        assert np.all(u >= -bound - 1e-15), msg      # a weightless track cannot sag below its chord
    check_rows(sp, u, nd, o, msg)
    return u_ref


def check_rows(sp, u, nd, o=0, msg=""):
    p, ps, yl = R.pressures(sp, u)
    c = slice(o, o + 4)
    ku = np.where(sp.rigid, sp.keq, sp.ku)
    rate = (ps - sp.ps_prev) / (ku * sp.dt) if sp.dt > 0 else np.zeros(4)
    allow = 1e-11 * (ps + sp.damp * np.abs(rate)) + 1e-9
    assert np.all(np.abs(nd[NR.p, c] - p) <= allow), (msg, nd[NR.p, c], p)
    assert np.all(np.abs(nd[NR.ps, c] - ps) <= 1e-11 * ps + 1e-9), (msg, nd[NR.ps, c], ps)
    assert np.array_equal(nd[NR.yld, c], yl), (msg, nd[NR.yld, c], yl)


def manufactured(sp, u_star):
    """The same span with its sinkages chosen so that ``u_star`` is the exact equilibrium: each node gets
    the pressure that balances the line's kink there (p = -T/ds lap(u*) / (b ds w)); a node with no kink
    is put exactly on its contact threshold (rut, or 0 when rigid)."""
    full = np.concatenate([[0.0], u_star, [0.0]])
    lap = full[:-2] - 2 * full[1:-1] + full[2:]
    assert np.all(lap <= 1e-15)
    delta = np.empty(4)
    for i in range(4):
        p_t = -sp.kt * lap[i] / (sp.b * sp.ds * sp.w_span[i])
        thr = 0.0 if sp.rigid[i] else sp.rut[i]
        if p_t <= 0.0:
            d = thr
        else:
            from scipy.optimize import brentq
            d = brentq(lambda x: R.node_pressure(sp, i, x)[0] - p_t, thr, thr + 1e3, xtol=1e-17, rtol=1e-15)
        delta[i] = d - sp.ddu[i] * (u_star[i] - sp.ustart[i])
    sp.delta = delta
    sp.u_max = np.full(4, np.inf)
    return sp


# ---------------------------------------------------------------------------------------------------------
# 1. random spans
# ---------------------------------------------------------------------------------------------------------
def _random_case(k, sp, its, its_tight):
    u_ref = R.solve_root(sp)
    assert R.max_residual(sp, u_ref) <= max(1e-9, R.residual_floor(sp, u_ref))
    o = k % 5
    fill = np.random.default_rng(k).uniform(-1, 1, (N_NODE_ROWS, 10))
    u, res, it, nd = kernel(sp, o=o, fill=fill)
    its.append(it)
    check(sp, u, res, it, nd, o=o, u_ref=u_ref, what=f"random {k}")
    untouched = np.ones(10, bool)
    untouched[o:o + 4] = False
    assert np.array_equal(nd[:, untouched], fill[:, untouched])        # other columns left alone
    # tight: round-off level (at least 1e-9 N), then u to 1e-9 m
    tight = max(1e-9, R.residual_floor(sp, u_ref))
    u2, res2, it2, nd2 = kernel(sp, tol=tight, max_iter=60)
    its_tight.append(it2)
    check(sp, u2, res2, it2, nd2, tol=tight, cap=60, u_ref=u_ref, what=f"random tight {k}")
    assert np.max(np.abs(u2 - u_ref)) <= 1e-9
    # the same physical problem from another warm start has the same solution
    if k % 3 == 0:
        sp0 = R.Span(**{**sp.__dict__, "ustart": np.zeros(4), "delta": R.sinkage(sp, np.zeros(4))})
        u3, res3, it3, nd3 = kernel(sp0)
        check(sp0, u3, res3, it3, nd3, u_ref=u_ref, what=f"random cold {k}")


def test_random_spans_converge_within_the_cap_to_the_reference_solution():
    its, its_tight, failed = [], [], []
    for k, sp in enumerate(random_spans()):
        try:
            _random_case(k, sp, its, its_tight)
        except AssertionError as e:
            failed.append(f"{k}: {str(e)[:300]}")
    its, its_tight = np.array(its), np.array(its_tight)
    print(f"\nspan_newton on {len(its)} random spans, tol {TOL} N: iterations mean {its.mean():.2f}, max {its.max()}, "
          f"histogram {np.bincount(its).tolist()}; tight tol: mean {its_tight.mean():.2f}, max {its_tight.max()}")
    assert not failed, f"{len(failed)} of {N_RANDOM} spans failed:\n" + "\n".join(failed)
    # Newton's local quadratic convergence (a wrong Jacobian still converges, linearly: mean 7 with a
    # wrong-signed back substitution)
    assert its.mean() <= 4.0 and np.median(its) <= 3 and its_tight.mean() <= 4.5


def test_reference_minimiser_and_root_agree():
    """The reference's two routes to u*: minimising the quad-integrated energy vs r = 0."""
    for k, sp in enumerate(random_spans()[:25]):
        u_root = R.solve_root(sp)
        u_min = R.solve_min(sp)
        allow = max(1e-8, 10 * np.linalg.norm(R.projected_residual(sp, u_min)) / sp.mu)
        assert np.max(np.abs(u_min - u_root)) <= allow, k
        assert R.energy(sp, u_root) <= R.energy(sp, u_min) + 1e-9 * abs(R.energy(sp, u_min)) + 1e-12


def test_manufactured_solutions_are_found_exactly():
    """Sinkages built so that a chosen line is the exact equilibrium (independent of any solver)."""
    rng = np.random.default_rng(7)
    for k in range(40):
        sp = random_span(rng)
        a = rng.uniform(1e-4, 0.02)
        u_star = a * np.sin(np.pi * np.arange(1, 5) / 5) * rng.uniform(0.5, 1.0)   # concave, positive
        sp = manufactured(sp, u_star)
        u, res, it, nd = kernel(sp)
        check(sp, u, res, it, nd, u_ref=u_star, what=f"manufactured {k}")


# ---------------------------------------------------------------------------------------------------------
# 2. hard cases
# ---------------------------------------------------------------------------------------------------------
def _run_all(spans, what):
    its = []
    for k, sp in enumerate(spans):
        u, res, it, nd = kernel(sp)
        check(sp, u, res, it, nd, what=f"{what} {k}")
        its.append(it)
    its = np.array(its)
    print(f"\n{what}: {len(its)} spans, iterations mean {its.mean():.2f}, max {its.max()}")
    return its


def test_node_exactly_on_the_contact_boundary():
    rng = np.random.default_rng(11)
    u_star = np.array([0.004, 0.006, 0.008, 0.005])           # no kink at node 2: p_2 = 0, d_2 = threshold
    spans = []
    for k in range(24):
        rigid = k % 4 == 0
        sp = make_span(10 ** rng.uniform(2.5, 4.4), rng.uniform(0.02, 0.1), 0.3, [0.0, 1e-3][k % 2],
                       ustart=[np.zeros(4), rng.uniform(0, 0.03, 4), u_star][k % 3] + 0.0,
                       delta=0.0, ddu=-1.0, rut=0.0 if rigid else rng.uniform(0, 0.03), n=rng.uniform(0.4, 1.3),
                       keq=5e7 if rigid else 10 ** rng.uniform(5, 6.7), rigid=rigid,
                       damp=1.5e5 if rigid else rng.uniform(0, 2e5), vconv=rng.uniform(-0.3, 0.3))
        sp = manufactured(sp, u_star)
        sp.delta_prev = sp.delta + rng.uniform(-3e-4, 3e-4, 4)
        spans.append(manufactured(sp, u_star))     # again: the pressure law depends on delta_prev
    for k, sp in enumerate(spans):
        u, res, it, nd = kernel(sp)
        check(sp, u, res, it, nd, u_ref=u_star, what=f"boundary {k}")
    # every node exactly on its threshold at the start, no kink: nothing to do
    for rigid in (False, True):
        sp = make_span(5e3, 0.08, 0.3, 1e-3, np.zeros(4), 0.01 * (not rigid), rut=0.01 * (not rigid),
                       rigid=rigid, keq=5e7 if rigid else 1e6, damp=1.5e5, vconv=0.3)
        u, res, it, nd = kernel(sp)
        assert res == 0.0 and it == 0 and np.all(u == 0.0)


def test_concave_soil_with_tiny_sinkage():
    """n = 0.4: dp/d delta = n k delta^(n-1) is unbounded as the sinkage goes to zero."""
    rng = np.random.default_rng(12)
    spans = []
    for k in range(60):
        us = rng.uniform(0, 1e-6, 4) * (k % 2)
        sp = make_span(10 ** rng.uniform(2, 4.5), rng.uniform(0.02, 0.1), 0.3, [0.0, 1e-3, 1e-4][k % 3], us,
                       delta=10 ** rng.uniform(-9, -6, 4), ddu=-rng.uniform(0.6, 1.0, 4), n=0.4,
                       keq=10 ** rng.uniform(5, 6.7), damp=rng.uniform(0, 2e5), vconv=rng.uniform(-0.3, 0.3, 4))
        sp.delta_prev = sp.delta - rng.uniform(-1e-6, 1e-6, 4)
        spans.append(sp)
    _run_all(spans, "tiny sinkage n=0.4")


def test_node_on_the_rut_and_on_the_reload_corner():
    rng = np.random.default_rng(13)
    spans = []
    for k in range(60):
        rut = rng.uniform(0.005, 0.03, 4)
        off = rng.choice([0.0, 1e-12, -1e-12, 1e-9, 1e-6], 4)
        sp = make_span(10 ** rng.uniform(2, 4.5), rng.uniform(0.02, 0.1), 0.3, [0.0, 1e-3][k % 2],
                       rng.uniform(0, 0.01, 4) * (k % 3 == 0), delta=rut + off, rut=rut,
                       n=rng.uniform(0.4, 1.3), keq=10 ** rng.uniform(5, 6.7), ku=10 ** rng.uniform(6, 9),
                       damp=rng.uniform(0, 2e5), vconv=rng.uniform(-0.3, 0.3, 4))
        sp.delta_prev = sp.delta - rng.uniform(-3e-4, 3e-4, 4)
        if k % 4 == 3:     # start on the corner where the reload line meets the virgin curve
            from scipy.optimize import brentq
            sp.n[:] = np.minimum(sp.n, 1.0)
            sp.ku[:] = np.maximum(sp.ku, 1e7)
            sp.delta = np.array([brentq(lambda d: sp.keq[i] * d ** sp.n[i] - sp.ku[i] * (d - sp.rut[i]),
                                        sp.rut[i] * (1 + 1e-12), 10.0) for i in range(4)])
        spans.append(sp)
    _run_all(spans, "on the rut")


def test_rigid_stiff_penalty_with_large_damping_rates():
    """k 5e7 Pa/m with 1.5e5 Pa s/m at dt 1e-4 (damping stiffness 1.5e9 Pa/m) and rates of +-0.3 m/s in the
    ramp (p_s < 2 kPa) and beyond: a backtracking on |r| stalls here; the energy line search must not."""
    rng = np.random.default_rng(14)
    spans = []
    for k in range(80):
        dt = [1e-4, 3e-4, 1e-3][k % 3]
        delta = 10 ** rng.uniform(-6, -2.7, 4) * rng.choice([1, 1, -1], 4)
        sp = make_span(10 ** rng.uniform(2, 4.5), rng.uniform(0.02, 0.1), rng.uniform(0.2, 0.6), dt,
                       rng.uniform(-0.002, 0.01, 4) * (k % 2), delta=delta, ddu=-rng.uniform(0.6, 1.0, 4),
                       rigid=True, keq=5e7, damp=1.5e5, delta_prev=delta - rng.uniform(-0.3, 0.3, 4) * dt,
                       vconv=rng.uniform(-0.3, 0.3, 4), w_span=rng.uniform(0.2, 1.0, 4))
        spans.append(sp)
    its = _run_all(spans, "rigid damped")
    assert its.max() <= 20


def test_low_tension_stiff_damped_contact_entry():
    """Tension near the 100 N floor, dt 1e-4 (implicit damping stiffness damp / dt ~ 1e9 Pa/m) and far warm
    starts: the Newton step of a node out of contact overshoots into a contact whose pressure jumps by
    ~1e5 Pa per 0.1 mm, so the energy's slope along the step is a near step function for the line search."""
    rng = np.random.default_rng(5)
    spans = []
    for k in range(150):
        dt = 1e-4
        delta = rng.uniform(-0.01, 0.05, 4)
        spans.append(make_span(rng.uniform(100, 300), rng.uniform(0.05, 0.1), rng.uniform(0.2, 0.6), dt,
                               rng.uniform(0, 0.04, 4), delta, ddu=-rng.uniform(0.6, 1.0, 4),
                               rut=rng.uniform(0, 0.02), n=rng.uniform(0.8, 1.2), keq=10 ** rng.uniform(5.5, 6.5),
                               ku=10 ** rng.uniform(6, 8), damp=rng.uniform(5e4, 2e5),
                               delta_prev=delta - rng.uniform(-0.3, 0.3, 4) * dt, vconv=rng.uniform(-0.3, 0.3, 4),
                               w_span=rng.uniform(0.2, 1.0, 4)))
    failed = []
    for k, sp in enumerate(spans):
        try:
            u, res, it, nd = kernel(sp)
            check(sp, u, res, it, nd, what=f"low tension {k}")
        except AssertionError as e:
            failed.append(str(e).splitlines()[0][:200])
    assert not failed, f"{len(failed)} of {len(spans)} failed:\n" + "\n".join(failed)


def test_wheel_patches_bound_the_line_and_held_nodes_push_on_the_wheel():
    """u_max: the end nodes on the shoes (0), the others under an arc just above or below the free line;
    warm starts above the bounds (clamped by the kernel)."""
    rng = np.random.default_rng(16)
    n_held = 0
    for k in range(60):
        sp = random_span(rng)
        sp.u_max = np.full(4, np.inf)
        u_free = R.solve_root(sp)
        u_max = u_free * rng.uniform(0.2, 1.2, 4) + rng.uniform(-2e-3, 5e-4, 4)
        u_max[[0, 3]] = np.where(rng.random(2) < 0.7, 0.0, u_max[[0, 3]])
        sp.u_max = np.where(rng.random(4) < 0.8, u_max, np.inf)
        sp.ustart = np.where(rng.random(4) < 0.5, np.where(np.isfinite(sp.u_max), sp.u_max, 0.0) + 0.01,
                             sp.ustart)
        u, res, it, nd = kernel(sp)
        u_ref = check(sp, u, res, it, nd, what=f"bounds {k}")
        r = R.residual(sp, u_ref)
        held = (u_ref >= sp.u_max) & (r > 0)
        n_held += held.sum()
        assert np.all(R.residual(sp, u)[held] > -TOL)          # the wheel takes a push, never a pull
    assert n_held >= 40

    rng = np.random.default_rng(15)
    for k in range(20):
        us = rng.uniform(0.02, 0.08, 4)
        rigid = k % 2 == 0
        sp = make_span(10 ** rng.uniform(2, 4.5), rng.uniform(0.02, 0.1), 0.3, 1e-3, us,
                       delta=-0.2 + rng.uniform(0, 0.05, 4), rut=0.0 if rigid else 0.02, rigid=rigid,
                       keq=5e7 if rigid else 1e6, damp=1.5e5, vconv=rng.uniform(-0.3, 0.3, 4))
        u, res, it, nd = kernel(sp)
        assert it == 1 and np.max(np.abs(u)) <= 1e-15 and res <= 1e-9, (k, u, res, it)
        assert np.all(nd[NR.p, :4] == 0.0) and np.all(nd[NR.ps, :4] == 0.0)


# ---------------------------------------------------------------------------------------------------------
# 3. tolerance and iteration cap
# ---------------------------------------------------------------------------------------------------------
def test_unreachable_tolerance_is_reported_not_hidden_and_each_iteration_lowers_the_energy():
    n_flagged = 0
    for k, sp in enumerate(random_spans()[:60]):
        u_in = np.minimum(sp.ustart, sp.u_max)          # the kernel starts from the warm start on its bounds
        e_prev = R.energy(sp, u_in)
        for m in (1, 2, 3):
            u, res, it, nd = kernel(sp, tol=1e-12, max_iter=m)
            assert np.isfinite(res) and np.all(np.isfinite(u)) and it <= m
            assert res == pytest.approx(R.max_residual(sp, u), rel=1e-9, abs=R.residual_floor(sp, u))
            check_rows(sp, u, nd, msg=f"cap {m} span {k}")
            e = R.energy(sp, u)
            assert e <= e_prev + 1e-10 * abs(e_prev) + 1e-12, (k, m, e, e_prev)
            e_prev = e
            if m == 1:
                n_flagged += res > 1e-12
                assert it == 1 or R.max_residual(sp, u_in) <= 1e-12
    assert n_flagged >= 50                  # one Newton step from a random warm start rarely reaches 1e-12 N


def test_huge_tolerance_returns_the_warm_start_with_zero_iterations():
    for k, sp in enumerate(random_spans()[:30]):
        u, res, it, nd = kernel(sp, tol=1e30)
        assert it == 0 and np.array_equal(u, np.minimum(sp.ustart, sp.u_max))
        assert res == pytest.approx(R.max_residual(sp, u), rel=1e-9, abs=R.residual_floor(sp, u))
        check_rows(sp, u, nd, msg=f"huge tol {k}")


# ---------------------------------------------------------------------------------------------------------
# 5. the 6-point span against the continuous string
# ---------------------------------------------------------------------------------------------------------
def _six_point(T, L, b, k, n, h):
    sp = make_span(T, L / 5, b, 0.0, np.zeros(4), h, ddu=-1.0, n=n, keq=k, ku=1e18)
    u, res, it, nd = kernel(sp, tol=1e-9, max_iter=CAP)
    assert res <= 1e-9
    return u


@pytest.mark.parametrize("n", [0.7, 1.0])
def test_six_point_span_against_the_continuous_string(n):
    """Flat soil at chord sinkage h under both wheels: T w'' = b k w^n, w(0) = w(L) = h (solve_bvp; a
    1000-point finite-difference solve and, for n = 1, the cosh solution check it).  The kernel's offsets
    at x_i = i L / 5 against h - w(x_i): relative error <= chi / 12 (chi = (lambda ds)^2, lambda^2 =
    b n k h^(n-1) / T), absolute <= 3 % of h (chi <= 2); halving the span quarters the error (second order)."""
    b, h = 0.3, 0.03
    worst = []
    for L in (0.2, 0.41, 0.6):
        for T in (2000.0, 8000.0, 30000.0):
            for p_h in (2e4, 8e4, 2e5):
                k = p_h / h ** n
                ds = L / 5
                chi = b * n * k * h ** (n - 1) / T * ds * ds
                if chi > 2.0:
                    continue
                xs = np.arange(1, 5) * ds
                w = R.string_bvp(T, L, b, k, n, h)
                uc = h - w(xs)
                xf, wf = R.string_fd(T, L, b, k, n, h)
                assert np.max(np.abs(uc - (h - np.interp(xs, xf, wf)))) <= 1e-7
                if n == 1.0:
                    np.testing.assert_allclose(w(xs), R.string_analytic_n1(T, L, b, k, h, xs), rtol=1e-8)
                u = _six_point(T, L, b, k, n, h)
                err = np.max(np.abs(u - uc))
                assert err <= chi / 12 * np.max(uc) * 1.001, (L, T, p_h, err / np.max(uc), chi / 12)
                assert err <= 0.03 * h
                worst.append((err / np.max(uc), err / h))
    # second order: the same soil and tension on spans of L and L / 2
    T, L = 8000.0, 0.41
    k = 2e4 / h ** n
    errs = []
    for LL in (L, L / 2, L / 4, L / 8):
        xs = np.arange(1, 5) * LL / 5
        uc = h - R.string_bvp(T, LL, b, k, n, h)(xs)
        errs.append(np.max(np.abs(_six_point(T, LL, b, k, n, h) - uc)) / np.max(uc))
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all(ratios > 3.0) and np.all(np.diff(ratios) > 0) and 3.8 < ratios[-1] < 4.2, errs
    worst = np.array(worst)
    print(f"\n6-point vs continuous string, n = {n}: max relative error {worst[:, 0].max():.3%}, "
          f"max error / h {worst[:, 1].max():.3%}; error ratios on halving the span {np.round(ratios, 2).tolist()}")
