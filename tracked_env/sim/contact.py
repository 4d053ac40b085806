"""Soil / pad contact phase: terrain and soil at every track node, the pressure-bearing part of each node's
track, and the node forces (Bekker normal pressure, Janosi-Hanamoto shear from the transported shear
displacement) with the multi-pass update where the soil yields.

Per side the nodes are those of ``tracked_env.sim.track`` (rows ``layout.NODE``, columns front to rear).
Normal pressure at a node is Bekker's virgin curve ``k_eq delta^n`` or the stiff reload line on the
vehicle's own multi-pass state (``soil.soil_pressure``), plus soil damping on the belt's own sinkage rate,
ramped in over the first kPa (``soil.contact_pressure``: continuous in the sinkage, and kept out of the
multi-pass update); shear stress follows Janosi and
Hanamoto with the shear displacement ``j`` transported along the belt (Wong: j accumulates from the first
contact to the rear).
"""
import math

from tracked_env.jit import njit, njit_inline
from tracked_env.sim.hull_frame import add_hull_force, to_world
from tracked_env.sim.layout import (LAST_VERTEX, NO_RECORD, NR, N_FRONT, N_NODES, N_SEG, N_WHEELS, OT, ST, STATUS_OFF_MAP,
                                    STATUS_STATE_FULL, W)
from tracked_env.sim.soil import (bilinear, bilinear_grad, grid_cell, janosi_hanamoto, memory_cell, nearest_node,
                                  contact_pressure, plastic_sinkage, reload_stiffness, repeated_shear, soil_row)
from tracked_env.sim.state import rut_bilinear, shear_nearest, tile_write_max

V_EXIT = 0.05     # [m/s] below this hull speed over the ground no soil leaves the track (no shear-memory write)



@njit_inline
def write_rut(tmap, trut, tpmax, tcount, gv, x, y, eyx, eyy, half_width, delta, p):
    """Multi-pass update across the track width at the world point (x, y) [m] with the hull's lateral unit
    vector (eyx, eyy), at the memory grid's nodes (``gv[5:8]``) nearest the points one memory cell apart:
    the rut deepens to delta [m] (never rises), the residual shear displacement (the second pool,
    ``tpmax``) to p [m] (never falls; 0 leaves it).  False when the state pool is full (the write is
    dropped)."""
    cell = gv[5]
    nx = int(gv[6])
    ny = int(gv[7])
    nb = int(half_width / cell)
    ok = True
    for m in range(-nb, nb + 1):
        xx = x + m * cell * eyx
        yy = y + m * cell * eyy
        ii = int(math.floor((xx - gv[0]) / cell + 0.5))
        jj = int(math.floor((yy - gv[1]) / cell + 0.5))
        if ii >= 0 and ii < nx and jj >= 0 and jj < ny:
            if not tile_write_max(tmap, trut, tpmax, tcount, ii, jj, delta, p):
                ok = False
    return ok


@njit_inline
def write_trace(tmap, trut, tpmax, tcount, gv, x, y, dx, dy, eyx, eyy, half_width, z0, z1):
    """Multi-pass update along the path a yielding node took over the substep: it moved by (dx, dy) [m] over
    the ground (world, horizontal: its own ground velocity times dt, so in a turn the outer track's nodes
    travel further than the inner's, and a node at the end of the track moves sideways) to the world point
    (x, y), its plastic sinkage rising from z0 to z1 [m].  Every memory-grid node the path passes (across
    the track width: lines half a memory cell apart along the hull's lateral unit vector (eyx, eyy), each
    sampled every half cell, a sample's nearest node: whatever the heading, a line crosses every node's
    cell within a quarter cell of its centre, over more than half a cell, so no memory node inside the band
    this node's lines sweep is missed; soil no writing node passes over is another matter, see
    ``node_forces``) whose projection on the path lies in (0, 1] of it
    takes the sinkage the node had there, z0 + s (z1 - z0), with max semantics: the rut a memory node keeps
    is the node's at the memory node, not the largest of the samples written into its cell (a bias that
    would grow with the samples per cell, the smaller v dt).  At rest (a path below a thousandth of a cell)
    the point write ``write_rut``.  False when the state pool is full."""
    cell = gv[5]
    ll = dx * dx + dy * dy
    if ll < 1e-6 * cell * cell:
        return write_rut(tmap, trut, tpmax, tcount, gv, x, y, eyx, eyy, half_width, z1, 0.0)
    nx = int(gv[6])
    ny = int(gv[7])
    hc = 0.5 * cell
    nb = int(half_width / hc)
    ns = int(math.sqrt(ll) / hc) + 2
    ok = True
    for m in range(-nb, nb + 1):
        ox = x - dx + m * hc * eyx
        oy = y - dy + m * hc * eyy
        li = -1
        lj = -1
        for q in range(ns + 1):
            f = q / ns
            ii = int(math.floor((ox + f * dx - gv[0]) / cell + 0.5))
            jj = int(math.floor((oy + f * dy - gv[1]) / cell + 0.5))
            if ii == li and jj == lj:
                continue
            li = ii
            lj = jj
            if ii < 0 or ii >= nx or jj < 0 or jj >= ny:
                continue
            sf = ((gv[0] + ii * cell - ox) * dx + (gv[1] + jj * cell - oy) * dy) / ll
            if sf <= 0.0 or sf > 1.0:
                continue
            if not tile_write_max(tmap, trut, tpmax, tcount, ii, jj, z0 + sf * (z1 - z0), 0.0):
                ok = False
    return ok


