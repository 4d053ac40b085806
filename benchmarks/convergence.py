"""Step-size convergence of the comfort and soil metrics: how they move with the simulator step dt.

    cd /tmp && PYTHONPATH=/path/to/repo python /path/to/repo/benchmarks/convergence.py \
        [--cases rigid_c sandy_loam_c driving_area] [--seeds 3] [--seconds 20] \
        [--dts 3e-3 2e-3 1e-3 5e-4 2.5e-4] [--json FILE] [--quick]

(the repository root is also put first on ``sys.path``, so the script always measures the tree it lives in;
``--quick``: one seed, 6 s, for a ~1-minute check).  Prints Markdown: per case a table of the metrics per dt
(mean over the seeds and the min..max spread), the same table as the deviation in % from the smallest dt
(0.25 ms by default), and a table of the Welch PSD band r.m.s. of seat a_z per dt; then the run time.

What is run.  The ``Simulator`` directly (not the env, so dt is exactly the one given): one vehicle
(``VehicleParams()``), passive suspension (zero actuator commands), speed driver (mode 0) at the target
speed, steered by the env's pure pursuit on the terrain's course (yaw-rate command every 20 ms, look-ahead
max(3 m, 1 s x speed), as ``tracked_env.batch``), placed at the preset's start pose rolling at the target
speed, stepped one substep per call so that every substep's seat signal is logged.  The first ``--discard``
seconds (3 s) are the settle / transient and are not evaluated; then ``--seconds`` of driving are.
Cases, each with ``--seeds`` terrain draws (the same draw for every dt):

- ``rigid_c``: ``terrains.iso8608`` strip, ISO 8608 class C on rigid ground, 5 m/s;
- ``sandy_loam_c``: the same strip generator with homogeneous ``sandy_loam`` (deformable, multi-pass: the
  rear wheels run in the ruts of the front ones), class C, 5 m/s;
- ``driving_area``: the ``driving_area`` preset (sandy loam and LETE sand patches, hills, a figure-of-eight
  course that crosses itself), at 5 m/s (the env's default target speed, which train.py uses).

Metrics (all after the discard):

- ``a_wz kernel`` / ``a_v kernel``: from the kernel's own in-loop ISO 2631-1 filters (``OUT.iso_ms``), which
  are bilinear biquads discretised at dt (``tracked_env.comfort.sos``), so part of their dt dependence is
  the filter's own;
- ``a_wz offline`` / ``a_v offline``: the logged raw seat signals weighted offline with one fixed method for
  every dt: the analog weighting's exact frequency response (``comfort.response``) applied by FFT (zero
  padded to twice the record, i.e. a linear, causal convolution), over the whole record from t = 0, then
  the discard dropped.  Use these to compare across dt;
- a_v is the env's definition (``comfort.EpisodeAccumulator.metrics``): sqrt(sum k^2 a_w^2) over seat x, y
  (Wd), z (Wk) with the ISO 2631-1 Sec. 8.2.3 *comfort* factors k = 1, 1, 1, and roll, pitch (We) with
  k = 0.63, 0.40 m/rad; yaw is not in the env's a_v (the 1.4 factors on x, y are the health factors of
  Sec. 7.2.3, not used by the env);
- ``a_z rms``: unweighted r.m.s. of the seat's vertical acceleration (hull frame, without gravity);
- ``max|a_z| 50Hz``: largest |seat a_z| over the 50 Hz samples (the substep nearest each multiple of
  20 ms: every 20th sample at 1 ms);
- ``a_z >50Hz``: r.m.s. of the seat a_z content from 50 Hz to Nyquist, from a Welch PSD
  (``scipy.signal.welch``, Hann segments of 1 s, 50 % overlap, averaged);
- ``static sink``: mean sinkage at rest on flat homogeneous soil (the case's soil; ``driving_area``: its
  main soil, sandy loam) after the quasi-static settle of ``scenarios.settle_quasi_static`` and 2 s at rest,
  averaged over the last 0.5 s, at
  the same dt and solver settings (not per seed: one flat run per soil and dt); ``static F_z/W``: the mean
  vertical ground force over the weight in that window (1.000 if the vehicle is at rest); rigid: n/a;
- ``rut``: mean plastic sinkage left in the two track centre lines along the driven path (the multi-pass
  state ``Simulator.state_of(0)`` read with ``Terrain.rut_at``, less the terrain's own base ruts), at the
  hull's positions from the discard to 1 s before the end, 0.25 m apart; rigid: n/a;
- ``iters/substep`` and ``unconv %``: with the convergent span solver (``"span_iters" in OUT``), the mean
  Newton iterations per substep summed over the 8 spans (2 sides x 4), and the share of span solves (8 per
  substep) that did not converge, plus the largest span residual; on the one-iteration solver: n/a (it
  runs ``n_newton=1``, the env's default).

Solver settings: the ``Simulator`` constructor is inspected: with ``span_tol`` / ``span_iter`` it gets
``--span-tol`` / ``--span-iter`` if given (else its defaults); with ``n_newton`` it gets ``n_newton=1``.
A diverged run (or one that left the map) is reported and left out of the means.
"""
from __future__ import annotations

