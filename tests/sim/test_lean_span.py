"""The lean span solve (issue 14, item 3): the first evaluation of each span's Newton takes the pressures the
contact phase (``node_soil``) computed at the warm start instead of evaluating the soil law again; the
result must be the same, bit for bit, as evaluating it (``track_spans(..., reuse=False)``)."""
from __future__ import annotations

import numpy as np
import pytest

from tracked_env.params import PA
from tracked_env.sim import contact, hull, hull_frame, running_gear, track
from tracked_env.sim.layout import N_INTERIOR, N_NODE_ROWS, N_NODES, N_OUT, N_SEG, N_SPANS, N_WORK, NR, ST, W
from tracked_env.sim.step import V_UNLOAD

from tests.sim.test_contact_forces import _run_sim


def _span_inputs(sim, s):
    """The arguments of ``track_spans`` for side ``s`` of vehicle 0 in its next substep (the phases before it
    run as ``step.vehicle_substeps`` runs them)."""
    e = 0
    prm, st, cmd, dt = sim.params[e], sim.state[e].copy(), sim.cmd[e].copy(), sim.dt
    bk, k = sim.bank, sim.slot[e]
    wk = np.zeros(N_WORK)
    out = np.zeros(N_OUT)
    R = np.zeros((3, 3))
    hull_frame.quat_to_rot(st[ST.quat:ST.quat + 4], R)
    hx, hy, _, _ = hull.heading(R)
    running_gear.running_gear(prm, st, cmd, dt, wk, out)
    for side in range(2):
        wk[W.v_belt + side] = st[ST.sprocket_speed + side] * prm[PA.sprocket_r]
    vel = st[ST.vel:ST.vel + 3]
    vfw = vel[0] * hx + vel[1] * hy
    beta = min(abs(vfw) / V_UNLOAD, 1.0)
    nodes = np.zeros((N_NODE_ROWS, N_NODES))
    ys = 0.5 * prm[PA.gauge] * (1 if s == 0 else -1)
    T, Tn, *_ = track.track_nodes(prm, st, s, wk, nodes, out, 1.0 / dt)
    contact.node_soil(R, st[ST.pos:ST.pos + 3], st, s, ys, prm[PA.b], dt, nodes, wk, bk.elev[k], bk.soil_index[k],
                      bk.soil_scale[k], bk.soil_table[k], bk.gv[k], sim.tmap[e], sim.trut[e], bk.btmap[k], bk.btrut,
                      sim.opts[0] > 0.5)
    contact.bearing_fractions(nodes, vfw, beta, prm[PA.shoe_half])
    return dict(st=st, s=s, Tn=Tn, b=prm[PA.b], nodes=nodes, dt=dt, tol=sim.span_tol, max_iter=sim.span_iter,
                wk=wk, out=out, R=R, ys=ys, lut=sim.opts[0] > 0.5)


@pytest.mark.parametrize("soil, speed, yaw_rate", [("sandy_loam", 4.0, 0.0), ("sandy_loam", 2.0, 0.3),
                                                    ("dry_sand", 5.0, 0.0), ("rigid", 3.0, 0.0)])
def test_the_first_span_evaluation_from_the_contact_phase_changes_no_bit(soil, speed, yaw_rate):
    sim = _run_sim(soil, speed, 0.0, yaw_rate, 300)
    reused = 0
    for step in range(6):
        for s in range(2):
            a = _span_inputs(sim, s)
            res = {}
            for reuse in (False, True):
                st, nodes, wk, out = a["st"].copy(), a["nodes"].copy(), a["wk"].copy(), a["out"].copy()
                missed = track.track_spans(st, a["s"], a["Tn"], a["b"], nodes, a["dt"], a["tol"], a["max_iter"], wk,
                                           out, a["R"], a["ys"], a["lut"], reuse)
                res[reuse] = (missed, st, nodes, wk, out)
            assert res[False][0] == res[True][0]
            for x, y in zip(res[False][1:], res[True][1:]):
                assert np.array_equal(x, y, equal_nan=True)
            # interior nodes that carried pressure at the warm start: the reuse was exercised
            for k in range(N_SPANS):
                o = N_SEG * (k + 1) + 1
                reused += int(np.sum(a["nodes"][NR.ps, o:o + N_INTERIOR] > 0.0))
        sim.step(None, 7)
    assert reused > 20



def test_a_node_that_moved_from_its_warm_start_is_evaluated_afresh():
    """``_span_eval(reuse=True)`` takes the contact phase's pressure only where u == u0; a node the Newton moved
    (clamped to a wheel's patch, or any other offset) gets the soil law at its new sinkage."""
    sim = _run_sim("dry_sand", 3.0, 0.0, 0.0, 300)
    moved = 0
    for s in range(2):
        a = _span_inputs(sim, s)
        # the rows track_spans prepares before each span's solve (patch-edge sinkages, bearing fractions)
        after = a["nodes"].copy()
        track.track_spans(a["st"].copy(), s, a["Tn"], a["b"], after, a["dt"], a["tol"], a["max_iter"],
                          a["wk"].copy(), a["out"].copy(), a["R"], a["ys"], a["lut"], False)
        for k in range(N_SPANS):
            o = N_SEG * (k + 1) + 1
            u_at = ST.u + (s * N_SPANS + k) * N_INTERIOR
            u0 = a["st"][u_at:u_at + N_INTERIOR].copy()
            u = u0.copy()
            u[1::2] -= 1e-3                                     # every other node 1 mm deeper
            res = {}
            for reuse in (False, True):
                nodes = a["nodes"].copy()
                for row in (NR.w_span, NR.d_edge_f, NR.d_edge_r):
                    nodes[row] = after[row]
                r, dg = np.zeros(N_INTERIOR), np.zeros(N_INTERIOR)
                track._span_eval(u, u0, 2e4, a["wk"][W.ds_span + k], a["b"], nodes, o, 1.0 / a["dt"], r, dg, a["lut"],
                                 reuse)
                res[reuse] = (r, dg, nodes)
            for x, y in zip(res[False], res[True]):
                assert np.array_equal(x, y)
            moved += int(np.sum(a["nodes"][NR.ps, o + 1:o + N_INTERIOR:2] > 0.0))
    assert moved >= 4                                          # moved nodes that carried pressure
