"""Seat signal sanity on ISO 8608 class C pavement (passive, 5 m/s).

The issue: a passive run on class C pavement at 5 m/s must have no 50 Hz sample of seat a_z beyond a
physically argued bound, and the Welch PSD of the 1 kHz seat a_z must have no content above 50 Hz that
grows as dt shrinks.  Both fail on the one-iteration span solver (``n_newton=1``): its seat a_z carries
numerical high-frequency noise whose level rises as dt falls (see benchmarks/convergence.py).  The tests
drive the ``Simulator`` directly; the constructor is inspected so they run on the one-iteration solver
(``n_newton=1``, the env's default) and on the convergent one (``span_tol`` / ``span_iter``, its defaults).

The physical scale of the signal (the bound's argument).  ISO 8608 class C: G_d(n) = G_d(n0) (n / n0)^-2,
G_d(n0) = 256e-6 m^3, n0 = 0.1 cycles/m, generated for 0.011 <= n <= 2.83 cycles/m (terrains.roughness).
Driven at v = 5 m/s, the road's vertical acceleration has the one-sided PSD
S_a(f) = (2 pi)^4 G_d(n0) n0^2 v f^2 for f = v n in 0.055..14.2 Hz (4.3 m/s^2 r.m.s. at the road).  The
sprung mass sees it through the heave mode (~1.2 Hz: the torsion-bar rate's comment in params.py), a base
excited oscillator with |T|^2 = (1 + (2 zeta r)^2) / ((1 - r^2)^2 + (2 zeta r)^2), r = f / f_n.  For
f_n = 1..2 Hz and zeta = 0.2..0.5 that gives 0.36..1.16 m/s^2 r.m.s. (``physical_rms_estimate``), with no
credit for the track's geometric filtering (the 2.3 m contact bridges the short wavelengths), so an
overestimate; pitch adds at the seat (0.9 m ahead of the CG), at most doubling it.  The response of a linear
system to a Gaussian road is Gaussian: over 500 samples its peak is ~3.3 sigma, and 6 sigma (probability
~2e-9 per sample) does not happen.  Hence the two bounds of ``test_no_seat_spikes_on_class_c``:

- relative: max |a_z| over the 50 Hz samples <= 6 x the measured unweighted r.m.s. (crest factor 6: a
  spike is a sample no Gaussian response of that r.m.s. reaches);
- absolute: max |a_z| <= 2 g = 19.6 m/s^2.  Crest 6 x pitch doubling x heave r.m.s. gives a physical peak
  of 6 m/s^2 at the nominal f_n = 1.2 Hz, zeta = 0.3 (0.50 m/s^2 r.m.s.) and 14 m/s^2 at the worst corner
  (2 Hz, zeta 0.5: 1.16 m/s^2), all without the track's filtering; 2 g is above even that corner
  (``test_physical_estimate_is_below_the_absolute_bound``).  The relative bound alone would let a signal
  pass whose r.m.s. is itself inflated by noise; the absolute one does not depend on the measured r.m.s.
"""
import functools
import inspect
import math

import numpy as np
import pytest
from scipy.signal import welch

from terrains import iso8608, start_pose
from terrains.roughness import ISO8608_CLASSES, ISO_N_MAX, ISO_N_MIN, N0
from tracked_env.params import G, VehicleParams
from tracked_env.sim import layout as L
from tracked_env.sim.driver import PathFollower
from tracked_env.sim.simulator import Simulator

SPEED = 5.0                  # [m/s]
DISCARD_S = 2.0              # settle / transient after placing the vehicle rolling at SPEED
SECONDS = 10.0               # evaluated
TERRAIN_SEED = 2631
SAMPLE_50HZ = 0.02           # [s]
CREST_MAX = 6.0
ABS_MAX = 2.0 * G            # [m/s^2]
HF_LO, HF_HI = 50.0, 500.0   # [Hz]: the band above 50 Hz of the 1 kHz signal (its Nyquist)
HF_GROWTH_MAX = 1.1


def physical_rms_estimate(f_n: float, zeta: float, road_class: str = "C", v: float = SPEED) -> float:
    """r.m.s. seat (heave) acceleration [m/s^2] of a base-excited 1-DOF heave mode on an ISO 8608 road
    (module docstring); no geometric filtering by the track, so an overestimate."""
    f = np.linspace(ISO_N_MIN * v, ISO_N_MAX * v, 20001)
    s_a = (2 * math.pi) ** 4 * ISO8608_CLASSES[road_class] * N0 ** 2 * v * f ** 2
    r = f / f_n
    t2 = (1 + (2 * zeta * r) ** 2) / ((1 - r ** 2) ** 2 + (2 * zeta * r) ** 2)
    return float(math.sqrt(np.sum(t2 * s_a) * (f[1] - f[0])))


def _solver_kwargs() -> dict:
    args = inspect.signature(Simulator.__init__).parameters
    if "span_tol" in args:
        return {}                          # the convergent solver at its defaults
    return {"n_newton": 1} if "n_newton" in args else {}


@functools.lru_cache(maxsize=None)
def _terrain():
    return iso8608("C", SPEED * (DISCARD_S + SECONDS) + 25.0, 8.0, 0.05, np.random.default_rng(TERRAIN_SEED))