import argparse
import inspect
import json
import math
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402
from scipy.fft import next_fast_len  # noqa: E402
from scipy.signal import welch  # noqa: E402

import tracked_env  # noqa: E402
from terrains import Terrain, iso8608, make, start_pose  # noqa: E402
from terrains.terrain import MEMORY_REFINE  # noqa: E402
from tracked_env import comfort  # noqa: E402
from tracked_env.params import G, VehicleParams  # noqa: E402
from tracked_env.sim import layout as L  # noqa: E402
from tracked_env.sim.driver import PathFollower  # noqa: E402
from tracked_env.sim.layout import OUT  # noqa: E402
from tracked_env.sim.simulator import Simulator  # noqa: E402

HAS_SPAN = "span_iters" in OUT
_SIM_ARGS = inspect.signature(Simulator.__init__).parameters
NEW_CTOR = "span_tol" in _SIM_ARGS
N_SPAN_SOLVES = L.N_SIDES * L.N_SPANS          # span solves per substep
CONTROL_DT = 0.02                              # steering update and the 50 Hz sample grid [s]
AV_AXES = comfort.AXES[:5]                     # the env's a_v: x, y, z, roll, pitch (EpisodeAccumulator)
BANDS = ((0.0, 10.0), (10.0, 50.0), (50.0, 200.0), (200.0, math.inf))
DTS_DEFAULT = (3e-3, 2e-3, 1e-3, 5e-4, 2.5e-4)

CASES = {
    "rigid_c": dict(title="rigid ISO 8608 class C pavement, 5 m/s", kind="strip", soil="rigid", speed=5.0),
    "sandy_loam_c": dict(title="sandy loam, ISO 8608 class C, multi-pass, 5 m/s", kind="strip",
                         soil="sandy_loam", speed=5.0),
    "driving_area": dict(title="driving_area preset (sandy loam / LETE sand, hills, loop course), 5 m/s",
                         kind="preset", soil="sandy_loam", speed=5.0),
}
CASE_ID = {name: k for k, name in enumerate(CASES)}

# the logged columns of OUT per substep
_COLS = ([L.OT.seat_acc + k for k in range(3)] + [L.OT.alpha + k for k in range(3)]
         + [L.OT.iso_ms + k for k in range(L.N_AXES)])
if HAS_SPAN:
    _COLS += [OUT.at.span_iters, OUT.at.span_unconverged, OUT.at.span_residual]
_COLS = np.array(_COLS, dtype=np.int64)
C_ACC, C_MS, C_SPAN = 0, 6, 12


