"""The LQR of issue 15: its model is the simulator's own linearisation (central finite-difference pulse responses of
the kernel, realised by ERA), its gain the Riccati optimum of the ISO-weighted cost, its command within the limits.

Where the kernel is smooth (pavement, a damper of one slope through zero) the linear model must predict a small
response of the simulator within 10 %.  The shipped vehicle's damper has a kink at zero stroke rate (5 kN s/m in
bump, 12 kN s/m in rebound) and plastic soil loads and unloads on different curves: no linear model predicts
those within 10 %; the error is measured, its cause checked, and the 10 % claim on sandy loam is a strict xfail.
"""
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import tracked_env  # noqa: F401
from agents.evaluate import load_controller
from agents.lqr import (CHANNELS, HORIZON, LQRController, comfort_output, era, iso_filters, linearise, lqr_gain,
                        response, simulate, weighted_model)
from agents.study import STUDY_FILE
from tracked_env.observation import OBS
from tracked_env.params import VehicleParams

ROOT = Path(__file__).resolve().parents[2]
HULL = ("hull_vz", "roll_rate", "pitch_rate", "seat_acc_z")
STROKES = tuple(n for n in CHANNELS if n.startswith("stroke_") and not n.startswith("stroke_rate"))
VP = VehicleParams()
SMOOTH = dataclasses.replace(VP, damper_force_rebound=VP.damper_force_bump)   # one damper slope through zero


def _probe(dt: float, amp: float) -> np.ndarray:
    """(100, 8) a small command unlike the identification pulses: a different sum of three sines (0.5-3 Hz) on
    each actuator, peak about ``amp`` of the force limit, 2 s."""
    k = np.arange(100)[:, None]
    rng = np.random.default_rng(5)
    f, ph = rng.uniform(0.5, 3.0, (3, 8)), rng.uniform(0, 2 * np.pi, (3, 8))
    return amp * sum(np.sin(2 * np.pi * f[i] * k * dt + ph[i]) for i in range(3)) / 3


def _errors(a: np.ndarray, b: np.ndarray, names) -> dict:
    """Relative r.m.s. difference of a from b per channel."""
    return {n: float(np.linalg.norm(a[:, CHANNELS.index(n)] - b[:, CHANNELS.index(n)]) /
                     np.linalg.norm(b[:, CHANNELS.index(n)])) for n in names}


def _prediction_error(model: dict, amp: float = 0.04, names=HULL + STROKES) -> dict:
    env = model["env"]
    u = _probe(model["dt"], amp)
    nonlinear = response(env, u) - response(env, np.zeros_like(u))
    return _errors(simulate(model, u), nonlinear, names)


@pytest.fixture(scope="module")
def smooth():
    return linearise("rigid", vehicle=SMOOTH)


@pytest.fixture(scope="module")
def pavement():
    return linearise("rigid")


@pytest.fixture(scope="module")
def sandy_loam():
    return linearise("sandy_loam")


def test_the_linear_model_predicts_a_small_response_of_the_simulator_within_10_percent(smooth):
    err = _prediction_error(smooth)
    assert max(err.values()) < 0.10, err
    # and it is the simulator's response that is predicted, not zero: the probe moves every channel
    assert all(e < 0.10 for e in _prediction_error(smooth, amp=0.01).values())


def test_where_the_kernel_has_a_kink_the_error_is_measured_and_comes_from_the_kink(smooth, pavement, sandy_loam):
    """The shipped vehicle: the damper's two slopes make the response to -u differ from minus the response to u
    at every amplitude (a linear system's are equal); the linear model's error is larger than on the smooth
    kernel by as much, and still carries the response (error well below 100 %)."""
    def odd_defect(model):
        env, u = model["env"], _probe(model["dt"], 0.01)
        r0 = response(env, np.zeros_like(u))
        return _errors(-(response(env, -u) - r0), response(env, u) - r0, HULL)
    smooth_defect, kink_defect = odd_defect(smooth), odd_defect(pavement)
    assert max(smooth_defect.values()) < 0.01, smooth_defect
    assert min(kink_defect.values()) > 0.05, kink_defect
    e_smooth, e_pave, e_loam = (_prediction_error(m, names=HULL) for m in (smooth, pavement, sandy_loam))
    print("prediction error, smooth kernel:", e_smooth, "\nshipped vehicle on pavement:", e_pave,
          "\nshipped vehicle on sandy loam:", e_loam)
    assert np.mean(list(e_pave.values())) > 2 * np.mean(list(e_smooth.values()))
    for e in (e_pave, e_loam):
        assert e["hull_vz"] < 0.5 and e["seat_acc_z"] < 0.5, e


