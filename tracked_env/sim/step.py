"""The substep of one vehicle, composed from the phase kernels, and the batched step over many (``prange``
over vehicles).

One substep (semi-implicit Euler, default dt = 1 ms), phase by phase:

1. ``running_gear``: wheel kinematics (arm circles, tensioner), suspension forces, actuator lag;
2. per side, ``track`` and ``contact``: track geometry and tension from the loop length
   (``track_nodes``), terrain and soil at every node (``node_soil``), the pressure-bearing part of each
   node (``bearing_fractions``), the catenary spans (``track_spans``), the node forces with shear and the
   multi-pass update (``node_forces``), the tension on wheels, sprocket and hull
   (``track_tension_forces``);
3. ``driver.drive``: sprocket drive (PI drivers, engine map, prescribed or free sprockets);
4. ``hull``: external hull loads, the coupled hull + wheel accelerations (Schur complement), seat point
   and ISO 2631-1 filters (``seat``), integration, outputs of the new state and the divergence check.
"""
import numba

from tracked_env.jit import njit, njit_parallel
from tracked_env.params import PA
from tracked_env.sim.contact import bearing_fractions, contact_summary, node_forces, node_soil
from tracked_env.sim.driver import drive
from tracked_env.sim.hull import (heading, hull_accelerations, hull_loads, integrate, state_outputs,
                                  wheel_positions)
from tracked_env.sim.hull_frame import quat_to_rot
from tracked_env.sim.layout import (FIRST_ACCUMULATOR, N_NODES, N_NODE_ROWS, N_OUT, N_SIDES, N_STATE, N_WHEELS, OPT_LUT,
                                    OT, ST, STATUS_DIVERGED, STATUS_STATE_FULL, STATUS_UNCONVERGED, W, WN)
from tracked_env.sim.running_gear import GRAVITY, running_gear
from tracked_env.sim.seat import iso_filters, seat_acceleration
from tracked_env.sim.track import track_nodes, track_spans, track_tension_forces

V_UNLOAD = 0.05     # [m/s] hull speed above which the downstream half of a node unloads fully


@njit
def vehicle_substeps(prm, st, cmd, dt, n_sub, elev, soil_index, soil_scale, soil_table, gv, tmap, trut, tpmax,
                     tcount, bmap, brut, bshear, out, span_tol, span_iter, wk, backup, opts):
    """Advance one vehicle by ``n_sub`` steps of dt [s].

    ``prm`` (N_PARAMS,), ``st`` (N_STATE,), ``cmd`` (N_CMD,), ``out`` (N_OUT,) of one vehicle; its terrain
    slot (``elev``, ``soil_index``, ``soil_scale``, ``soil_table``, ``gv``) and multi-pass tiles (``tmap``,
    ``trut``, ``tpmax``, ``tcount`` (1,)) over the slot's shared old-rut tiles (``bmap`` (ntx, nty), ``brut``,
    ``bshear``: read-only, ``sim.state``); ``span_tol`` [N] and ``span_iter`` the tolerance and iteration cap
    of the span equilibria (a miss sets STATUS_UNCONVERGED); ``wk`` work buffer (N_WORK,),
    ``backup`` (N_STATE,); ``opts`` (N_OPTS,) the simulator options (``layout.OPT_*``).  Status bits in
    ``out[status]`` are sticky; a diverged vehicle keeps its last finite state and is not advanced.  Outputs
    are those of the last substep, the accumulators (from ``iso_aw`` on) sum over the call.  Returns the
    status bits.
    """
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
        if status & STATUS_DIVERGED:
            break
        for a in range(N_STATE):
            backup[a] = st[a]
        for a in range(FIRST_ACCUMULATOR):
            out[a] = 0.0
        # zero the accumulators of the work buffer (the per-node block is written before it is read)
        for a in range(W.nodes):
            wk[a] = 0.0
        quat_to_rot(st[ST.quat:ST.quat + 4], R)
        hx, hy, eyhx, eyhy = heading(R)
        stop_force, act_power = running_gear(prm, st, cmd, dt, wk, out)
        Fh[2] -= prm[PA.m_hull] * GRAVITY
        # track and soil, per side
        for s in range(N_SIDES):
            v_belt[s] = st[ST.sprocket_speed + s] * prm[PA.sprocket_r]
        # forward speed of the hull over the ground: which half of each node's track is downstream (unloading)
        vfw = vel[0] * hx + vel[1] * hy
        beta = abs(vfw) / V_UNLOAD
        if beta > 1.0:
            beta = 1.0
        for s in range(N_SIDES):
            ys = half_gauge if s == 0 else -half_gauge
            T, Tn, Sx, Sz, vx0, vz0 = track_nodes(prm, st, s, wk, nodes, out, 1.0 / dt)
            status |= node_soil(R, pos, st, s, ys, b, dt, nodes, wk, elev, soil_index, soil_scale, soil_table,
                                gv, tmap, trut, bmap, brut, lut)
            bearing_fractions(nodes, vfw, beta, prm[PA.shoe_half])
            # reuse: the span Newton's first evaluation takes node_soil's pressures (the same bits, fewer powers)
            if track_spans(st, s, Tn, b, nodes, dt, span_tol, span_iter, wk, out, R, ys, lut, True) > 0:
                status |= STATUS_UNCONVERGED
            status |= node_forces(R, pos, vel, om, st, s, ys, b, dt, hx, hy, eyhx, eyhy, Sx, Sz, nodes, wk, gv,
                                  tmap, trut, tpmax, tcount, bmap, bshear, out, prm[PA.tight], lut)
            track_tension_forces(prm, st, s, T, R, nodes, wk, out, Sx, Sz, vx0, vz0, ys)
            contact_summary(s, wk, out)
        # wheel loads: vertical ground load carried by each wheel (its own sinkage force and the tension terms
        # of its catenary spans, without the pull of the straight front and top runs)
        for k in range(N_SIDES * N_WHEELS):
            out[OT.wheel_load + k] = Fw[k, 2] + prm[PA.m_wheel + (k % N_WHEELS)] * GRAVITY - run_z[k]
        mode = drive(prm, st, cmd, dt, wk, out)
        hull_loads(prm, st, cmd, dt, R, hx, hy, wk, out)
        wheel_positions(prm, wk)
        Ab0, Ab1, Ab2, al0, al1, al2 = hull_accelerations(prm, st, R, wk)
        seat_acceleration(prm, om, Ab0, Ab1, Ab2, al0, al1, al2, out)
        out[OT.stop_force] = stop_force
        out[OT.act_power] = act_power
        iso_filters(prm, st, dt, n_sub, out)
        out[OT.act_energy] += act_power * dt
        out[OT.stop_impulse] += stop_force * dt
        out[OT.call_time] += dt
        aw0, aw1, aw2 = integrate(st, mode, dt, wk, Ab0, Ab1, Ab2, al0, al1, al2, R)
        out[OT.hull_acc] = aw0
        out[OT.hull_acc + 1] = aw1
        out[OT.hull_acc + 2] = aw2
        if not state_outputs(st, R, out):
            status |= STATUS_DIVERGED
        if status & STATUS_DIVERGED:
            # keep the last finite state: the caller sees the flag, never a NaN
            for a in range(N_STATE):
                st[a] = backup[a]
    out[OT.status] = status
    return status