# ---- simulator construction ----------------------------------------------------------------------------
def solver_kwargs(span_tol: float | None = None, span_iter: int | None = None) -> dict:
    """Constructor arguments for the solver of the code in hand (see the module docstring)."""
    if NEW_CTOR:
        kw = {}
        if span_tol is not None:
            kw["span_tol"] = span_tol
        if span_iter is not None and "span_iter" in _SIM_ARGS:
            kw["span_iter"] = span_iter
        return kw
    if "n_newton" in _SIM_ARGS:
        return {"n_newton": 1}
    return {}


def solver_label(kw: dict) -> str:
    if NEW_CTOR:
        d = {k: (kw[k] if k in kw else _SIM_ARGS[k].default) for k in ("span_tol", "span_iter") if k in _SIM_ARGS}
        return "convergent span solver (" + ", ".join(f"{k}={v}" for k, v in d.items()) + ")"
    return "one-iteration span solver (n_newton=1)" if "n_newton" in kw else "unknown solver"


def with_memory(t: Terrain, k: int | None) -> Terrain:
    """The same ground with its soil memory on a grid of ``k`` nodes per elevation cell (None: as built)."""
    if k is None or k == t.memory_refine:
        return t
    return Terrain(t.elevation, t.cell_m, t.soils, soil_index=t.soil_index, origin=t.origin,
                   soil_scale=t.soil_scale, base_rut=t.base_rut, course=t.course, course_closed=t.course_closed,
                   name=t.name, memory_refine=k)


def case_terrain(case: str, seed: int, seconds_total: float, memory_refine: int | None = None) -> Terrain:
    c = CASES[case]
    rng = np.random.default_rng([CASE_ID[case], int(seed)])
    if c["kind"] == "strip":
        length = c["speed"] * seconds_total + 30.0
        return with_memory(iso8608("C", length, 8.0, 0.05, rng, soil=c["soil"]), memory_refine)
    return with_memory(make(case, rng), memory_refine)


# ---- one run ---------------------------------------------------------------------------------------------
def drive(terrain: Terrain, dt: float, speed: float, seconds_total: float, kw: dict):
    """Passive run: the logged per-substep columns ``_COLS`` (n, k), the hull pose at the control steps
    (m, 4: t, x, y, yaw), the simulator, and the status."""
    sim = Simulator(terrain, VehicleParams(), dt=dt, **kw)
    sim.reset_state(0)                      # virgin soil (the terrain's base state), whatever ran before
    x, y, yaw = start_pose(terrain)
    sim.place(0, x=x, y=y, yaw=yaw, speed=speed)
    follower = PathFollower(terrain.course, lookahead_m=max(3.0, speed), closed=terrain.course_closed,
                            max_yaw_rate=1.0)
    cmd = np.zeros((1, L.N_CMD))
    cmd[0, L.CM.speed] = speed
    cmd[0, L.CM.mode] = L.MODE_SPEED_PI
    n = int(round(seconds_total / dt))
    every = max(1, int(round(CONTROL_DT / dt)))
    rec = np.full((n, _COLS.size), np.nan)
    pose = []
    st, out = sim.state, sim.out
    status = 0
    for i in range(n):
        if i % every == 0:
            q = st[0, L.ST.quat:L.ST.quat + 4]
            yaw_i = math.atan2(2.0 * (q[1] * q[2] + q[0] * q[3]), 1.0 - 2.0 * (q[2] ** 2 + q[3] ** 2))
            px, py = float(st[0, L.ST.pos]), float(st[0, L.ST.pos + 1])
            pose.append((i * dt, px, py, yaw_i))
            cmd[0, L.CM.yaw_rate] = follower.yaw_rate(px, py, yaw_i, float(out[0, L.OT.forward_speed]))
            sim.step(cmd, 1)
        else:
            sim.step(None, 1)
        rec[i] = out[0, _COLS]
        status = int(out[0, L.OT.status])
        if status & (L.STATUS_DIVERGED | L.STATUS_OFF_MAP):
            break
    return rec, np.array(pose), sim, status