@pytest.mark.xfail(strict=True, reason="sandy loam loads on the virgin curve and unloads on the stiff reload line, "
                   "and the damper has a kink at zero: no linear model predicts its response within 10 %")
def test_on_sandy_loam_the_linear_model_predicts_within_10_percent(sandy_loam):
    err = _prediction_error(sandy_loam, names=HULL)
    assert max(err.values()) < 0.10, err


def test_the_realisation_reproduces_its_markov_parameters(smooth):
    h, A, B, C = smooth["markov"], smooth["A"], smooth["B"], smooth["C"]
    x = B.copy()
    for k in range(HORIZON // 2):
        assert np.linalg.norm(C @ x - h[k]) <= 0.05 * np.linalg.norm(h[k]) + 1e-3 * np.abs(h).max(), k
        x = A @ x


def test_era_recovers_a_known_system():
    A = np.array([[0.9, 0.2], [-0.2, 0.9]])
    B = np.array([[1.0], [0.5]])
    C = np.array([[1.0, 0.0], [0.3, 1.0]])
    h = np.array([C @ np.linalg.matrix_power(A, k) @ B for k in range(40)])
    A2, B2, C2, s = era(h, 2)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A2)), np.sort_complex(np.linalg.eigvals(A)),
                               atol=1e-8)
    np.testing.assert_allclose([C2 @ np.linalg.matrix_power(A2, k) @ B2 for k in range(10)], h[:10], atol=1e-8)
    with pytest.raises(ValueError, match=r"era: order = 0 is outside the valid range \[1, "):
        era(h, 0)


def test_the_comfort_outputs_are_the_iso_factored_accelerations_of_the_model(smooth):
    """z = Cz x + Dz u against the model's own simulated channels: seat a_z after the step (scaled back to
    m/s^2), pitch and roll accelerations as the rates' change over the step, times 1, 0.40 and 0.63; strokes [m]
    times sqrt(q_travel)."""
    u = _probe(smooth["dt"], 0.04)
    y = simulate(smooth, u)
    A, B = smooth["A"], smooth["B"]
    Cz, Dz = comfort_output(smooth, q_travel=4.0)
    x = np.zeros(A.shape[0])
    for k in range(1, len(u)):
        x = A @ x + B @ u[k - 1]
        z = Cz @ x + Dz @ u[k]
        dt = smooth["dt"]
        want = [5.0 * y[k, CHANNELS.index("seat_acc_z")],
                0.40 * (y[k, CHANNELS.index("pitch_rate")] - y[k - 1, CHANNELS.index("pitch_rate")]) / dt,
                0.63 * (y[k, CHANNELS.index("roll_rate")] - y[k - 1, CHANNELS.index("roll_rate")]) / dt]
        want += [2.0 * 0.1 * y[k, CHANNELS.index(s)] for s in STROKES]
        np.testing.assert_allclose(z, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_the_weighting_filters_are_the_iso_weightings():
    """The state-space filters' frequency response: the digital sections' (``comfort.digital_response``) to
    rounding, the analog weighting's within 3 % up to 4 Hz (the band of the hull's modes), nothing across."""
    from tracked_env.comfort import digital_response, response as analog
    Af, Bf, Cf, Df = iso_filters(0.02)
    f = np.array([0.5, 1.0, 2.0, 4.0, 8.0, 16.0])
    zz = np.exp(2j * np.pi * f * 0.02)
    H = np.array([Cf @ np.linalg.solve(z * np.eye(len(Af)) - Af, Bf) + Df for z in zz])     # (f, 3, 3)
    for i, w in enumerate(("Wk", "We", "We")):
        np.testing.assert_allclose(H[:, i, i], digital_response(w, f, 50.0), rtol=1e-6)
        np.testing.assert_allclose(np.abs(H[:4, i, i]), np.abs(analog(w, f[:4])), rtol=0.03)
        assert np.allclose(np.delete(H[:, i, :], i, axis=1), 0.0)


def _riccati_by_value_iteration(A, B, Q, R, S, tol=1e-12, max_iter=100000):
    """The slow, obvious reference: iterate the Riccati difference equation of the cost x'Qx + 2x'Su + u'Ru
    until P stops changing; the gain of its fixed point."""
    P = Q.copy()
    for _ in range(max_iter):
        G = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + S.T)
        P_next = Q + A.T @ P @ A - (A.T @ P @ B + S) @ G
        if np.linalg.norm(P_next - P) <= tol * np.linalg.norm(P):
            return G
        P = P_next
    raise AssertionError("value iteration did not converge")