@njit_inline
def ground_velocity(R, vel, om, x, ys, z):
    """Horizontal world velocity [m/s] of the hull-fixed point (x, ys, z) (body) over the ground:
    vel + R (om x r), ``om`` the body angular velocity (yaw turns the two tracks' nodes at different speeds
    and moves the ends of a track sideways; pitch moves the nodes below the CG fore and aft)."""
    wx = om[1] * z - om[2] * ys
    wy = om[2] * x - om[0] * z
    wz = om[0] * ys - om[1] * x
    return (vel[0] + R[0, 0] * wx + R[0, 1] * wy + R[0, 2] * wz,
            vel[1] + R[1, 0] * wx + R[1, 1] * wy + R[1, 2] * wz)


@njit_inline
def _off_map_node(nodes, nidx):
    nodes[NR.soil, nidx] = -1.0
    nodes[NR.delta, nidx] = -1.0
    nodes[NR.ddu, nidx] = -1.0
    nodes[NR.p, nidx] = 0.0
    nodes[NR.ps, nidx] = 0.0
    nodes[NR.pl, nidx] = 0.0
    nodes[NR.ps_prev, nidx] = 0.0
    nodes[NR.yld, nidx] = 0.0
    nodes[NR.rut, nidx] = 0.0
    nodes[NR.rut_cr, nidx] = 0.0
    nodes[NR.n_exp, nidx] = 1.0
    nodes[NR.k_eq, nidx] = 0.0
    nodes[NR.k_u, nidx] = 1.0
    nodes[NR.k_u0, nidx] = 1.0
    nodes[NR.a_u, nidx] = 0.0
    nodes[NR.j_rep, nidx] = 0.0
    nodes[NR.rigid, nidx] = 1.0
    nodes[NR.damp, nidx] = 0.0
    nodes[NR.coh, nidx] = 0.0
    nodes[NR.tan_phi, nidx] = 0.0
    nodes[NR.k_shear, nidx] = 1.0