def weight_fft(x: np.ndarray, fs: float, weighting: str) -> np.ndarray:
    """``x`` through the analog ISO 2631-1 weighting's exact response (FFT, zero padded: linear convolution)."""
    n = x.size
    nfft = next_fast_len(2 * n)
    f = np.fft.rfftfreq(nfft, 1.0 / fs)
    return np.fft.irfft(np.fft.rfft(x, nfft) * comfort.response(weighting, f), nfft)[:n]


def band_rms(f: np.ndarray, p: np.ndarray, lo: float, hi: float) -> float:
    """r.m.s. of the one-sided PSD ``p`` over [lo, hi) (hi = inf: to Nyquist inclusive); nan if empty."""
    if lo >= f[-1]:
        return math.nan
    m = (f >= lo) & (f < hi) if math.isfinite(hi) else (f >= lo)
    df = f[1] - f[0]
    return float(math.sqrt(np.sum(p[m]) * df))


def seat_psd(az: np.ndarray, dt: float):
    fs = 1.0 / dt
    return welch(az, fs=fs, window="hann", nperseg=int(round(1.0 / dt)), detrend="constant")


def rut_depth(terrain: Terrain, sim: Simulator, pose: np.ndarray, t0: float, t1: float) -> float:
    """Mean rut (this run's plastic sinkage) in the two track centre lines along the driven path [m]."""
    m = (pose[:, 0] >= t0) & (pose[:, 0] <= t1)
    p = pose[m]
    if len(p) < 2:
        return math.nan
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(p[:, 1]), np.diff(p[:, 2])))])
    pick = np.searchsorted(s, np.arange(0.0, s[-1], 0.25))
    h = 0.5 * sim.vehicles[0].track_gauge
    state, base = sim.state_of(0), terrain.base_state
    vals = []
    for t, x, y, yaw in p[pick]:
        for side in (1.0, -1.0):
            xs, ys = x - side * h * math.sin(yaw), y + side * h * math.cos(yaw)
            if terrain.contains(xs, ys):
                vals.append(terrain.rut_at(xs, ys, state) - terrain.rut_at(xs, ys, base))
    return float(np.mean(vals)) if vals else math.nan


_STATIC_CACHE: dict = {}
STATIC_REST_S, STATIC_AVG_S = 2.0, 0.5


def static_sinkage(soil: str, dt: float, kw: dict) -> tuple[float, float]:
    """Mean sinkage [m] at rest on flat ``soil`` and the mean vertical ground force over the weight: the
    quasi-static settle of ``tracked_env.scenarios.settle_quasi_static``, then 2 s at rest
    (brakes: speed driver at 0), averaged over the last 0.5 s."""
    from tracked_env import scenarios as sc
    key = (soil, dt, tuple(sorted(kw.items())))
    if key in _STATIC_CACHE:
        return _STATIC_CACHE[key]
    vp = VehicleParams()
    sim = Simulator(Terrain.flat(soil, length_m=20.0, width_m=6.0), vp, dt=dt, **kw)
    sc.settle_quasi_static(sim, vp.mass_total * G)
    weight = vp.mass_total * G
    n_avg = max(1, int(round(STATIC_AVG_S / dt)))
    sim.step(n_substeps=int(round(STATIC_REST_S / dt)) - n_avg)
    sink = fz = 0.0
    for _ in range(n_avg):
        sim.step(n_substeps=1)
        sink += float(sim.out[0, L.OT.sinkage_mean:L.OT.sinkage_mean + 2].mean())
        fz += float(sim.out[0, L.OT.ground_force + 2])
    v = (math.nan, math.nan) if sim.status()["diverged"] else (sink / n_avg, fz / n_avg / weight)
    _STATIC_CACHE[key] = v
    return v