def test_the_gain_is_the_riccati_optimum_and_stabilises_the_model(smooth):
    rho, qt = 0.3, 1e4
    K = lqr_gain(smooth, rho, qt)
    A, B, Z, W = weighted_model(smooth, qt)
    assert K.shape == (8, A.shape[0])
    assert np.max(np.abs(np.linalg.eigvals(A - B @ K))) < 1.0
    ref = _riccati_by_value_iteration(A, B, Z.T @ Z, rho * np.eye(8) + W.T @ W, Z.T @ W)
    np.testing.assert_allclose(K, ref, rtol=1e-6, atol=1e-8 * np.abs(ref).max())
    assert np.linalg.norm(lqr_gain(smooth, 100 * rho, qt)) < np.linalg.norm(K)   # more effort weight, less gain
    with pytest.raises(ValueError, match=r"lqr_gain.rho = -1.0 is outside the valid range \(0, inf\)"):
        lqr_gain(smooth, -1.0)


def _observe(ctl, steps: int) -> tuple[list, list]:
    """The controller observing its own linear model (the measured channels), from a state it does not know, the
    model driven by the controller's commands: the estimate's error relative to the state, and absolute, per step."""
    from agents.lqr import COLUMNS, MEASURED
    from tracked_env.observation import N_BASE_OBS
    A, B, C = ctl.model["A"], ctl.model["B"], ctl.model["C"]
    x = 0.05 * np.random.default_rng(2).standard_normal(A.shape[0])
    rel, absolute = [], []
    for k in range(steps):
        o = np.zeros(N_BASE_OBS)
        o[COLUMNS[MEASURED]] = ctl.model["y0"][MEASURED] + C[MEASURED] @ x
        ctl.predict(o.astype(np.float32), episode_start=np.array([k == 0]))
        absolute.append(np.linalg.norm(ctl.x[0, :A.shape[0]] - x))
        rel.append(absolute[-1] / max(np.linalg.norm(x), 1e-12))
        x = A @ x + B @ ctl.u[0]
    return rel, absolute