@njit
def node_soil(R, pos, st, s, ys, b, dt, nodes, wk, elev, soil_index, soil_scale, soil_table, gv, tmap, trut,
              bmap, brut, lut=False):
    """Terrain and soil under every node of side ``s`` at the node positions of ``nodes`` (hull x, z rows).

    ``R`` (3, 3) body->world, ``pos`` (3,) CG [m]; ``ys`` the side's y [m]; ``b`` track width [m]; the terrain
    slot's ``elev`` (nx, ny) [m], ``soil_index`` (nx, ny), ``soil_scale`` (nx, ny), ``soil_table`` (n_soils,
    N_SOIL_COLS), grid vector ``gv`` (5,); the vehicle's multi-pass tiles ``tmap``, ``trut`` over the slot's
    shared old-rut tiles ``bmap``, ``brut`` (``state.rut_bilinear``: the larger of the two).  Writes the soil
    rows of ``nodes`` (soil, delta, rut, Bekker and shear constants, Wong's reload stiffness k_u of the rut
    (``soil.reload_stiffness``; a node above its rut, without pressure now, takes the line's k_0 + A_u rut:
    one power less, 2 % softer should the span solve push it into the rut) with its k_0 and A_u, the
    repetitive-shear ratio, rigid normal, ddu for span interiors, ps_prev carried with the belt) and the
    pressures ``p`` (with damping) and ``ps``
    (elastic-plastic) at the current sinkage.  ``wk[v_belt]`` must hold the belt speeds; ``st[ps_prev]`` the
    previous substep's pressures.  ``lut``: Bekker's powers from the lookup table (``sim.lut``).  Returns the
    status bits (off the map).
    """
    status = 0
    vb = wk[W.v_belt + s]
    # the hull's heading and lateral axis over the ground: the soil moves under the hull-fixed nodes at each
    # node's own ground velocity, along the chain by its heading component, sideways by the lateral one
    hxx = R[0, 0]
    hyy = R[1, 0]
    hn = math.sqrt(hxx * hxx + hyy * hyy)
    if hn > 1e-12:
        hxx /= hn
        hyy /= hn
    vel = st[ST.vel:ST.vel + 3]
    om = st[ST.omega:ST.omega + 3]
    cbase = ST.rut_carry + s * N_NODES
    for nidx in range(N_NODES):
        wx, wy, wz = to_world(R, pos, nodes[NR.x, nidx], ys, nodes[NR.z, nidx])
        gi, gj, tx, ty = grid_cell(gv, wx, wy)
        if gi < 0:
            status |= STATUS_OFF_MAP
            _off_map_node(nodes, nidx)
            continue
        h = bilinear(elev, gi, gj, tx, ty)
        ni, nj = nearest_node(gi, gj, tx, ty)
        sk = soil_index[ni, nj]
        n_, keq_, ku_, rig_, c_, tp_, K_, dm_, au_, jr_ = soil_row(soil_table, sk, b)
        if not rig_:
            keq_ *= soil_scale[ni, nj]     # per-node scatter of the Bekker moduli
        d = h - wz
        # the rut under the node.  The grid holds every pass (read bilinearly, as the surface; above the
        # original surface a node cannot touch the soil, ruts only lower it: no lookup).  Each node also
        # carries a record of the soil under it, moved with the ground like ``ps_prev``: upwind between the
        # node and the one ahead of it over the ground by the node's own ground speed along the heading (in a
        # turn the outer track's faster than the inner's, whose nodes can move backwards), and towards the
        # grid's value by its sideways ground displacement over the track's half width (in a pivot turn the
        # ends of the track leave their own rut this way).  A record is kept only below the original surface
        # on soil (``node_forces``; elsewhere NO_RECORD), so where the node and its upwind neighbour both
        # have one the soil has been under this track since it came into it, and the record is its whole
        # state, every pass included (it took the grid's value there): the grid is not read (but for the
        # sideways relaxation above, which only acts while the node moves sideways).  The grid gives
        # back only a blend of the node's rut with its neighbours' (written at the nearest memory node; at
        # rest a comb), which would reload the node on a rut not its own, let it creep by an amount that
        # depends on dt and the grid, and ratchet the records up.  Where the soil enters the track, the
        # larger of the two.  At rest the node sits on exactly its own rut
        g = 0.0
        if not rig_ and d > 0.0:
            mi, mj, mtx, mty = memory_cell(gv, wx, wy)
            if mi >= 0:
                g = rut_bilinear(tmap, trut, bmap, brut, mi, mj, mtx, mty)
        cr = 0.0
        held = False
        if not rig_:
            gvx, gvy = ground_velocity(R, vel, om, nodes[NR.x, nidx], ys, nodes[NR.z, nidx])
            u = gvx * hxx + gvy * hyy
            cr = st[cbase + nidx]
            held = cr >= 0.0
            if cr < 0.0:
                cr = 0.0
            up = nidx - 1 if u >= 0.0 else nidx + 1
            if 0 <= up < N_NODES:
                ex = nodes[NR.x, nidx] - nodes[NR.x, up]
                f = abs(u) * dt / abs(ex) if abs(ex) > 1e-12 else 1.0
                if f > 1.0:
                    f = 1.0
                cu = st[cbase + up]
                if f > 0.0 and cu < 0.0:
                    held = False
                cr += f * ((cu if cu > 0.0 else 0.0) - cr)
            else:
                # upwind of the chain's end node: soil no node of this track touched (what earlier passes left
                # is in the grid), over the spacing to its neighbour on the other side
                dn = nidx + 1 if up < 0 else nidx - 1
                ex = abs(nodes[NR.x, nidx] - nodes[NR.x, dn])
                f = abs(u) * dt / ex if ex > 1e-12 else 1.0
                cr -= (f if f < 1.0 else 1.0) * cr
                if f > 0.0:
                    held = False
            fl = abs(gvy * hxx - gvx * hyy) * dt / (0.5 * b)
            cr += (fl if fl < 1.0 else 1.0) * (g - cr)
        nodes[NR.rut_cr, nidx] = cr
        rr = 0.0
        if not rig_ and d > 0.0:
            rr = g if (g > cr and not held) else cr
        nodes[NR.soil, nidx] = sk
        nodes[NR.delta, nidx] = d
        nodes[NR.rut, nidx] = rr
        nodes[NR.n_exp, nidx] = n_
        nodes[NR.k_eq, nidx] = keq_
        # a pad's reload line is its penalty; on soil Wong's k_0 + A_u z_u with z_u from the rut
        # (above the rut, no pressure now: the line's stiffness at the rut's depth, without the elastic part)
        if rig_:
            ku_n = keq_
        elif d > rr:
            ku_n = reload_stiffness(rr, n_, keq_, ku_, au_, lut)
        else:
            ku_n = ku_ + au_ * rr
        nodes[NR.k_u, nidx] = ku_n
        nodes[NR.k_u0, nidx] = ku_n if rig_ else ku_
        nodes[NR.a_u, nidx] = 0.0 if rig_ else au_
        nodes[NR.j_rep, nidx] = 0.0 if rig_ else jr_
        nodes[NR.rigid, nidx] = 1.0 if rig_ else 0.0
        nodes[NR.damp, nidx] = dm_
        nodes[NR.coh, nidx] = c_
        nodes[NR.tan_phi, nidx] = tp_
        nodes[NR.k_shear, nidx] = K_
        interior = N_SEG < nidx < LAST_VERTEX and (nidx % N_SEG) != 0
        if rig_ or interior:
            gx, gy = bilinear_grad(elev, gi, gj, tx, ty, gv[2])
        if rig_:
            gn = math.sqrt(gx * gx + gy * gy + 1.0)
            nodes[NR.gnx, nidx] = -gx / gn
            nodes[NR.gny, nidx] = -gy / gn
            nodes[NR.gnz, nidx] = 1.0 / gn
        if interior:
            k = (nidx - N_SEG) // N_SEG
            mwx = R[0, 0] * wk[W.mx + k] + R[0, 2] * wk[W.mz + k]
            mwy = R[1, 0] * wk[W.mx + k] + R[1, 2] * wk[W.mz + k]
            mwz = R[2, 0] * wk[W.mx + k] + R[2, 2] * wk[W.mz + k]
            nodes[NR.ddu, nidx] = gx * mwx + gy * mwy - mwz
        # the damping needs the elastic-plastic pressure the same piece of belt had a step before: the belt
        # moves along the track at v_belt relative to the hull-fixed nodes, so that is the previous substep's
        # pressure carried downstream by v_belt dt (upwind interpolation).  At zero slip the belt rests on the
        # ground: crossing a rut edge, a soil boundary or a slope moves the nodes, not the belt, and costs no
        # damping (a hull-fixed rate would see v dh/dx, or a pressure jump over one step)
        up = nidx - 1 if vb >= 0.0 else nidx + 1
        pp = st[ST.ps_prev + s * N_NODES + nidx]
        if 0 <= up < N_NODES:
            ex = nodes[NR.x, nidx] - nodes[NR.x, up]
            ez = nodes[NR.z, nidx] - nodes[NR.z, up]
            el = math.sqrt(ex * ex + ez * ez)
            f = abs(vb) * dt / el if el > 1e-12 else 1.0
            if f > 1.0:
                f = 1.0
            pp += f * (st[ST.ps_prev + s * N_NODES + up] - pp)
        nodes[NR.ps_prev, nidx] = pp
        p, _dpd, ps, yl = contact_pressure(d, rr, n_, keq_, ku_n, rig_, dm_, pp, 1.0 / dt, lut)
        nodes[NR.p, nidx] = p
        nodes[NR.ps, nidx] = ps
        nodes[NR.pl, nidx] = ps
        nodes[NR.yld, nidx] = 1.0 if yl else 0.0
    return status