@functools.lru_cache(maxsize=None)
def seat_az(dt: float) -> np.ndarray:
    """Seat a_z [m/s^2] (hull frame, without gravity) at every substep after the discard: passive, speed
    driver at 5 m/s, pure pursuit on the strip's course every 20 ms (as the env)."""
    terrain = _terrain()
    sim = Simulator(terrain, VehicleParams(), dt=dt, **_solver_kwargs())
    sim.reset_state(0)
    x, y, yaw = start_pose(terrain)
    sim.place(0, x=x, y=y, yaw=yaw, speed=SPEED)
    follower = PathFollower(terrain.course, lookahead_m=max(3.0, SPEED), closed=False, max_yaw_rate=1.0)
    n = int(round((DISCARD_S + SECONDS) / dt))
    every = int(round(SAMPLE_50HZ / dt))
    az = np.empty(n)
    cmd = np.zeros((1, L.N_CMD))
    cmd[0, L.CM.speed] = SPEED
    for i in range(n):
        if i % every == 0:
            q = sim.state[0, L.ST.quat:L.ST.quat + 4]
            yw = math.atan2(2 * (q[1] * q[2] + q[0] * q[3]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
            cmd[0, L.CM.yaw_rate] = follower.yaw_rate(sim.state[0, L.ST.pos], sim.state[0, L.ST.pos + 1], yw,
                                                      sim.out[0, L.OT.forward_speed])
            sim.step(cmd, 1)
        else:
            sim.step(None, 1)
        az[i] = sim.out[0, L.OT.seat_acc + 2]
    st = sim.status()
    assert not st["diverged"] and not st["off_map"], st
    return az[int(round(DISCARD_S / dt)):]


def hf_rms_1khz(dt: float) -> float:
    """r.m.s. of seat a_z in 50..500 Hz from a Welch PSD (1 s Hann segments, averaged) of the seat a_z
    sampled at 1 kHz (the substep at each whole ms, as a 1 kHz logger sees the simulator: content above
    500 Hz folds into the band and counts)."""
    k = int(round(1e-3 / dt))
    assert abs(k * dt - 1e-3) < 1e-12, "dt must divide 1 ms"
    x = seat_az(dt)[k - 1::k]
    f, p = welch(x, fs=1000.0, window="hann", nperseg=1000)
    m = (f >= HF_LO) & (f <= HF_HI)
    return float(math.sqrt(np.sum(p[m]) * (f[1] - f[0])))


def test_physical_estimate_is_below_the_absolute_bound():
    """The estimate behind ABS_MAX (module docstring): peak = crest 6 x pitch doubling x heave r.m.s."""
    worst = max(physical_rms_estimate(fn, z) for fn in (1.0, 1.5, 2.0) for z in (0.2, 0.3, 0.5))
    assert 0.3 < worst < 1.5
    assert CREST_MAX * 2.0 * worst < ABS_MAX


def test_no_seat_spikes_on_class_c():
    dt = 1e-3
    az = seat_az(dt)
    k = int(round(SAMPLE_50HZ / dt))
    s50 = az[k - 1::k]
    peak = float(np.max(np.abs(s50)))
    rms = float(np.sqrt(np.mean(az * az)))
    est = physical_rms_estimate(1.2, 0.3)
    msg = (f"seat a_z at dt = 1 ms, {SECONDS:g} s on class C at {SPEED:g} m/s: max |a_z| over {s50.size} 50 Hz "
           f"samples {peak:.2f} m/s^2, r.m.s. {rms:.3f} m/s^2 (crest {peak / rms:.1f}); physical heave r.m.s. "
           f"estimate {est:.2f} m/s^2")
    print(msg)
    broken = []
    if peak > CREST_MAX * rms:
        broken.append(f"crest bound {CREST_MAX:g} x r.m.s. = {CREST_MAX * rms:.2f} m/s^2")
    if peak > ABS_MAX:
        broken.append(f"absolute bound 2 g = {ABS_MAX:.2f} m/s^2")
    assert not broken, msg + "; exceeds the " + " and the ".join(broken)


@pytest.mark.parametrize("dt_large, dt_small", [
    (1e-3, 5e-4),
    pytest.param(5e-4, 2.5e-4, marks=pytest.mark.slow),
])
def test_high_frequency_content_does_not_grow_with_smaller_dt(dt_large, dt_small):
    """Same terrain draw, same driver: the 50..500 Hz content of the 1 kHz seat a_z at the smaller dt may
    exceed that at the larger dt by at most 10 %.  A converged integration has no physical content there
    that depends on dt (the road's excitation ends at 14 Hz at 5 m/s; wheel, track and pad modes are
    resolved at both steps), and semi-implicit Euler's error shrinks with dt, so the level should stay or
    fall; the 10 % covers the scatter of a band estimate over two slightly different trajectories (~20
    averaged 1 s segments) and the O(dt) change of the resolved response near 50 Hz, not a growth."""
    a, b = hf_rms_1khz(dt_large), hf_rms_1khz(dt_small)
    msg = (f"seat a_z 50..500 Hz r.m.s. (1 kHz samples): {a:.3f} m/s^2 at dt = {1e3 * dt_large:g} ms, "
           f"{b:.3f} m/s^2 at {1e3 * dt_small:g} ms (ratio {b / a:.2f}, allowed {HF_GROWTH_MAX})")
    print(msg)
    assert b <= HF_GROWTH_MAX * a, msg