def test_the_filter_recovers_the_state_of_the_model_it_observes():
    """The tuned filter (w = 1e-4, v = 0.1) observing the linear model itself: its estimate converges to the
    model's state, relative to that state, with the loop open (rho = 1e9: |K| ~ 2e-9; the filter's gain does not
    depend on rho), over 1000 steps (20 s).  Why open and why 20 s, measured on sandy loam since issue 14's soil
    memory: the model's slowest mode, the hull's pitch (0.76 Hz, |lambda| = 0.9957 per step, 4.7 s), is observable
    (all 32 states; the observability Gramian of the measured channels has its smallest eigenvalue 0.18, larger
    than the 0.085 before issue 14) but weakly seen (|C_m v| = 0.09 of a unit eigenvector), and the filter's
    slowest error mode is 0.9902 per step (2 s): the relative error falls as (0.9902 / 0.9957)^k, 0.93 -> 0.17 in
    300 steps, 0.003 in 1000.  With the loop closed (rho = 0.3) the regulator drives the state down about as fast
    as the error (500- and 600-fold in 300 steps) and the relative error stays at 0.8: checked here in absolute terms.
    A filter forced faster than the loop (``tau``) passes the closed-loop relative check and rides worse on the
    held-out terrains (``agents/lqr.py``)."""
    from agents.lqr import MEASURED
    ctl = LQRController(rho=1e9, q_travel=0.0, w=1e-4, v=0.1)
    A, C = ctl.model["A"], ctl.model["C"]
    E = (np.eye(A.shape[0]) - ctl.L @ C[MEASURED]) @ A                   # the estimation error's dynamics
    assert np.max(np.abs(np.linalg.eigvals(E))) < np.max(np.abs(np.linalg.eigvals(A)))
    err, _ = _observe(ctl, 1000)
    assert err[-1] < 0.05 and err[-1] < 0.1 * err[0], (err[0], err[-1])
    closed = LQRController(rho=0.3, q_travel=1e4, w=1e-4, v=0.1)
    np.testing.assert_array_equal(closed.L, ctl.L)
    _, e_abs = _observe(closed, 300)
    assert e_abs[-1] < 0.01 * e_abs[0], (e_abs[0], e_abs[-1])


def test_the_filter_has_the_prescribed_degree_of_stability():
    """A known system with a slow mode the output barely sees: the plain Kalman filter (``tau=None``) leaves its
    error as slow as the mode; with ``tau`` every error mode decays at least as exp(-t / tau); a ``tau`` far beyond
    the system's time scales is the plain filter."""
    from agents.lqr import kalman_gain
    A = np.array([[0.998, 0.05, 0.0], [-0.05, 0.998, 0.0], [0.0, 0.0, 0.5]])
    B = np.array([[0.0], [0.1], [1.0]])
    C = np.array([[0.01, 0.0, 1.0], [0.0, 0.0, 1.0]])
    model = {"A": A, "B": B, "C": C, "dt": 0.02}

    def radius(L):
        return np.max(np.abs(np.linalg.eigvals((np.eye(3) - L @ C) @ A)))
    plain = kalman_gain(model, 1e-6, 1.0, measured=[0, 1], tau=None)
    assert radius(plain) > 0.99
    for tau in (0.5, 0.1):
        assert radius(kalman_gain(model, 1e-6, 1.0, measured=[0, 1], tau=tau)) <= np.exp(-0.02 / tau)
    np.testing.assert_allclose(kalman_gain(model, 1e-6, 1.0, measured=[0, 1], tau=1e9), plain, rtol=1e-6, atol=1e-12)
    with pytest.raises(ValueError, match=r"kalman_gain.tau = 0.0 is outside the valid range \(0, inf\)"):
        kalman_gain(model, 1e-6, 1.0, measured=[0, 1], tau=0.0)


def test_the_tuned_lqr_rides_a_training_draw_better_than_passive():
    """The whole loop (filter, gain, saturation) on the nonlinear simulator: lower a_v than passive on a training
    draw of sandy loam (the tuning's first draw)."""
    from agents.passive import PassiveController
    from agents.tune_classical import episodes
    lqr, passive = (episodes(c, ["sandy_loam"], 1, 10.0)[0] for c in (load_controller("lqr"), PassiveController()))
    assert lqr["a_v"] < passive["a_v"], (lqr["a_v"], passive["a_v"])
    assert 0 < lqr["actuator_power_w"] < 8 * 5000 * 1.0