def run_one(case: str, terrain: Terrain, dt: float, seconds: float, discard: float, kw: dict) -> dict:
    c = CASES[case]
    t_wall = time.perf_counter()
    total = discard + seconds
    rec, pose, sim, status = drive(terrain, dt, c["speed"], total, kw)
    wall = time.perf_counter() - t_wall
    res = {"case": case, "dt": dt, "wall_s": wall, "status": status,
           "diverged": bool(status & L.STATUS_DIVERGED), "off_map": bool(status & L.STATUS_OFF_MAP)}
    if res["diverged"] or res["off_map"]:
        return res
    fs = 1.0 / dt
    i0 = int(round(discard / dt))
    acc = rec[:, C_ACC:C_ACC + 6]
    names = ("x", "y", "z", "roll", "pitch", "yaw")
    aw_off = {ax: comfort.a_w(weight_fft(acc[:, k], fs, comfort.AXIS_WEIGHTING[ax])[i0:])
              for k, ax in enumerate(names)}
    ms_k = rec[i0:, C_MS:C_MS + 6].mean(axis=0)
    az = acc[i0:, 2]
    t50 = np.arange(math.ceil(discard / CONTROL_DT - 1e-9), int((total - dt) / CONTROL_DT) + 1) * CONTROL_DT
    idx50 = np.clip(np.round(t50 / dt).astype(np.int64), 0, rec.shape[0] - 1)
    f, p = seat_psd(az, dt)
    res.update({
        "aw_z_kernel": float(math.sqrt(ms_k[2])),
        "aw_z_offline": aw_off["z"],
        "av_kernel": float(math.sqrt(sum((comfort.K_COMFORT[ax] ** 2) * ms_k[names.index(ax)] for ax in AV_AXES))),
        "av_offline": float(math.sqrt(sum((comfort.K_COMFORT[ax] * aw_off[ax]) ** 2 for ax in AV_AXES))),
        "aw_offline": aw_off,
        "az_rms": float(np.sqrt(np.mean(az * az))),
        "az_peak50": float(np.max(np.abs(acc[idx50, 2]))),
        "az_peak_all": float(np.max(np.abs(az))),
        "az_hf50": band_rms(f, p, 50.0, math.inf),
        "psd_bands": [band_rms(f, p, lo, hi) for lo, hi in BANDS],
        "nyquist_hz": 0.5 * fs,
    })
    if c["soil"] != "rigid":
        sink, fz_w = static_sinkage(c["soil"], dt, kw)
        res["static_sink_mm"], res["static_fz_over_w"] = 1e3 * sink, fz_w
        res["rut_mm"] = 1e3 * rut_depth(terrain, sim, pose, discard, total - 1.0)
    if HAS_SPAN:
        sp = rec[i0:, C_SPAN:C_SPAN + 3]
        res["iters_per_substep"] = float(np.mean(sp[:, 0]))
        res["unconv_pct"] = float(100.0 * np.sum(sp[:, 1]) / (N_SPAN_SOLVES * sp.shape[0]))
        res["span_residual_max_n"] = float(np.nanmax(sp[:, 2])) if np.any(np.isfinite(sp[:, 2])) else math.nan
    return res


# ---- tables ----------------------------------------------------------------------------------------------
METRICS = (  # key, header, format
    ("aw_z_kernel", "a_wz kernel [m/s²]", "{:.3f}"),
    ("aw_z_offline", "a_wz offline [m/s²]", "{:.3f}"),
    ("av_kernel", "a_v kernel [m/s²]", "{:.3f}"),
    ("av_offline", "a_v offline [m/s²]", "{:.3f}"),
    ("az_rms", "a_z rms [m/s²]", "{:.3f}"),
    ("az_peak50", "max\\|a_z\\| 50 Hz [m/s²]", "{:.2f}"),
    ("az_hf50", "a_z >50 Hz rms [m/s²]", "{:.3f}"),
    ("static_sink_mm", "static sink [mm]", "{:.1f}"),
    ("static_fz_over_w", "static F_z/W", "{:.3f}"),
    ("rut_mm", "rut [mm]", "{:.1f}"),
    ("iters_per_substep", "iters/substep", "{:.1f}"),
    ("unconv_pct", "unconv [%]", "{:.2f}"),
    ("span_residual_max_n", "max span residual [N]", "{:.3g}"),
)


