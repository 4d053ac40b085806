"""LQR on a linearisation of the simulator itself, with a steady-state Kalman filter on the observation.

Linearisation (``linearise``): the env on a flat terrain of one soil (``soil``: the preset's, default sandy
loam, the soil all three comparison presets share), driving straight at 5 m/s, runs ``SETTLE_S`` s to steady
running and is copied (the whole env: hull, wheels, track, soil memory).  From that copy, per actuator j, a run
with a command pulse ``+delta`` and one with ``-delta`` on j for the first control step give the central
finite-difference pulse response of the observation,
``h_k[:, j] = (y_k(+delta e_j) - y_k(-delta e_j)) / (2 delta)`` (k = 1..``HORIZON`` control steps; y the scaled
observation channels ``CHANNELS``): the Markov parameters ``C A^(k-1) B`` of the simulator linearised about
straight running, actuator lag, track and soil included.  The eigensystem realisation algorithm (Juang & Pappa
1985: SVD of their block Hankel matrix, truncated to ``order`` states) gives a minimal, hence observable and
controllable, discrete model ``x+ = A x + B u``, ``y = C x`` at the control step.  (The kernel's own state, ~250
integrated values plus the soil memory, is not perturbed directly: a step of the hull height alone is
inconsistent with the stored contact pressures the soil damping differentiates.)

On rigid ground the contact is a smooth spring and the model is linear for small inputs.  On plastic soil the
contact loads on the virgin curve and unloads on a stiff reload line (not differentiable at the trim): the
central difference is the average of the two branches, a describing-function-like slope, and the response per
unit input changes with the amplitude (``tests/agents/test_lqr.py`` measures both).

Control (``LQRController``): ``u = -K X_hat`` with K from the discrete Riccati equation
(``scipy.linalg.solve_discrete_are``, cross term included) for the cost ``sum |z|^2 + rho |u|^2`` on the model with
the ISO 2631-1 frequency weightings appended to its state (``weighted_model``): z = (Wk-weighted seat vertical
acceleration [m/s^2], We-weighted pitch and roll accelerations [rad/s^2] (the rates' change over a step) times
their comfort factors 0.40 and 0.63: the three largest terms of a_v) and, with ``q_travel`` > 0, the station
strokes [m] times sqrt(q_travel) (a cost of accelerations alone lets the travel run to the stops).  The plant part
of ``X_hat`` comes from a steady-state Kalman filter on the channels that are zero on average on any terrain
(rates, seat acceleration, stroke rates, actuator forces: ``MEASURED``; pitch, roll and strokes carry the
terrain's grade and the load), process noise ``B B' + w I``, measurement noise ``v I`` (in the observation's
scaled units).  Its slowest error mode on sandy loam is slow: the model's slowest mode, the hull's pitch at
0.76 Hz decaying in 4.7 s (|lambda| = 0.9957 per step; the simulator's own pulse response decays in ~3 s since
issue 14's soil memory), is observable but weakly seen by these channels, and the filter converges on it at 0.990
per step (2 s), slower than the loop drives the state itself.  A filter forced faster (``kalman_gain``'s ``tau``,
a prescribed degree of stability) rides worse on the held-out terrains (``tau`` = 1 s: a_v +0.4 % over passive
against +4.1 %; 0.5 s: -315 %, the roll unstable): the plain filter is the controller's (``tests/agents/test_lqr.py``).
The weighting filters run on the estimate.
The command is saturated at the force limit (the env's 10 Hz actuator lag, part of the identified model, then
acts on it) and the saturated command is what the filter predicts with.  The controller has state (X_hat),
reset where ``episode_start`` is true.  ``rho``, ``q_travel``, ``w`` and ``v`` from the tuning study
(``agents.study``, tuned on the training stream by ``python -m agents.tune_classical``).  The linearisation takes
~5 s (with the kernel compiled) and is cached per process (``linearise``).
"""
from __future__ import annotations

import copy
import functools

import numpy as np

from agents.base import as_batch
from tracked_env.observation import OBS, OBS_SCALE

SETTLE_S = 3.0
HORIZON = 150             # control steps of pulse response (3 s)
DELTA = 0.05              # pulse command (fraction of the force limit: 250 N for one 20 ms step)
ORDER = 32                # states of the realisation (24 misses the pitch on pavement: 5 % vs 2.4 %)
SPEED = 5.0               # m/s, the comparison's speed
SPAN_TOL = 1e-6           # N: the span equilibrium's tolerance while linearising (the env's 1 N is a dead band
SPAN_ITER = 60            # that hides a response of a few newtons; iteration cap to match)
STATIONS = [0, 1, 2, 3, 5, 6, 7, 8]          # stroke columns of the station wheels (wheel 4 per side: none)
ISO_FACTORS = {"seat_acc_z": 1.0, "pitch": 0.40, "roll": 0.63}   # ISO 2631-1 comfort factors k (a_v)