@njit
def bearing_fractions(nodes, vfw, beta, shoe_half):
    """Which part of each node's track carries pressure: ``w_front``, ``w_rear`` rows of ``nodes``.

    In motion the soil just behind a node (downstream) was compacted to that node's depth less the elastic
    p/k_u; where the track rises downstream it unloads along the stiff reload line, so only the first p/k_u
    of rise carries pressure.  w = mean pressure of that half / node pressure.  Under a road wheel the first
    ``shoe_half`` [m] downstream is its flat shoe, at the vertex's depth: that part keeps the pressure.  At
    rest (``beta`` = 0, the blend by forward speed ``vfw`` [m/s]) both halves carry the node's pressure.
    """
    for nidx in range(N_NODES):
        nodes[NR.w_front, nidx] = 1.0
        nodes[NR.w_rear, nidx] = 1.0
        p = nodes[NR.ps, nidx]
        if p <= 0.0 or nodes[NR.rigid, nidx] > 0.5 or beta <= 0.0:
            continue
        if vfw >= 0.0:
            if nidx == N_NODES - 1:
                continue
            D = 0.5 * (nodes[NR.delta, nidx] - nodes[NR.delta, nidx + 1])
        else:
            if nidx == 0:
                continue
            D = 0.5 * (nodes[NR.delta, nidx] - nodes[NR.delta, nidx - 1])
        if D <= 0.0:
            continue
        e = p / nodes[NR.k_u, nidx]
        wm = 1.0 - D / (2.0 * e) if D <= e else e / (2.0 * D)
        w = (1.0 - beta) + beta * wm
        if N_SEG <= nidx <= LAST_VERTEX and nidx % N_SEG == 0:
            # downstream by the hull's motion over the ground (vfw), like the unloading itself; the belt's
            # direction (v_belt) can differ in a pivot turn or at high slip
            h = nodes[NR.hr, nidx] if vfw >= 0.0 else nodes[NR.hf, nidx]
            flat = shoe_half if shoe_half < h else h
            if h > 0.0:
                w = (flat + (h - flat) * w) / h
        if vfw >= 0.0:
            nodes[NR.w_rear, nidx] = w
        else:
            nodes[NR.w_front, nidx] = w


