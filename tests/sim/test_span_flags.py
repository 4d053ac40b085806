"""The span equilibrium's tolerance, iteration cap and points per span are validated; a step that misses the
tolerance is flagged (status bit, outputs, env info), never balanced silently on the hull (issue 12)."""
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tracked_env.sim import layout as L
from tracked_env.sim.simulator import SPAN_TOL, Simulator
from terrains.terrain import Terrain

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("kw, words", [
    (dict(span_tol=0.0), ["span_tol", "[1e-09, 10000]"]),
    (dict(span_tol=-1.0), ["span_tol", "[1e-09, 10000]"]),
    (dict(span_tol=math.nan), ["span_tol"]),
    (dict(span_tol=True), ["span_tol"]),
    (dict(span_iter=0), ["span_iter", "[1, 200]"]),
    (dict(span_iter=201), ["span_iter", "[1, 200]"]),
    (dict(span_iter=2.5), ["span_iter"]),
])
def test_bad_solver_parameters_name_the_field_and_the_range(kw, words):
    with pytest.raises(ValueError) as e:
        Simulator(Terrain.flat("sandy_loam", length_m=20.0), **kw)
    for w in words:
        assert w in str(e.value)


def test_bad_points_per_span_name_the_variable_and_the_range():
    for bad in ("2", "49", "six"):
        env = dict(os.environ, TRACKED_ENV_SPAN_POINTS=bad, PYTHONPATH=str(ROOT))
        r = subprocess.run([sys.executable, "-c", "import tracked_env.sim.layout"], env=env, cwd="/tmp",
                           capture_output=True, text=True)
        assert r.returncode != 0
        assert "TRACKED_ENV_SPAN_POINTS" in r.stderr and "[3, 48]" in r.stderr and "ValueError" in r.stderr


def _drive(sim, seconds, speed=3.0):
    sim.place(x=5.0, speed=speed)
    sim.command(speed=speed)
    res, unconv, its, n = 0.0, 0.0, 0.0, 0
    for _ in range(int(round(seconds / 0.02))):
        sim.step(n_substeps=int(round(0.02 / sim.dt)))
        assert np.all(np.isfinite(sim.out)) and np.all(np.isfinite(sim.state))
        res = max(res, sim.out[0, L.OT.span_residual])
        unconv += sim.out[0, L.OT.span_unconverged]
        its += sim.out[0, L.OT.span_iters]
        n += int(round(0.02 / sim.dt))
    return res, unconv, its / n


def test_the_default_solve_meets_its_tolerance_on_soft_soil_every_substep():
    sim = Simulator(Terrain.flat("sandy_loam", length_m=40.0))
    res, unconv, its = _drive(sim, 3.0)
    assert unconv == 0 and res <= SPAN_TOL
    assert not sim.status()["unconverged"]
    assert 0.0 < its <= 4 * 8                   # 8 spans: Newton converges in a few iterations each


def test_an_unreachable_tolerance_is_flagged_not_hidden():
    sim = Simulator(Terrain.flat("sandy_loam", length_m=40.0), span_tol=1e-9, span_iter=1)
    res, unconv, its = _drive(sim, 1.0)
    assert unconv > 0 and res > 1e-9
    assert sim.status()["unconverged"] and not sim.status()["diverged"]
    assert int(sim.out[0, L.OT.status]) & L.STATUS_UNCONVERGED
    assert its <= 8.0 + 1e-12                  # the cap: one iteration per span and substep


def test_the_env_reports_the_span_residual_and_convergence_in_info():
    import gymnasium as gym
    import tracked_env  # noqa: F401
    env = gym.make("TrackedVehicle-v0", terrain="sandy_loam")
    env.reset(seed=3)
    for _ in range(10):
        _, _, term, trunc, info = env.step(np.zeros(8, np.float32))
        assert info["span_converged"] is True or info["span_converged"] == 1.0
        assert 0.0 <= info["span_residual"] <= SPAN_TOL
    env.close()