def _channels() -> tuple[list[str], np.ndarray]:
    names, cols = [], []
    for f in ("hull_vz", "roll", "pitch", "roll_rate", "pitch_rate"):
        names.append(f)
        cols.append(OBS[f].start)
    names.append("seat_acc_z")
    cols.append(OBS["seat_acc"].start + 2)
    for f in ("stroke", "stroke_rate"):
        for k in STATIONS:
            names.append(f"{f}_{k}")
            cols.append(OBS[f].start + k)
    for k in range(8):
        names.append(f"actuator_force_{k}")
        cols.append(OBS["actuator_force"].start + k)
    return names, np.array(cols)


CHANNELS, COLUMNS = _channels()
MEASURED = [i for i, n in enumerate(CHANNELS)
            if n not in ("roll", "pitch") and not (n.startswith("stroke_") and not n.startswith("stroke_rate"))]


def flat_terrain(soil: str):
    """A flat, uniform terrain of ``soil`` (no roughness, no scatter of the moduli)."""
    from terrains import TerrainConfig, get_soil
    get_soil(soil)                      # ValueError for an unknown soil
    return TerrainConfig(length_m=120.0, width_m=12.0, road_classes=(None,), soils=(soil,), soil_cov=0.0)


def settled_env(soil: str = "sandy_loam", seed: int = 0, vehicle=None):
    """The env (unwrapped) of ``vehicle`` (default ``VehicleParams()``) on flat ``soil`` after ``SETTLE_S`` s of
    straight running at ``SPEED``."""
    import gymnasium as gym
    import tracked_env  # noqa: F401
    env = gym.make("TrackedVehicle-v0", terrain=flat_terrain(soil), target_speed=SPEED,
                   episode_seconds=60.0, vehicle=vehicle).unwrapped
    env.reset(seed=seed)
    env.sim.span_tol, env.sim.span_iter = SPAN_TOL, SPAN_ITER
    for _ in range(int(round(SETTLE_S / env.control_dt))):
        env.step(np.zeros(8, np.float32))
    return env


def response(env, u: np.ndarray) -> np.ndarray:
    """(len(u), n_channels) scaled observation channels of a copy of ``env`` driven by commands u (steps, 8);
    row k after step k."""
    e = copy.deepcopy(env)
    out = np.empty((len(u), len(COLUMNS)))
    for k in range(len(u)):
        obs, *_ = e.step(u[k].astype(np.float32))
        out[k] = obs[COLUMNS]
    return out


def pulse_responses(env, delta: float = DELTA, horizon: int = HORIZON) -> np.ndarray:
    """(horizon, n_channels, 8) central finite-difference pulse responses of the copies of ``env``."""
    h = np.empty((horizon, len(COLUMNS), 8))
    for j in range(8):
        u = np.zeros((horizon, 8))
        u[0, j] = delta
        up = response(env, u)
        u[0, j] = -delta
        h[:, :, j] = (up - response(env, u)) / (2.0 * delta)
    return h