@njit_inline
def _bearing_normal(nodes, nidx):
    """Hull x-z normal of node ``nidx`` weighted by its pressure-bearing half lengths: (fX, fZ) [m], and the
    bearing lengths ahead and behind (lf, lr) [m] and the neighbour indices (ia, ib)."""
    ia = nidx - 1 if nidx > 0 else 0
    ib = nidx + 1 if nidx < N_NODES - 1 else N_NODES - 1
    lf = nodes[NR.w_front, nidx] * nodes[NR.hf, nidx]
    lr = nodes[NR.w_rear, nidx] * nodes[NR.hr, nidx]
    fX = 0.0
    fZ = 0.0
    if ia < nidx:
        sX = nodes[NR.x, nidx] - nodes[NR.x, ia]
        sZ = nodes[NR.z, nidx] - nodes[NR.z, ia]
        sl = math.sqrt(sX * sX + sZ * sZ)
        fX += lf * sZ / sl
        fZ += -lf * sX / sl
    if ib > nidx:
        sX = nodes[NR.x, ib] - nodes[NR.x, nidx]
        sZ = nodes[NR.z, ib] - nodes[NR.z, nidx]
        sl = math.sqrt(sX * sX + sZ * sZ)
        fX += lr * sZ / sl
        fZ += -lr * sX / sl
    if fZ < 0.0:
        fX = -fX
        fZ = -fZ
    return fX, fZ, lf, lr, ia, ib


@njit_inline
def _transport_shear(st, jbase, nodes, nidx, order_fwd, vb, dt, sl_long, sl_lat):
    """Shear displacement at node ``nidx`` [m]: implicit upwind transport along the belt, dj/dt + v_b dj/ds
    = slip, written to ``st[j]``; returns (j along the track, j lateral)."""
    up = nidx - 1 if order_fwd else nidx + 1
    j0 = st[jbase + 2 * nidx]
    j1 = st[jbase + 2 * nidx + 1]
    if 0 <= up < N_NODES:
        jl_up = st[jbase + 2 * up]
        jt_up = st[jbase + 2 * up + 1]
        # the spacing of the two nodes (not their bearing halves: under a wheel's shoe a node bears nothing)
        ex = nodes[NR.x, nidx] - nodes[NR.x, up]
        ez = nodes[NR.z, nidx] - nodes[NR.z, up]
        dsu = math.sqrt(ex * ex + ez * ez)
    else:
        jl_up = 0.0
        jt_up = 0.0
        dsu = 0.0
    cfl = abs(vb) * dt / dsu if dsu > 1e-9 else 0.0
    j0 = (j0 + dt * sl_long + cfl * jl_up) / (1.0 + cfl)
    j1 = (j1 + dt * sl_lat + cfl * jt_up) / (1.0 + cfl)
    st[jbase + 2 * nidx] = j0
    st[jbase + 2 * nidx + 1] = j1
    return j0, j1


@njit_inline
def _distribute_normal(wk, R, base, nidx, Sx, Sz, ys, fnx, fny, fnz):
    """Pass a node's normal force (world) [N] to the wheels and the hull.  Returns True for a catenary
    interior node, whose normal force goes to the hull at the node itself with its shear (the tension carries
    it into the wheels; what the iterated line does not balance stays on the hull)."""
    if nidx % N_SEG == 0 and nidx >= N_SEG:
        w = nidx // N_SEG - 1
        wk[W.Fw + 3 * (base + w)] += fnx
        wk[W.Fw + 3 * (base + w) + 1] += fny
        wk[W.Fw + 3 * (base + w) + 2] += fnz
    elif nidx > LAST_VERTEX:
        # on the rear wheel's wrap: the pressure passes through the wheel's axle
        wk[W.Fw + 3 * (base + N_WHEELS - 1)] += fnx
        wk[W.Fw + 3 * (base + N_WHEELS - 1) + 1] += fny
        wk[W.Fw + 3 * (base + N_WHEELS - 1) + 2] += fnz
    elif nidx < N_FRONT - 1:
        # straight front run: lever rule between the sprocket (hull) and the first wheel
        f = nidx / N_SEG
        wk[W.Fw + 3 * base] += f * fnx
        wk[W.Fw + 3 * base + 1] += f * fny
        wk[W.Fw + 3 * base + 2] += f * fnz
        add_hull_force(wk, R, Sx, ys, Sz, (1.0 - f) * fnx, (1.0 - f) * fny, (1.0 - f) * fnz)
    else:
        return True
    return False


