"""Where a substep's time goes: the phases of ``step.vehicle_substeps``, timed with the CPU's cycle counter.

    python benchmarks/phases.py [--soil sandy_loam] [--seconds 4] [--soil-functions exact lut] [--span-reuse both]

``substeps_timed`` is a replica of ``vehicle_substeps``'s loop body (one vehicle, the same phase kernels in
the same order) with a cycle-counter read between the phases; it advances a real ``Simulator``'s arrays and
is checked against the kernel (the replica's state after the window must equal, bitwise, a second simulator
stepped by ``Simulator.step`` from the same start), so it measures the code that runs.  Each phase's median
over the substeps (robust to preemptions on a shared machine) gives its share; the table scales the shares
to the kernel's own measured us/substep.  Used by benchmarks/rtf.py.  ``--span-reuse both``: the split with
the span Newton's first evaluation taken from the contact phase (``track_spans(reuse=True)``, the kernel's
way since issue 14) and evaluated afresh (``reuse=False``, before), each replica checked bitwise against the
kernel, and the catenary phase's median cycles of both.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np
from llvmlite import ir
from numba import njit
from numba.core import types
from numba.extending import intrinsic

from tracked_env.params import PA
from tracked_env.sim.contact import bearing_fractions, contact_summary, node_forces, node_soil
from tracked_env.sim.driver import drive
from tracked_env.sim.hull import (heading, hull_accelerations, hull_loads, integrate, state_outputs,
                                  wheel_positions)
from tracked_env.sim.hull_frame import quat_to_rot
from tracked_env.sim.layout import (FIRST_ACCUMULATOR, N_NODES, N_NODE_ROWS, N_OUT, N_SIDES, N_STATE, N_WHEELS,
                                    OPT_LUT, OT, ST, W, WN)
from tracked_env.sim.running_gear import GRAVITY, running_gear
from tracked_env.sim.seat import iso_filters, seat_acceleration
from tracked_env.sim.step import V_UNLOAD
from tracked_env.sim.track import track_nodes, track_spans, track_tension_forces

PHASES = ("setup + running_gear", "track_nodes", "node_soil (terrain, Bekker)", "bearing_fractions",
          "track_spans (catenary Newton)", "node_forces (shear, rut writes)", "tension forces + summary",
          "drive", "hull_loads + wheel_positions", "hull_accelerations (Schur)", "seat + ISO filters",
          "integrate + outputs")


@intrinsic
def _cycles(typingctx):
    def codegen(context, builder, sig, args):
        fn = builder.module.declare_intrinsic("llvm.readcyclecounter", fnty=ir.FunctionType(ir.IntType(64), []))
        return builder.call(fn, [])
    return types.int64(), codegen


@njit(error_model="numpy", _nrt=False)
def substeps_timed(prm, st, cmd, dt, n_sub, elev, soil_index, soil_scale, soil_table, gv, tmap, trut, tpmax,
                   tcount, bmap, brut, bshear, out, span_tol, span_iter, wk, backup, opts, cyc, row0, reuse):
    """``vehicle_substeps`` (no divergence handling) with the cycles of each phase of substep ``i`` in
    ``cyc[row0 + i]``."""
    status = int(out[OT.status])
    R = wk[W.R:W.R + WN.R].reshape((3, 3))
    Fw = wk[W.Fw:W.Fw + WN.Fw].reshape((N_SIDES * N_WHEELS, 3))
    Fh = wk[W.Fh:W.Fh + WN.Fh]
    run_z = wk[W.run_z:W.run_z + WN.run_z]
    v_belt = wk[W.v_belt:W.v_belt + WN.v_belt]
    nodes = wk[W.nodes:W.nodes + WN.nodes].reshape((N_NODE_ROWS, N_NODES))
    pos = st[ST.pos:ST.pos + 3]
    vel = st[ST.vel:ST.vel + 3]
    om = st[ST.omega:ST.omega + 3]
    b = prm[PA.b]
    half_gauge = 0.5 * prm[PA.gauge]
    for a in range(FIRST_ACCUMULATOR, N_OUT):
        out[a] = 0.0
    lut = opts[OPT_LUT] > 0.5
    for _sub in range(n_sub):
        cr = cyc[row0 + _sub]
        c0 = _cycles()
        for a in range(N_STATE):
            backup[a] = st[a]
        for a in range(FIRST_ACCUMULATOR):
            out[a] = 0.0
        for a in range(W.nodes):
            wk[a] = 0.0
        quat_to_rot(st[ST.quat:ST.quat + 4], R)
        hx, hy, eyhx, eyhy = heading(R)
        stop_force, act_power = running_gear(prm, st, cmd, dt, wk, out)
        Fh[2] -= prm[PA.m_hull] * GRAVITY
        for s in range(N_SIDES):
            v_belt[s] = st[ST.sprocket_speed + s] * prm[PA.sprocket_r]
        vfw = vel[0] * hx + vel[1] * hy
        beta = abs(vfw) / V_UNLOAD
        if beta > 1.0:
            beta = 1.0
        c1 = _cycles()
        cr[0] += c1 - c0
        for s in range(N_SIDES):
            ys = half_gauge if s == 0 else -half_gauge
            t0 = _cycles()
            T, Tn, Sx, Sz, vx0, vz0 = track_nodes(prm, st, s, wk, nodes, out, 1.0 / dt)
            t1 = _cycles()
            status |= node_soil(R, pos, st, s, ys, b, dt, nodes, wk, elev, soil_index, soil_scale, soil_table,
                                gv, tmap, trut, bmap, brut, lut)
            t2 = _cycles()
            bearing_fractions(nodes, vfw, beta, prm[PA.shoe_half])
            t3 = _cycles()
            track_spans(st, s, Tn, b, nodes, dt, span_tol, span_iter, wk, out, R, ys, lut, reuse)
            t4 = _cycles()
            status |= node_forces(R, pos, vel, om, st, s, ys, b, dt, hx, hy, eyhx, eyhy, Sx, Sz, nodes, wk, gv,
                                  tmap, trut, tpmax, tcount, bmap, bshear, out, prm[PA.tight], lut)
            t5 = _cycles()
            track_tension_forces(prm, st, s, T, R, nodes, wk, out, Sx, Sz, vx0, vz0, ys)
            contact_summary(s, wk, out)
            t6 = _cycles()
            cr[1] += t1 - t0
            cr[2] += t2 - t1
            cr[3] += t3 - t2
            cr[4] += t4 - t3
            cr[5] += t5 - t4
            cr[6] += t6 - t5
        c2 = _cycles()
        for k in range(N_SIDES * N_WHEELS):
            out[OT.wheel_load + k] = Fw[k, 2] + prm[PA.m_wheel + (k % N_WHEELS)] * GRAVITY - run_z[k]
        mode = drive(prm, st, cmd, dt, wk, out)
        c3 = _cycles()
        hull_loads(prm, st, cmd, dt, R, hx, hy, wk, out)
        wheel_positions(prm, wk)
        c4 = _cycles()
        Ab0, Ab1, Ab2, al0, al1, al2 = hull_accelerations(prm, st, R, wk)
        c5 = _cycles()
        seat_acceleration(prm, om, Ab0, Ab1, Ab2, al0, al1, al2, out)
        out[OT.stop_force] = stop_force
        out[OT.act_power] = act_power
        iso_filters(prm, st, dt, n_sub, out)
        out[OT.act_energy] += act_power * dt
        out[OT.stop_impulse] += stop_force * dt
        out[OT.call_time] += dt
        c6 = _cycles()
        aw0, aw1, aw2 = integrate(st, mode, dt, wk, Ab0, Ab1, Ab2, al0, al1, al2, R)
        out[OT.hull_acc] = aw0
        out[OT.hull_acc + 1] = aw1
        out[OT.hull_acc + 2] = aw2
        state_outputs(st, R, out)
        c7 = _cycles()
        cr[7] += c3 - c2
        cr[8] += c4 - c3
        cr[9] += c5 - c4
        cr[10] += c6 - c5
        cr[11] += c7 - c6
    out[OT.status] = status
    return status


def _sim(soil: str, speed: float, seconds: float, soil_functions: str):
    from terrains import Terrain
    from tracked_env.sim.simulator import Simulator
    sim = Simulator(Terrain.flat(soil, length_m=speed * seconds + 40.0, width_m=6.0), soil_functions=soil_functions)
    sim.place(x=5.0, speed=speed)
    sim.command(speed=speed)
    sim.step(n_substeps=1000)
    return sim


def _call(sim, k: int, cyc: np.ndarray, row0: int, reuse: bool = True) -> None:
    b, e = sim.bank, 0
    substeps_timed(sim.params[e], sim.state[e], sim._cmd[e], sim.dt, k, b.elev[0], b.soil_index[0], b.soil_scale[0],
                   b.soil_table[0], b.gv[0], sim.tmap[e], sim.trut[e], sim.tpmax[e], sim.tcount[e:e + 1],
                   b.btmap[0], b.btrut, b.btshear, sim.out[e], sim.span_tol, sim.span_iter, sim._work[e],
                   sim._backup[e], sim.opts, cyc, row0, reuse)


def phase_split(soil: str = "sandy_loam", seconds: float = 4.0, speed: float = 5.0,
                soil_functions: str = "exact", reuse: bool = True) -> dict:
    """Shares of the substep's phases (one vehicle, one thread, the default dt, 5 substeps per call as an env)
    and whether the replica reproduced the kernel bitwise."""
    import numba
    numba.set_num_threads(1)
    timed, ref = _sim(soil, speed, seconds, soil_functions), _sim(soil, speed, seconds, soil_functions)
    k = 5
    n = int(seconds / timed.dt) // k
    cyc = np.zeros((n * k, len(PHASES)), np.int64)
    _call(timed, k, cyc, 0, reuse)       # compile
    ref.step(n_substeps=k)
    cyc[:] = 0
    t0 = time.perf_counter()
    for _ in range(n):
        ref.step(n_substeps=k)
    us = (time.perf_counter() - t0) / (n * k) * 1e6
    for i in range(n):
        _call(timed, k, cyc, i * k, reuse)
    same = bool(np.array_equal(timed.state, ref.state) and np.array_equal(timed.trut, ref.trut))
    # the median substep of each phase: a preemption by another process (a shared machine) lands in one
    # phase of one substep and would inflate a sum, not the median
    med = np.median(cyc, axis=0)
    share = med / med.sum()
    return {"soil": soil, "soil_functions": soil_functions, "span_reuse": reuse, "us_per_substep": us,
            "replica_bitwise": same, "median_cycles": {p: float(c) for p, c in zip(PHASES, med)},
            "phases": {p: float(s) for p, s in zip(PHASES, share)}}


def print_split(r: dict) -> None:
    print(f"phase split, {r['soil']}, soil_functions={r['soil_functions']!r}: {r['us_per_substep']:.2f} us/substep "
          f"(replica reproduces the kernel bitwise: {r['replica_bitwise']})")
    for p, s in r["phases"].items():
        print(f"  {p:34s} {100 * s:5.1f} %  {s * r['us_per_substep']:6.2f} us")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--soil", default="sandy_loam")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--soil-functions", nargs="+", default=["exact", "lut"])
    ap.add_argument("--span-reuse", choices=("on", "off", "both"), default="on")
    a = ap.parse_args()
    modes = {"on": [True], "off": [False], "both": [False, True]}[a.span_reuse]
    rows = [phase_split(a.soil, a.seconds, soil_functions=f, reuse=m) for f in a.soil_functions for m in modes]
    for r in rows:
        print_split(r)
    if a.span_reuse == "both":
        span = PHASES[4]
        print("the span Newton's first evaluation evaluated afresh (before) / from the contact phase (after), "
              "median cycles of the catenary phase per substep and of the whole substep (sum of phase medians):")
        for f in a.soil_functions:
            off, on = (next(r for r in rows if r["soil_functions"] == f and r["span_reuse"] == m) for m in (False, True))
            t0, t1 = sum(off["median_cycles"].values()), sum(on["median_cycles"].values())
            print(f"  {f:6s} track_spans {off['median_cycles'][span]:8.0f} -> {on['median_cycles'][span]:8.0f} cycles "
                  f"({on['median_cycles'][span] / off['median_cycles'][span] - 1:+.1%}); substep {t0:8.0f} -> "
                  f"{t1:8.0f} ({t1 / t0 - 1:+.1%})")
    print(json.dumps({"benchmark": "phases", "rows": rows}))


if __name__ == "__main__":
    main()