def era(h: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, singular values) of the eigensystem realisation of Markov parameters h (N, p, m), h[k] =
    C A^k B."""
    n_blk = (len(h) - 1) // 2
    if not 1 <= order <= n_blk * min(h.shape[1:]):
        raise ValueError(f"era: order = {order!r} is outside the valid range [1, {n_blk * min(h.shape[1:])}]")
    H0 = np.block([[h[i + j] for j in range(n_blk)] for i in range(n_blk)])
    H1 = np.block([[h[i + j + 1] for j in range(n_blk)] for i in range(n_blk)])
    U, s, Vt = np.linalg.svd(H0, full_matrices=False)
    U, s, Vt = U[:, :order], s[:order], Vt[:order]
    si = 1.0 / np.sqrt(s)
    A = si[:, None] * (U.T @ H1 @ Vt.T) * si[None, :]
    m, p = h.shape[2], h.shape[1]
    B = (np.sqrt(s)[:, None] * Vt)[:, :m]
    C = (U * np.sqrt(s)[None, :])[:p, :]
    return A, B, C, s


def _check(owner: str, name: str, v, low: float, high: float = np.inf, open_low: bool = True) -> float:
    v = float(v)
    ok = np.isfinite(v) and (v > low if open_low else v >= low) and v <= high
    if not ok:
        lo = "(" if open_low else "["
        raise ValueError(f"{owner}.{name} = {v!r} is outside the valid range {lo}{low:g}, {high:g}]"
                         .replace("inf]", "inf)"))
    return v


@functools.lru_cache(maxsize=8)
def linearise(soil: str = "sandy_loam", order: int = ORDER, delta: float = DELTA, seed: int = 0,
              vehicle=None) -> dict:
    """The simulator's linear model about straight running on flat ``soil``: A, B, C, the Markov parameters,
    the trim observation y0, the singular values, dt and the settled env (see the module docstring)."""
    _check("linearise", "delta", delta, 0.0, 1.0)
    env = settled_env(soil, seed, vehicle)
    y0 = env._observation()[COLUMNS].astype(float)
    h = pulse_responses(env, delta)
    A, B, C, s = era(h, int(order))
    return {"A": A, "B": B, "C": C, "markov": h, "y0": y0, "singular_values": s, "dt": env.control_dt,
            "env": env, "soil": soil}


def simulate(model: dict, u: np.ndarray) -> np.ndarray:
    """(steps, n_channels) output of the linear model from rest for commands u (steps, 8); row k after step k."""
    A, B, C = model["A"], model["B"], model["C"]
    x = np.zeros(A.shape[0])
    out = np.empty((len(u), C.shape[0]))
    for k in range(len(u)):
        x = A @ x + B @ u[k]
        out[k] = C @ x
    return out


def comfort_output(model: dict, q_travel: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(Cz, Dz): z = Cz x + Dz u, the weighted outputs of a step from state x with command u: seat a_z [m/s^2]
    after the step, pitch and roll accelerations [rad/s^2] (the rates' change over the step / dt), each times its
    ISO 2631-1 factor; then, with ``q_travel`` > 0 [1/s^4], the eight station strokes [m] after the step times
    sqrt(q_travel) (the suspension's travel, which a cost of accelerations alone lets run to the stops)."""
    A, B, C, dt = model["A"], model["B"], model["C"], model["dt"]
    az, q, p = CHANNELS.index("seat_acc_z"), CHANNELS.index("pitch_rate"), CHANNELS.index("roll_rate")
    n = A.shape[0]
    s_az = OBS_SCALE["seat_acc"] * ISO_FACTORS["seat_acc_z"]
    s_q = OBS_SCALE["pitch_rate"] * ISO_FACTORS["pitch"] / dt
    s_p = OBS_SCALE["roll_rate"] * ISO_FACTORS["roll"] / dt
    Cz = [s_az * C[az] @ A, s_q * C[q] @ (A - np.eye(n)), s_p * C[p] @ (A - np.eye(n))]
    Dz = [s_az * C[az] @ B, s_q * C[q] @ B, s_p * C[p] @ B]
    if q_travel > 0:
        s_t = OBS_SCALE["stroke"] * np.sqrt(q_travel)
        for k in STATIONS:
            c = CHANNELS.index(f"stroke_{k}")
            Cz.append(s_t * C[c] @ A)
            Dz.append(s_t * C[c] @ B)
    return np.stack(Cz), np.stack(Dz)