@njit
def node_forces(R, pos, vel, om, st, s, ys, b, dt, hx, hy, eyhx, eyhy, Sx, Sz, nodes, wk, gv, tmap, trut, tpmax,
                tcount, bmap, bshear, out, tight, lut=False):
    """Forces of the soil on side ``s`` at every node, and the multi-pass update.

    Walks the nodes in the belt's direction of travel (the shear displacement ``st[j]`` accumulates from the
    first contact to the rear, through unloaded gaps between the wheels).  At a node carrying pressure p
    [Pa]: where the soil yields, the plastic sinkage (total less the elastic p / k_u of Wong's line through
    the new largest sinkage, ``soil.plastic_sinkage``) goes into the multi-pass tiles across the track width
    along the node's path over the ground (``write_trace``; standing, over its own length of track); the
    rut's exit node (the last loaded soil node downstream of the ground's flow along the track) and, turning,
    every loaded soil node moving sideways faster than ``V_EXIT`` write their record the same way.  Each
    node's record for the next substep (``st[rut_carry]``, read by ``node_soil``) is its rut, raised by the
    plastic sinkage, below the original surface on soil, and ``NO_RECORD`` elsewhere;
    Janosi-Hanamoto shear from the transported j, plus the shear displacement the passes before left in the
    soil under the node (``soil.repeated_shear``, the second tile pool ``tpmax`` over the slot's shared
    ``bshear`` (map ``bmap``) read at the nearest grid node, ``state.shear_nearest``), acts on the hull
    at the node and along the belt (``belt_force``); the normal force goes to the wheels and the hull
    (``_distribute_normal``).  ``R`` (3, 3), ``pos``, ``vel`` (world) and ``om`` (body) of the hull; ``ys``
    side y, ``b`` width [m]; (hx, hy) heading and (eyhx, eyhy) lateral unit vectors (world, horizontal);
    (Sx, Sz) sprocket bottom [m].  Accumulates ``thrust``, ``normal_drag``, ``ground_force`` into ``out`` and
    the contact sums into ``wk``.  ``lut``: Janosi-Hanamoto's exp(-j/K) from the lookup table (``sim.lut``).
    Returns the status bits (pool full).
    """
    base = s * N_WHEELS
    status = 0
    jbase = ST.j + s * N_NODES * 2
    order_fwd = wk[W.v_belt + s] >= 0.0
    vb = wk[W.v_belt + s]
    engaged = False
    # repetitive shear: the soil keeps this pass's shear displacement where it leaves the track, written two
    # cells behind the last loaded node in the hull's direction of travel over the ground while the hull
    # moves (|v| > V_EXIT) and that node is at the track's end (the rear wheel or its wrap; reversing: the
    # first wheel or the front run): never under the track, so the nodes read what passes before left (the
    # belt's j carries this pass's)
    vfw = vel[0] * hx + vel[1] * hy
    n_exit = -1
    if vfw > V_EXIT or vfw < -V_EXIT:
        for k in range(N_NODES):
            c = N_NODES - 1 - k if vfw >= 0.0 else k
            if nodes[NR.p, c] > 0.0 and nodes[NR.soil, c] >= 0.0:
                n_exit = c
                break
        if (vfw >= 0.0 and n_exit < LAST_VERTEX) or (vfw < 0.0 and n_exit > N_SEG):
            n_exit = -1
    d_exit = -2.0 * gv[2] if vfw >= 0.0 else 2.0 * gv[2]
    # the rut the soil keeps where it leaves the track: the last loaded node on soil downstream of the
    # ground's flow along this track (the ground speed at the side's centre line below the CG), while it
    # moves, writes its record along its path.  Under the track only yielding nodes write; a stretch of soil
    # that no node compacted while yielding over it (a bounce, a node reloading on its own record) would be
    # a hole in the grid, which a later pass would read as virgin soil
    gcx, gcy = ground_velocity(R, vel, om, 0.0, ys, 0.0)
    u_side = gcx * hx + gcy * hy
    n_rx = -1
    if abs(u_side) * dt > 1e-3 * gv[5]:
        for k in range(N_NODES):
            c = N_NODES - 1 - k if u_side >= 0.0 else k
            if nodes[NR.p, c] > 0.0 and nodes[NR.soil, c] >= 0.0 and nodes[NR.rigid, c] < 0.5:
                n_rx = c
                break
    for step_i in range(N_NODES):
        nidx = step_i if order_fwd else N_NODES - 1 - step_i
        st[ST.ps_prev + s * N_NODES + nidx] = nodes[NR.ps, nidx]
        # the rut under the node for the next substep's carry (the plastic sinkage below raises it); the last
        # substep's record starts the path the multi-pass write interpolates along
        cidx = ST.rut_carry + s * N_NODES + nidx
        z_prev = st[cidx]
        if nodes[NR.soil, nidx] >= 0.0 and nodes[NR.rigid, nidx] < 0.5 and nodes[NR.delta, nidx] > 0.0:
            st[cidx] = nodes[NR.rut, nidx] if nodes[NR.rut, nidx] > nodes[NR.rut_cr, nidx] else nodes[NR.rut_cr, nidx]
        else:
            # above the original surface, on pavement or off the map: the soil under the node is not known
            # to the record (the grid's ruts are read where it comes below the surface)
            st[cidx] = NO_RECORD
        if N_SEG <= nidx <= LAST_VERTEX and nodes[NR.soil, nidx] >= 0.0:
            # mean sinkage over the bottom run, first to last road wheel vertex (Bekker's plate length): the
            # sinkage below the original surface (0 where the track is above it) over every node's length,
            # so the mean does not depend on how many nodes carry pressure
            seg = (nodes[NR.hf, nidx] if nidx > N_SEG else 0.0) + (nodes[NR.hr, nidx] if nidx < LAST_VERTEX else 0.0)
            dpos = nodes[NR.delta, nidx] if nodes[NR.delta, nidx] > 0.0 else 0.0
            wk[W.sink_tot + s] += dpos * seg
            wk[W.sink_w + s] += seg
        p = nodes[NR.p, nidx]
        if nodes[NR.soil, nidx] < 0.0 or (p <= 0.0 and not engaged):
            # ahead of the first contact (or off the map) the belt carries no shear displacement
            st[jbase + 2 * nidx] = 0.0
            st[jbase + 2 * nidx + 1] = 0.0
            continue
        engaged = True
        rig_ = nodes[NR.rigid, nidx] > 0.5
        fX, fZ, lf, lr, ia, ib = _bearing_normal(nodes, nidx)
        area = b * (lf + lr)
        # belt tangent at the node (front -> rear)
        tX = nodes[NR.x, ib] - nodes[NR.x, ia]
        tZ = nodes[NR.z, ib] - nodes[NR.z, ia]
        tl = math.sqrt(tX * tX + tZ * tZ)
        tX /= tl
        tZ /= tl
        twx = R[0, 0] * tX + R[0, 2] * tZ
        twy = R[1, 0] * tX + R[1, 2] * tZ
        twz = R[2, 0] * tX + R[2, 2] * tZ
        if p > 0.0:
            # multi-pass: plastic sinkage = total less the elastic part of Wong's unloading line through the
            # new largest sinkage, k_u = k_0 + A_u delta; the surface is the plastic rut (no spring-back
            # of the surface: the elastic p/k_u, 1-3 mm here, recovers under the track only)
            yielding = nodes[NR.yld, nidx] > 0.5
            on_soil = nodes[NR.rigid, nidx] < 0.5
            if yielding or on_soil:
                # the node's world point and its own velocity over the ground (both writes below)
                wx, wy, _ = to_world(R, pos, nodes[NR.x, nidx], ys, nodes[NR.z, nidx])
                gvx, gvy = ground_velocity(R, vel, om, nodes[NR.x, nidx], ys, nodes[NR.z, nidx])
            if yielding:
                # the elastic-plastic pressure only: damping is a rate effect, not compaction
                ps = nodes[NR.ps, nidx]
                zp = plastic_sinkage(nodes[NR.delta, nidx], ps, nodes[NR.k_u, nidx], nodes[NR.k_u0, nidx],
                                     nodes[NR.a_u, nidx])
                cidx = ST.rut_carry + s * N_NODES + nidx
                if zp > st[cidx]:
                    st[cidx] = zp
                # along the node's path over the ground in the substep (its own ground velocity), from its
                # last record (none: the path starts at its sinkage now) to its plastic sinkage now.  At rest
                # over the node's own length of track (half way to each neighbour, along the heading): the
                # standing track's rut is then whole in the grid, not a comb of its nodes' points
                z0 = z_prev if z_prev > 0.0 else zp
                dx = gvx * dt
                dy = gvy * dt
                if dx * dx + dy * dy < 1e-6 * gv[5] * gv[5]:
                    ha = nodes[NR.hf, nidx]
                    hb = nodes[NR.hr, nidx]
                    ok = write_trace(tmap, trut, tpmax, tcount, gv, wx + ha * hx, wy + ha * hy, (ha + hb) * hx,
                                     (ha + hb) * hy, eyhx, eyhy, 0.5 * b, zp, zp)
                else:
                    ok = write_trace(tmap, trut, tpmax, tcount, gv, wx, wy, dx, dy, eyhx, eyhy, 0.5 * b, z0, zp)
                if not ok:
                    status |= STATUS_STATE_FULL
            if on_soil:
                # the record written along the node's path where the soil leaves the track (the exit node) and,
                # turning, under every loaded node that moves sideways over the ground: soil carried sideways
                # past the width the yielding nodes wrote can sit under nodes that stand on its record and
                # never yield (a hole in the grid, read by a later pass as virgin soil)
                side = gvy * hx - gvx * hy
                if nidx == n_rx or ((side > V_EXIT or side < -V_EXIT) and not yielding):
                    cidx = ST.rut_carry + s * N_NODES + nidx
                    rec = st[cidx]
                    if not write_trace(tmap, trut, tpmax, tcount, gv, wx, wy, gvx * dt, gvy * dt, eyhx, eyhy,
                                       0.5 * b, z_prev if z_prev > 0.0 else rec, rec):
                        status |= STATUS_STATE_FULL
            w_len = lf + lr
            wk[W.wsum + s] += w_len
            if nodes[NR.delta, nidx] > wk[W.sink_max + s]:
                wk[W.sink_max + s] = nodes[NR.delta, nidx]
        # slip velocity of the belt at the node: hull point velocity + belt speed along the tangent
        rx = nodes[NR.x, nidx]
        rz = nodes[NR.z, nidx]
        vbx = om[1] * rz - om[2] * ys
        vby = om[2] * rx - om[0] * rz
        vbz = om[0] * ys - om[1] * rx
        vpx = vel[0] + R[0, 0] * vbx + R[0, 1] * vby + R[0, 2] * vbz + vb * twx
        vpy = vel[1] + R[1, 0] * vbx + R[1, 1] * vby + R[1, 2] * vbz + vb * twy
        vpz = vel[2] + R[2, 0] * vbx + R[2, 1] * vby + R[2, 2] * vbz + vb * twz
        sl_long = vpx * twx + vpy * twy + vpz * twz
        sl_lat = vpx * R[0, 1] + vpy * R[1, 1] + vpz * R[2, 1]
        j0, j1 = _transport_shear(st, jbase, nodes, nidx, order_fwd, vb, dt, sl_long, sl_lat)
        if p <= 0.0:
            continue
        jm = math.sqrt(j0 * j0 + j1 * j1)
        fsx = 0.0
        fsy = 0.0
        fsz = 0.0
        if jm > 1e-12:
            # the soil element's shear displacement: the belt's since it touched it plus what the passes before
            # left (regained over a ramp), in the belt's direction
            je = jm
            if nodes[NR.j_rep, nidx] > 0.0:
                wx, wy, _ = to_world(R, pos, rx, ys, rz)
                je = repeated_shear(jm, shear_nearest(tmap, tpmax, bmap, bshear, gv, wx, wy), nodes[NR.j_rep, nidx])
                if nidx == n_exit:
                    if not write_rut(tmap, trut, tpmax, tcount, gv, wx + d_exit * hx, wy + d_exit * hy, eyhx,
                                     eyhy, 0.5 * b, 0.0, je):
                        status |= STATUS_STATE_FULL
            tau = janosi_hanamoto(p, je, nodes[NR.coh, nidx], nodes[NR.tan_phi, nidx], nodes[NR.k_shear, nidx],
                                  lut)
            fl = -tau * area * j0 / jm
            ft = -tau * area * j1 / jm
            flx = fl * twx
            fly = fl * twy
            flz = fl * twz
            fsx = ft * R[0, 1]
            fsy = ft * R[1, 1]
            fsz = ft * R[2, 1]
            nodes[NR.fl, nidx] = fl
            wk[W.belt_force + s] += fl
            out[OT.thrust + s] += (flx + fsx) * hx + (fly + fsy) * hy
            out[OT.ground_force] += flx + fsx
            out[OT.ground_force + 1] += fly + fsy
            out[OT.ground_force + 2] += flz + fsz
            # the shear along the belt goes into the track tension (``track.track_tension_forces``: the tight
            # side); at a wheel's vertex or wrap the belt balances it against the tension step, so the wheel
            # takes it with the normal force; a span interior node is the hull's (its tension pairs are)
            if tight < 0.5:
                # no tight side: the whole shear acts on the hull at the node
                fnx_add = 0.0
                fny_add = 0.0
                fnz_add = 0.0
                fsx += flx
                fsy += fly
                fsz += flz
            elif nidx >= N_SEG and (nidx % N_SEG == 0 or nidx > LAST_VERTEX):
                fnx_add = flx
                fny_add = fly
                fnz_add = flz
            else:
                fnx_add = 0.0
                fny_add = 0.0
                fnz_add = 0.0
                if nidx > N_SEG:
                    fsx += flx
                    fsy += fly
                    fsz += flz
        else:
            fnx_add = 0.0
            fny_add = 0.0
            fnz_add = 0.0
        # normal force: on soil normal to the track (Bekker/Wong), on a rigid surface along its normal
        if rig_:
            pa = p * area
            fnx = pa * nodes[NR.gnx, nidx]
            fny = pa * nodes[NR.gny, nidx]
            fnz = pa * nodes[NR.gnz, nidx]
        else:
            fnx = p * b * (R[0, 0] * fX + R[0, 2] * fZ)
            fny = p * b * (R[1, 0] * fX + R[1, 2] * fZ)
            fnz = p * b * (R[2, 0] * fX + R[2, 2] * fZ)
        out[OT.normal_drag + s] -= fnx * hx + fny * hy
        out[OT.ground_force] += fnx
        out[OT.ground_force + 1] += fny
        out[OT.ground_force + 2] += fnz
        if _distribute_normal(wk, R, base, nidx, Sx, Sz, ys, fnx + fnx_add, fny + fny_add, fnz + fnz_add):
            fsx += fnx
            fsy += fny
            fsz += fnz
        # the lateral shear (and a span interior's force) goes to the hull at the node
        add_hull_force(wk, R, rx, ys, rz, fsx, fsy, fsz)
    return status


@njit
def contact_summary(s, wk, out):
    """Mean and largest sinkage and the contact length of side ``s`` into ``out``."""
    if wk[W.sink_w + s] > 0.0:
        out[OT.sinkage_mean + s] = wk[W.sink_tot + s] / wk[W.sink_w + s]
    out[OT.sinkage_max + s] = wk[W.sink_max + s]
    out[OT.contact_length + s] = wk[W.wsum + s]