def _vals(runs: list, key: str) -> np.ndarray:
    v = [r[key] for r in runs if key in r and r[key] is not None]
    v = np.array(v, dtype=float)
    return v[np.isfinite(v)]


def aggregate(runs_by_dt: dict) -> dict:
    """{dt: {key: (mean, min, max)}} over the valid runs of each dt, plus the PSD bands and the counts."""
    agg = {}
    for dt, runs in runs_by_dt.items():
        ok = [r for r in runs if not (r["diverged"] or r["off_map"])]
        a = {"n_ok": len(ok), "n": len(runs), "wall_s": float(sum(r["wall_s"] for r in runs))}
        for key, _, _ in METRICS:
            v = _vals(ok, key)
            a[key] = (float(v.mean()), float(v.min()), float(v.max())) if v.size else None
        if ok:
            b = np.array([r["psd_bands"] for r in ok], dtype=float)
            a["psd_bands"] = [float(np.nanmean(b[:, k])) if np.any(np.isfinite(b[:, k])) else math.nan
                              for k in range(len(BANDS))]
            a["nyquist_hz"] = ok[0]["nyquist_hz"]
        agg[dt] = a
    return agg


def markdown(case: str, agg: dict, dts: list) -> str:
    ref = min(dts)
    keys = [m for m in METRICS if any(agg[dt].get(m[0]) is not None for dt in dts)]
    lines = [f"### {case}: {CASES[case]['title']}", ""]
    hdr = "| dt [ms] | runs ok | " + " | ".join(h for _, h, _ in keys) + " | wall [s] |"
    lines += [hdr, "|" + "---|" * (len(keys) + 3)]
    for dt in dts:
        a = agg[dt]
        cells = []
        for key, _, fmt in keys:
            v = a.get(key)
            if v is None:
                cells.append("n/a")
            elif a["n_ok"] > 1:
                cells.append(f"{fmt.format(v[0])} ({fmt.format(v[1])}..{fmt.format(v[2])})")
            else:
                cells.append(fmt.format(v[0]))
        lines.append(f"| {1e3 * dt:g} | {a['n_ok']}/{a['n']} | " + " | ".join(cells) + f" | {a['wall_s']:.1f} |")
    lines += ["", f"Deviation of the mean from dt = {1e3 * ref:g} ms [%]:", ""]
    lines += ["| dt [ms] | " + " | ".join(h for _, h, _ in keys) + " |", "|" + "---|" * (len(keys) + 1)]
    for dt in dts:
        cells = []
        for key, _, _ in keys:
            v, r = agg[dt].get(key), agg[ref].get(key)
            if v is None or r is None or r[0] == 0:
                cells.append("n/a")
            else:
                cells.append(f"{100.0 * (v[0] - r[0]) / abs(r[0]):+.1f}")
        lines.append(f"| {1e3 * dt:g} | " + " | ".join(cells) + " |")
    lines += ["", "Welch PSD of seat a_z (1 s Hann segments), band r.m.s. [m/s²], mean over seeds:", ""]
    names = ["0-10 Hz", "10-50 Hz", "50-200 Hz", "200 Hz-Nyquist"]
    lines += ["| dt [ms] | Nyquist [Hz] | " + " | ".join(names) + " |", "|" + "---|" * (len(names) + 2)]
    for dt in dts:
        a = agg[dt]
        if "psd_bands" not in a:
            lines.append(f"| {1e3 * dt:g} | | " + " | ".join("n/a" for _ in names) + " |")
            continue
        cells = ["n/a" if not math.isfinite(v) else f"{v:.3f}" for v in a["psd_bands"]]
        lines.append(f"| {1e3 * dt:g} | {a['nyquist_hz']:.0f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--seeds", type=int, default=3, help="terrain draws per case (default 3)")
    ap.add_argument("--seconds", type=float, default=20.0, help="evaluated driving time per run [s] (default 20)")
    ap.add_argument("--discard", type=float, default=3.0, help="settle / transient not evaluated [s] (default 3)")
    ap.add_argument("--dts", type=float, nargs="+", default=list(DTS_DEFAULT), help="simulator steps [s]")
    ap.add_argument("--span-tol", type=float, default=None, help="convergent solver only: span tolerance [N]")
    ap.add_argument("--span-iter", type=int, default=None, help="convergent solver only: iteration cap")
    ap.add_argument("--json", default=None, help="write every run and the aggregates to this file")
    ap.add_argument("--quick", action="store_true", help="one seed, 6 s per run")
    ap.add_argument("--memory-refine", type=int, default=None,
                    help="the soil memory's grid: nodes per 5 cm elevation cell (its mesh convergence; default: "
                         "the terrains' own, terrains.MEMORY_REFINE)")
    a = ap.parse_args(argv)
    if a.quick:
        a.seeds, a.seconds = 1, 6.0
    if a.seeds < 1 or not (a.seconds > 1.5) or a.discard < 0 or not (a.memory_refine is None
                                                                       or 1 <= a.memory_refine <= 8):
        ap.error("--seeds >= 1, --seconds > 1.5, --discard >= 0, 1 <= --memory-refine <= 8")
    dts = sorted({float(d) for d in a.dts}, reverse=True)
    kw = solver_kwargs(a.span_tol, a.span_iter)
    t_start = time.perf_counter()
    print(f"# Step-size convergence ({solver_label(kw)})\n")
    print(f"code: {os.path.dirname(os.path.dirname(tracked_env.__file__))}; span fields in OUT: {HAS_SPAN}; "
          f"memory grid {5.0 / (a.memory_refine or MEMORY_REFINE):g} cm; {a.seeds} seed(s), "
          f"{a.discard:g} s discarded + {a.seconds:g} s evaluated per run; "
          f"dts {[f'{1e3 * d:g} ms' for d in dts]}\n", flush=True)
    report = {"solver": solver_label(kw), "solver_kwargs": kw, "has_span_fields": HAS_SPAN, "seeds": a.seeds,
              "seconds": a.seconds, "discard": a.discard, "dts": dts, "cases": {}}
    for case in a.cases:
        t_case = time.perf_counter()
        runs_by_dt = {dt: [] for dt in dts}
        for s in range(a.seeds):
            terrain = case_terrain(case, s, a.discard + a.seconds, a.memory_refine)
            for dt in dts:
                r = run_one(case, terrain, dt, a.seconds, a.discard, kw)
                r["seed"] = s
                runs_by_dt[dt].append(r)
                if r["diverged"] or r["off_map"]:
                    print(f"  {case} seed {s} dt {1e3 * dt:g} ms: "
                          f"{'diverged' if r['diverged'] else 'left the map'}", flush=True)
        agg = aggregate(runs_by_dt)
        print(markdown(case, agg, dts))
        print(f"\n{case}: {time.perf_counter() - t_case:.0f} s\n", flush=True)
        report["cases"][case] = {"title": CASES[case]["title"],
                                 "runs": [r for dt in dts for r in runs_by_dt[dt]],
                                 "aggregate": {f"{dt:g}": v for dt, v in agg.items()}}
    total = time.perf_counter() - t_start
    report["run_time_s"] = total
    print(f"Run time: {total:.0f} s")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(report, fh, indent=1, default=float)
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
