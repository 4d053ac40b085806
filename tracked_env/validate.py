"""``python -m tracked_env.validate``: the simulator against the analytic terramechanics results.

For every named soil: static sinkage vs Bekker's uniform-pressure plate, thrust vs slip vs Wong's
uniform-pressure formula, towed resistance vs Bekker's compaction resistance (with the uniform sinkage z0
and with the rut depth the run actually left), and the vertical force balance at rest.  Prints a Markdown
table (simulated, analytic, error); ``--json FILE`` also writes the numbers.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

from tracked_env import scenarios as sc
from tracked_env.params import G, VehicleParams
from terrains.soils import SOILS

SLIPS = (0.05, 0.1, 0.2, 0.5)


def catenary_check() -> dict:
    """Discretised catenary vs the analytic solution of T w'' = b k w (n = 1) for one span."""
    from tracked_env.sim.track_reference import analytic_deflection, discrete_deflection
    T, L, b, k, h = 8000.0, 0.41, 0.30, 2.0e6, 0.03
    a = analytic_deflection(T, L, b, k, h)
    d = discrete_deflection(T, L, b, k, h)
    return {"analytic_m": a, "simulated_m": d, "error": d / a - 1}


def run(soils: list[str], vehicle: VehicleParams | None = None) -> list[dict]:
    vp = vehicle or VehicleParams()
    W = vp.mass_total * G
    b, l = vp.track_width, vp.contact_length
    p = W / (2 * b * l)
    rows = []
    for name in soils:
        s = SOILS[name]
        r = {"soil": name}
        st = sc.static_settle(name, vp)
        z0 = sc.bekker_sinkage(s, p, b)
        r.update(force_balance=st["total_vertical_force_n"] / st["weight_n"] - 1,
                 sinkage_sim_m=st["sinkage_m"], sinkage_max_m=st["sinkage_max_m"], sinkage_bekker_m=z0)
        tr = sc.traction_vs_slip(name, SLIPS, vp)
        r["thrust_sim_n"] = tr["thrust_n"]
        r["thrust_wong_n"] = [sc.wong_thrust(s, W, b, l, i) for i in SLIPS]
        r["drawbar_pull_n"] = tr["drawbar_pull_n"]
        tw = sc.towed_resistance(name, vp)
        r.update(towed_sim_n=tw["resistance_n"], compaction_sim_n=tw["compaction_n"], rut_m=tw["rut_depth_m"],
                 rc_bekker_z0_n=2 * sc.compaction_resistance(s, z0, b),
                 rc_bekker_rut_n=2 * sc.compaction_resistance(s, tw["rut_depth_m"], b))
        rows.append(r)
    return rows


def table(rows: list[dict], cat: dict) -> str:
    out = ["| soil | quantity | simulated | analytic | error |", "|---|---|---:|---:|---:|"]

    def add(soil, q, sim, ana):
        err = sim / ana - 1 if ana != 0 else math.nan
        out.append(f"| {soil} | {q} | {sim:.4g} | {ana:.4g} | {100 * err:+.1f} % |")

    for r in rows:
        s = r["soil"]
        out.append(f"| {s} | sum of contact forces / weight at rest | {1 + r['force_balance']:.5f} | 1 | "
                   f"{100 * r['force_balance']:+.2f} % |")
        add(s, "static sinkage [mm] (Bekker, uniform p)", 1e3 * r["sinkage_sim_m"], 1e3 * r["sinkage_bekker_m"])
        for i, fs, fw in zip(SLIPS, r["thrust_sim_n"], r["thrust_wong_n"]):
            add(s, f"thrust at slip {i} [N] (Wong)", fs, fw)
        add(s, "towed resistance [N] vs R_c(z0)", r["towed_sim_n"], r["rc_bekker_z0_n"])
        add(s, "towed resistance [N] vs R_c(rut depth)", r["towed_sim_n"], r["rc_bekker_rut_n"])
        add(s, "its compaction part [N] vs R_c(rut depth)", r["compaction_sim_n"], r["rc_bekker_rut_n"])
    out.append(f"| - | catenary max deflection, n = 1 [mm] | {1e3 * cat['simulated_m']:.4g} | "
               f"{1e3 * cat['analytic_m']:.4g} | {100 * cat['error']:+.1f} % |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tracked_env.validate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--soils", nargs="*", default=[k for k in SOILS if k != "rigid"],
                    help="soils to run (default: all named deformable soils)")
    ap.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    a = ap.parse_args(argv)
    for s in a.soils:
        if s not in SOILS or s == "rigid":
            print(f"error: soil {s!r} is not a named deformable soil; choose from "
                  f"{[k for k in SOILS if k != 'rigid']}", file=sys.stderr)
            return 2
    t0 = time.perf_counter()
    rows = run(a.soils)
    cat = catenary_check()
    print(table(rows, cat))
    print(f"\n({time.perf_counter() - t0:.1f} s)")
    if a.json:
        from tracked_env.io_util import atomic_write_text
        atomic_write_text(a.json, json.dumps({"rows": rows, "catenary": cat}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
