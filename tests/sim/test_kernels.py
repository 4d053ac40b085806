"""Each kernel against its slow reference."""
import math

import numpy as np
import pytest
from scipy.optimize import fsolve

import naive
from tracked_env.sim import soil as K
from tracked_env.sim.hull import solve6
from tracked_env.sim.layout import NR
from tracked_env.sim.track import node_block, span_newton
from tracked_env.sim.track_reference import analytic_deflection, discrete_deflection


def test_soil_pressure_matches_reference():
    rng = np.random.default_rng(0)
    for _ in range(2000):
        delta = rng.uniform(-0.05, 0.3)
        rut = rng.uniform(0, 0.2) * (rng.random() < 0.5)
        n = rng.uniform(0.3, 1.8)
        keq = 10 ** rng.uniform(5, 7)
        ku = 10 ** rng.uniform(6, 8)
        rigid = bool(rng.random() < 0.1)
        got = K.soil_pressure(delta, rut, n, keq, ku, rigid)
        ref = naive.soil_pressure(delta, rut, n, keq, ku, rigid)
        assert got[0] == pytest.approx(ref[0], rel=1e-12, abs=1e-9)
        assert got[1] == pytest.approx(ref[1], rel=1e-9, abs=1e-6)
        assert got[2] == ref[2]


def test_janosi_hanamoto_matches_formula():
    for p, j, c, tp, k in [(4e4, 0.01, 1e3, 0.5, 0.025), (0.0, 0.1, 4e3, 0.2, 0.01), (1e5, 0.0, 0, 0.8, 0.005)]:
        assert K.janosi_hanamoto(p, j, c, tp, k) == pytest.approx(naive.janosi_hanamoto(p, j, c, tp, k), rel=1e-14)


def test_bilinear_matches_reference_and_flags_off_map():
    rng = np.random.default_rng(1)
    grid = rng.normal(size=(7, 5))
    gv = np.array([-1.0, 2.0, 0.25, 7, 5])
    for _ in range(500):
        x = rng.uniform(-1.0, -1.0 + 6 * 0.25)
        y = rng.uniform(2.0, 2.0 + 4 * 0.25)
        i, j, tx, ty = K.grid_cell(gv, x, y)
        assert K.bilinear(grid, i, j, tx, ty) == pytest.approx(naive.bilinear(grid, -1.0, 2.0, 0.25, x, y), abs=1e-12)
    assert K.grid_cell(gv, -1.01, 2.1)[0] == -1
    assert K.grid_cell(gv, 0.0, 3.01)[0] == -1
    assert K.grid_cell(gv, math.nan, 2.1)[0] == -1


def test_bilinear_gradient_matches_finite_difference():
    rng = np.random.default_rng(2)
    grid = rng.normal(size=(6, 6))
    gv = np.array([0.0, 0.0, 0.1, 6, 6])
    x, y, h = 0.23, 0.31, 1e-6
    i, j, tx, ty = K.grid_cell(gv, x, y)
    gx, gy = K.bilinear_grad(grid, i, j, tx, ty, 0.1)
    f = lambda a, b: naive.bilinear(grid, 0, 0, 0.1, a, b)
    assert gx == pytest.approx((f(x + h, y) - f(x - h, y)) / (2 * h), rel=1e-6)
    assert gy == pytest.approx((f(x, y + h) - f(x, y - h)) / (2 * h), rel=1e-6)


@pytest.mark.parametrize("n_exp", [0.5, 0.7, 1.1, 1.6])
def test_span_newton_solves_the_discrete_catenary(n_exp):
    """Newton on the tridiagonal system against scipy's fsolve on the same equations."""
    T, ds, b = 8000.0, 0.082, 0.3
    delta0 = np.array([0.03, 0.028, 0.029, 0.031])
    slope = -np.ones(4)
    keq = np.full(4, 1.5e6)
    ku = np.full(4, 1e18)
    n = np.full(4, n_exp)
    rut = np.zeros(4)
    u = np.zeros(4)
    nd = node_block(4)
    nd[NR.delta], nd[NR.ddu], nd[NR.rut], nd[NR.n_exp], nd[NR.k_eq], nd[NR.k_u] = delta0, slope, rut, n, keq, ku
    res, _its = span_newton(u, T, ds, b, nd, 0, 0.0, 1e-9, 30, np.zeros(32))
    ref = fsolve(lambda v: naive.catenary_residual(v, T, ds, b, delta0, slope, rut, n, keq, ku), np.full(4, 0.01),
                 xtol=1e-13)
    assert res < 1e-6
    np.testing.assert_allclose(u, ref, atol=1e-10)
    assert np.all(u > 0)  # the soil lifts the line between the wheels


@pytest.mark.parametrize("T", [2000.0, 8000.0, 30000.0])
@pytest.mark.parametrize("k", [2e5, 2e6, 1e7])
def test_catenary_max_deflection_against_analytic_n1(T, k):
    """Discretised catenary vs T w'' = b k w (n = 1): maximum deflection within 5 %."""
    a = analytic_deflection(T, 0.41, 0.3, k, 0.03)
    d = discrete_deflection(T, 0.41, 0.3, k, 0.03)
    assert abs(d / a - 1) < 0.05


def test_solve6_matches_numpy():
    rng = np.random.default_rng(3)
    for _ in range(50):
        A = rng.normal(size=(6, 6)) + 6 * np.eye(6)
        b = rng.normal(size=6)
        x = b.copy()
        solve6(A.copy(), x)
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)