@njit
def _pool_summary(tcount, out):
    """Largest pool use over the vehicles times 8, plus STATUS_STATE_FULL if any vehicle's pool overflowed:
    the owner grows the pools only when this says so (one integer instead of numpy calls per step)."""
    m = 0
    full = 0
    for e in range(tcount.shape[0]):
        if tcount[e] > m:
            m = tcount[e]
        if int(out[e, OT.status]) & STATUS_STATE_FULL:
            full = STATUS_STATE_FULL
    return m * 8 + full


@njit_parallel
def step_batch(params, state, cmd, dt, n_sub, elev, soil_index, soil_scale, soil_table, gv, slot, tmap, trut,
               tpmax, tcount, btmap, btrut, btshear, out, span_tol, span_iter, work, backup, opts):
    """Advance every vehicle by ``n_sub`` substeps of ``dt``; parallel over vehicles.

    ``params`` (n, N_PARAMS), ``state`` (n, N_STATE), ``cmd`` (n, N_CMD), ``out`` (n, N_OUT) float64;
    read-only terrain slots shared by the vehicles (``sim.TerrainBank``): ``elev`` (k, nx, ny) [m],
    ``soil_index`` (k, nx, ny) int8, ``soil_scale`` (k, nx, ny) factor on the Bekker moduli, ``soil_table``
    (k, n_soils, N_SOIL_COLS), grid vectors ``gv`` (k, 5) (each slot's own origin and size: the arrays may
    be padded); ``slot`` (n,) int64: the terrain slot each vehicle drives on; per-vehicle tiled multi-pass
    state (``sim.state``): ``tmap`` (n, ntx, nty) int32, ``trut`` and ``tpmax`` (n, capacity, 32, 32)
    float32, ``tcount`` (n,) int64; the slots' shared old-rut tiles (``sim.TerrainBank``): ``btmap`` (k, ntx,
    nty) int32 into ``btrut`` / ``btshear`` (n_tiles, 32, 32) float32, read-only.  ``work`` (n, N_WORK) and
    ``backup`` (n, N_STATE): scratch per vehicle; ``opts`` (N_OPTS,) the simulator options.
    Status bits in ``out[:, status]`` are sticky until the caller clears them.
    """
    n = state.shape[0]
    for e in numba.prange(n):
        k = slot[e]
        vehicle_substeps(params[e], state[e], cmd[e], dt, n_sub, elev[k], soil_index[k], soil_scale[k],
                         soil_table[k], gv[k], tmap[e], trut[e], tpmax[e], tcount[e:e + 1], btmap[k], btrut, btshear,
                         out[e], span_tol, span_iter, work[e], backup[e], opts)
    return _pool_summary(tcount, out)


@njit
def step_serial(params, state, cmd, dt, n_sub, elev, soil_index, soil_scale, soil_table, gv, slot, tmap, trut,
                tpmax, tcount, btmap, btrut, btshear, out, span_tol, span_iter, work, backup, opts):
    """The same as ``step_batch`` on one thread (a batch of one pays no thread-pool overhead)."""
    n = state.shape[0]
    for e in range(n):
        k = slot[e]
        vehicle_substeps(params[e], state[e], cmd[e], dt, n_sub, elev[k], soil_index[k], soil_scale[k],
                         soil_table[k], gv[k], tmap[e], trut[e], tpmax[e], tcount[e:e + 1], btmap[k], btrut, btshear,
                         out[e], span_tol, span_iter, work[e], backup[e], opts)
    return _pool_summary(tcount, out)