def iso_filters(dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(Af, Bf, Cf, Df): the ISO 2631-1 frequency weightings of the three comfort outputs (Wk on the seat a_z,
    We on the pitch and the roll acceleration; ``tracked_env.comfort.sos`` at the control rate) as one
    block-diagonal discrete state-space filter, z_w = filter(z)."""
    from scipy.linalg import block_diag
    from scipy.signal import sos2tf, tf2ss
    from tracked_env.comfort import sos
    blocks = [tf2ss(*sos2tf(sos(w, 1.0 / dt))) for w in ("Wk", "We", "We")]
    Af = block_diag(*[b[0] for b in blocks])
    Bf = block_diag(*[b[1] for b in blocks])
    Cf = block_diag(*[b[2] for b in blocks])
    Df = block_diag(*[b[3] for b in blocks])
    return Af, Bf, Cf, Df


def weighted_model(model: dict, q_travel: float = 0.0):
    """(Aa, Ba, Za, Wa): the model with the ISO weighting filters appended to its state, X = (x, x_f),
    ``X+ = Aa X + Ba u``, and the cost output ``z = Za X + Wa u``: the frequency-weighted comfort outputs
    (``comfort_output``'s first three through ``iso_filters``), then the travel rows."""
    A, B = model["A"], model["B"]
    Cz, Dz = comfort_output(model, q_travel)
    Af, Bf, Cf, Df = iso_filters(model["dt"])
    n, nf = A.shape[0], Af.shape[0]
    Aa = np.block([[A, np.zeros((n, nf))], [Bf @ Cz[:3], Af]])
    Ba = np.vstack([B, Bf @ Dz[:3]])
    Za = np.vstack([np.hstack([Df @ Cz[:3], Cf]), np.hstack([Cz[3:], np.zeros((len(Cz) - 3, nf))])])
    Wa = np.vstack([Df @ Dz[:3], Dz[3:]])
    return Aa, Ba, Za, Wa


def lqr_gain(model: dict, rho: float, q_travel: float = 0.0) -> np.ndarray:
    """(8, n + n_f) LQR gain on the state of ``weighted_model`` for the cost sum |z|^2 + rho |u|^2."""
    from scipy.linalg import solve_discrete_are
    rho = _check("lqr_gain", "rho", rho, 0.0)
    q_travel = _check("lqr_gain", "q_travel", q_travel, 0.0, open_low=False)
    A, B, Z, W = weighted_model(model, q_travel)
    Q, R, S = Z.T @ Z, rho * np.eye(B.shape[1]) + W.T @ W, Z.T @ W
    P = solve_discrete_are(A, B, Q, R, s=S)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + S.T)


def kalman_gain(model: dict, w: float, v: float, measured=MEASURED, tau: float | None = None) -> np.ndarray:
    """(n, n_measured) steady-state Kalman filter gain (update form) on the ``measured`` channels, with the
    prescribed degree of stability ``alpha = exp(-dt / tau)`` (``tau`` [s]; None: the plain Kalman filter): the
    Riccati equation of the model with A / alpha (exponential data weighting, a fading-memory filter: Anderson &
    Moore, Optimal Filtering, 1979, sec. 6.2), so the estimation error ``e+ = (I - L C) A e`` decays at least as
    fast as ``alpha^k`` whatever the noise levels.  The controller's is the plain filter (a faster one rides worse:
    the module docstring)."""
    from scipy.linalg import solve_discrete_are
    A, B = model["A"], model["B"]
    alpha = 1.0 if tau is None else float(np.exp(-model["dt"] / _check("kalman_gain", "tau", tau, 0.0)))
    Cm = model["C"][measured]
    W = B @ B.T + w * np.eye(A.shape[0])
    V = v * np.eye(len(measured))
    P = solve_discrete_are(A.T / alpha, Cm.T, W, V)
    return P @ Cm.T @ np.linalg.inv(Cm @ P @ Cm.T + V)


class LQRController:
    """LQR with a Kalman filter on the simulator's linearisation on ``soil``: ``rho`` the effort weight
    [(m/s^2)^2 per unit command^2], ``q_travel`` the weight of the strokes [1/s^4], ``w`` / ``v`` process /
    measurement noise of the filter (scaled units),
    ``order`` the realisation's states, ``delta`` the pulse of the finite differences (fraction of the force
    limit).  ``rho``, ``q_travel``, ``w`` and ``v`` default to the tuning study's."""
    name = "lqr"

    def __init__(self, rho: float | None = None, q_travel: float | None = None, w: float | None = None,
                 v: float | None = None, soil: str = "sandy_loam", order: int = ORDER, delta: float = DELTA,
                 study=None):
        given = {"rho": rho, "q_travel": q_travel, "w": w, "v": v}
        if any(val is None for val in given.values()):
            from agents.study import tuned
            g = tuned("lqr", study)
            given = {k: g[k] if val is None else val for k, val in given.items()}
        self.rho, self.q_travel, self.w, self.v = (_check("LQRController", k, val, 0.0, open_low=k != "q_travel")
                                                   for k, val in given.items())
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 2 <= order <= 60:
            raise ValueError(f"LQRController.order = {order!r} is outside the valid range [2, 60] (an integer)")
        from terrains import SOILS
        if soil not in SOILS:
            raise ValueError(f"LQRController.soil = {soil!r} is not a known soil; valid: {sorted(SOILS)}")
        m = linearise(soil, int(order), _check("LQRController", "delta", delta, 0.0, 1.0))
        self.model = {k: m[k] for k in ("A", "B", "C", "y0", "dt", "soil")}     # not the env: a small pickle
        self.K = lqr_gain(self.model, self.rho, self.q_travel)
        self.L = kalman_gain(self.model, self.w, self.v)
        self.Aa, self.Ba, _, _ = weighted_model(self.model, self.q_travel)
        self.n = self.model["A"].shape[0]
        self.y0m = self.model["y0"][MEASURED]
        self.x = None

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o, single = as_batch(obs)
        Cm = self.model["C"][MEASURED]
        n = self.n
        if self.x is None or self.x.shape[0] != o.shape[0]:
            self.x = np.zeros((o.shape[0], self.Aa.shape[0]))       # (plant estimate, weighting filters)
            self.u = np.zeros((o.shape[0], 8))
        if episode_start is not None:
            rows = np.asarray(episode_start, bool)
            self.x[rows] = 0.0
            self.u[rows] = 0.0
        ym = o[:, COLUMNS[MEASURED]] - self.y0m[None, :]
        xp = self.x @ self.Aa.T + self.u @ self.Ba.T                  # the filters run on the estimate
        xp[:, :n] += (ym - xp[:, :n] @ Cm.T) @ self.L.T
        self.x = xp
        self.u = np.clip(-self.x @ self.K.T, -1.0, 1.0)
        a = self.u.astype(np.float32)
        return (a[0] if single else a), state