def test_the_lqr_respects_the_force_limit_and_the_actuator_lag():
    ctl = LQRController(rho=1e-4, q_travel=0.0, w=1e-4, v=1e-2)          # far beyond the tuned gains
    env = gym.make("TrackedVehicle-v0", terrain="mixed_offroad", episode_seconds=1.0)
    obs, _ = env.reset(seed=3)
    vp = env.unwrapped.vehicle
    fmax, dt = vp.actuator_force_max, env.unwrapped.control_dt
    step_bound = 2 * fmax * (1 - np.exp(-dt * 2 * np.pi * vp.actuator_bandwidth))
    start, done, saturated = np.ones(1, bool), False, 0
    f_prev = obs[OBS["actuator_force"]] * fmax
    while not done:
        a, _ = ctl.predict(obs, episode_start=start)
        start = np.zeros(1, bool)
        assert a.shape == (8,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1.0) and np.all(np.isfinite(a))
        saturated += int(np.sum(np.abs(a) == 1.0))
        obs, r, term, trunc, _ = env.step(a)
        f = obs[OBS["actuator_force"]].astype(float) * fmax
        assert np.all(np.abs(f) <= fmax * (1 + 1e-6)) and np.all(np.abs(f - f_prev) <= step_bound * (1 + 1e-3) + 1.0)
        f_prev = f
        done = term or trunc
    assert saturated > 0


def test_the_controller_state_resets_per_episode_and_batches():
    ctl = LQRController(rho=0.3, q_travel=1e4, w=1e-2, v=1.0)
    env = gym.make("TrackedVehicle-v0", terrain="sandy_loam", episode_seconds=1.0)
    obs, _ = env.reset(seed=1)
    seq = []
    for _ in range(20):
        seq.append(obs)
        obs, *_ = env.step(np.zeros(8, np.float32))
    first = [ctl.predict(o, episode_start=np.array([k == 0]))[0] for k, o in enumerate(seq)]
    again = [ctl.predict(o, episode_start=np.array([k == 0]))[0] for k, o in enumerate(seq)]
    np.testing.assert_array_equal(first, again)                          # episode_start forgets the estimate
    assert np.ptp(np.array(first)) > 0
    b = LQRController(rho=0.3, q_travel=1e4, w=1e-2, v=1.0)
    both = [b.predict(np.stack([o, o]), episode_start=np.array([k == 0] * 2))[0] for k, o in enumerate(seq)]
    np.testing.assert_allclose(np.array(both)[:, 1], np.array(first), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("kw, what", [
    ({"rho": 0.0}, r"LQRController.rho = 0.0 is outside the valid range \(0, inf\)"),
    ({"q_travel": -1.0}, r"LQRController.q_travel = -1.0 is outside the valid range \[0, inf\)"),
    ({"v": float("nan")}, r"LQRController.v = nan is outside the valid range \(0, inf\)"),
    ({"soil": "moon"}, r"LQRController.soil = 'moon' is not a known soil"),
    ({"order": 1}, r"LQRController.order = 1 is outside the valid range \[2, 60\]"),
])
def test_bad_lqr_settings_are_value_errors(kw, what):
    args = dict(rho=1.0, q_travel=0.0, w=1e-4, v=1.0)
    args.update(kw)
    with pytest.raises(ValueError, match=what):
        LQRController(**args)


def test_the_tuned_lqr_is_in_the_committed_study():
    rec = json.loads(STUDY_FILE.read_text())
    ctl = load_controller("lqr")
    assert {k: getattr(ctl, k) for k in ("rho", "q_travel", "w", "v")} == rec["best"]["lqr"]
    assert [t for t in rec["trials"] if t["controller"] == "lqr"]


@pytest.mark.parametrize("change, what", [
    ({"schema_version": 0}, "schema_version = 0"),
    ({"vehicle_digest": "0123456789abcdef"}, "is another vehicle"),
    ("drop_lqr", "no tuned 'lqr'"),
    ("drop_v", "best['lqr']['v'] = None must be a number"),
])
def test_a_study_from_another_version_or_without_the_lqr_is_exit_2(tmp_path, change, what):
    rec = json.loads(STUDY_FILE.read_text())
    if change == "drop_lqr":
        rec["best"].pop("lqr", None)
    elif change == "drop_v":
        rec["best"]["lqr"].pop("v")
    else:
        rec.update(change)
    p = tmp_path / "study.json"
    p.write_text(json.dumps(rec))
    with pytest.raises(ValueError, match=what.replace("[", r"\[").replace("]", r"\]")):
        load_controller(f"lqr:{p}")
    r = subprocess.run([sys.executable, "train.py", "evaluate", "--controllers", f"lqr:{p}", "--episodes", "1"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and what in r.stderr and "Traceback" not in r.stderr
