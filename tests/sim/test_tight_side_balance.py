"""The tight side's balances: the rotor's reaction, the shear counted once over contact and tension, the
front run's mean weighting, the recoil damper at small steps, the memories cleared by a placement."""
import numpy as np
import pytest

from terrains.soils import get_soil
from terrains.terrain import Terrain
from tracked_env.params import PA, VehicleParams, pack_vehicle
from tracked_env.sim import contact, driver, track
from tracked_env.sim import layout as L
from tracked_env.sim.layout import CM, N_CMD, N_NODES, N_OUT, N_STATE, N_WORK, NR, OT, ST, W
from tracked_env.sim.simulator import Simulator
from tracked_env.sim.state import no_shared_tiles

from tests.sim.test_contact_forces import _random_case


@pytest.mark.parametrize("mode", [0, 1, 2, 3])
def test_rotor_and_hull_together_take_exactly_the_belts_torque(mode):
    """The belt's torque on the rotor, r_s (T_front - T_top) = r_s belt_force, reaches the hull+rotor system
    through the tension at the sprocket centre; the drive torque and the internal loss c_track w are internal
    (motor and bearings sit on the hull): hull pitch torque + J dw/dt of the rotor = r_s belt_force."""
    rng = np.random.default_rng(77 + mode)
    for trial in range(50):
        vp = VehicleParams(track_internal_damping=float(rng.uniform(5.0, 50.0)), track_tight_side=1.0)
        prm = pack_vehicle(vp, 1e-3)
        st, cmd, wk, out = np.zeros(N_STATE), np.zeros(N_CMD), np.zeros(N_WORK), np.zeros(N_OUT)
        st[ST.sprocket_speed:ST.sprocket_speed + 2] = rng.uniform(-20, 70, 2)
        wk[W.belt_force:W.belt_force + 2] = rng.uniform(-2e4, 2e4, 2)
        cmd[CM.mode] = mode
        cmd[CM.speed] = rng.uniform(-3, 15)
        cmd[CM.sprocket] = st[ST.sprocket_speed]      # prescribed: held at its speed (no spin-up)
        driver.drive(prm, st, cmd, 1e-3, wk, out)
        rotor = 0.0 if mode == 2 else prm[PA.j_belt] * wk[W.wdot:W.wdot + 2].sum()
        want = prm[PA.sprocket_r] * wk[W.belt_force:W.belt_force + 2].sum()
        assert wk[W.Th + 1] + rotor == pytest.approx(want, abs=1e-9 * (abs(want) + 1e4))


def test_contact_and_tension_together_put_exactly_the_ground_force_on_the_bodies():
    """node_forces then track_tension_forces (as a substep): the force increments on the wheels and the hull
    sum to the ground force (shear counted once: vertex/wrap on the wheel, span interior on the hull, the
    front run through the tension)."""
    rng = np.random.default_rng(4242)
    vp = VehicleParams(track_tight_side=1.0)
    prm = pack_vehicle(vp)
    n_shear = 0
    for trial in range(40):
        a, _ = _random_case(rng)
        s = a["s"]
        wk, out, st = a["wk"].copy(), a["out"].copy(), a["st"].copy()
        nodes = a["nodes"].copy()
        contact.node_forces(a["R"], a["pos"], a["vel"], a["om"], st, s, a["ys"], a["b"], a["dt"], a["hx"], a["hy"],
                            a["eyhx"], a["eyhy"], a["Sx"], a["Sz"], nodes, wk, a["gv"], a["tmap"].copy(),
                            a["trut"].copy(), a["tpmax"].copy(), a["tcount"].copy(),
                            *no_shared_tiles(a["tmap"].shape)[::2], out, 1.0)
        n_shear += int(np.abs(nodes[NR.fl, 5:]).max() > 1.0 and np.abs(nodes[NR.fl, :5]).max() > 1.0)
        T = float(rng.uniform(0.0, 2e4))
        track.track_tension_forces(prm, st, s, T, np.ascontiguousarray(a["R"]), nodes, wk, out, a["Sx"], a["Sz"],
                                   nodes[NR.x, 5], nodes[NR.z, 5], a["ys"])
        fw = slice(W.Fw + 15 * s, W.Fw + 15 * (s + 1))
        got = (wk[fw] - a["wk"][fw]).reshape(5, 3).sum(axis=0) + wk[W.Fh:W.Fh + 3] - a["wk"][W.Fh:W.Fh + 3]
        g = slice(OT.ground_force, OT.ground_force + 3)
        want = out[g] - a["out"][g]
        scale = 1.0 + T + np.abs(a["wk"][fw]).max() + np.abs(want).max() + np.abs(nodes[NR.fl]).sum()
        assert np.allclose(got, want, rtol=0, atol=1e-10 * scale), (got, want)
    assert n_shear > 5


def test_a_shear_on_the_front_run_drops_its_tension_toward_the_sprocket_by_the_mean_weighting():
    """fl on the front run only: the front run's own segments differ, the rest share one tension, and the
    length-weighted mean (front run included) is T; a slack distribution is lifted to 0, never below."""
    vp = VehicleParams(track_tight_side=1.0)
    prm = pack_vehicle(vp)
    from tests import naive
    c0 = naive.static_wheel_centres(vp)
    st, wk, out = np.zeros(N_STATE), np.zeros(N_WORK), np.zeros(N_OUT)
    for s in range(2):
        wk[W.cx + 5 * s:W.cx + 5 * s + 5] = c0[:, 0]
        wk[W.cz + 5 * s:W.cz + 5 * s + 5] = c0[:, 1]
    nodes = np.zeros((L.N_NODE_ROWS, N_NODES))
    _, _, Sx, Sz, vx0, vz0 = track.track_nodes(prm, st, 0, wk, nodes, out, 0.0)
    X = np.stack([nodes[NR.x], nodes[NR.z]], 1)
    lf = np.hypot(*(X[5] - X[0]))
    lb = np.hypot(*np.diff(X[5:26], axis=0).T).sum()
    lt = np.hypot(vp.sprocket_x - c0[4, 0], vp.sprocket_z - c0[4, 1])
    for T, f in ((1e4, 2e3), (1e4, -2e3), (100.0, -2e3), (100.0, 2e3)):
        nodes[NR.fl] = 0.0
        nodes[NR.fl, 2] = f
        track.track_tension_forces(prm, st, 0, T, np.eye(3), nodes, wk, out, Sx, Sz, vx0, vz0, 0.8)
        t_spr, t_top = out[OT.tension_runs], out[OT.tension_runs + 1]
        assert t_spr - t_top == pytest.approx(f, abs=1e-9)
        # segments 0, 1 (ahead of node 2) carry t_top + f, the others t_top
        mean = (t_top * (lb + lt + 3 * lf / 5) + (t_top + f) * 2 * lf / 5) / (lf + lb + lt)
        lo = min(t_top, t_top + f)
        free = T - f * (2 * lf / 5) / (lf + lb + lt)          # the top run's tension if nothing were lifted
        if min(free, free + f) >= 0.0:
            assert mean == pytest.approx(T, rel=1e-12)
        else:
            assert lo == pytest.approx(0.0, abs=1e-9)     # lifted: the slack side at 0, none below


@pytest.mark.parametrize("dt", [2e-3, 5e-4])
def test_recoil_damper_does_not_make_the_tension_ring_at_the_substep(dt):
    """Steady driving on soil: the tension has no substep-to-substep alternation (the damper on the length
    rate must not feed back through the quasi-static catenary offsets); without the damper it is < 1 N."""
    vp = VehicleParams(track_tight_side=1.0)
    sim = Simulator(Terrain.flat(get_soil("sandy_loam"), length_m=100.0, width_m=6.0, cell_m=0.1), vp, dt=dt)
    sim.place(0, x=20.0, speed=2.0)
    sim.command(0, speed=2.0)
    sim.step(n_substeps=int(1.0 / dt))
    T = []
    for _ in range(int(0.2 / dt)):
        sim.step(n_substeps=1)
        T.append(sim.out[0, OT.tension])
    ring = np.abs(np.diff(T, 2)).mean()
    assert ring < 50.0, ring


def test_place_clears_the_damper_and_span_memories():
    vp = VehicleParams(track_tight_side=1.0)
    sim = Simulator(Terrain.flat(get_soil("sandy_loam"), length_m=100.0, width_m=6.0, cell_m=0.1), vp, dt=2e-3)
    sim.place(0, x=20.0, speed=2.0)
    sim.command(0, speed=2.0)
    sim.step(n_substeps=200)
    assert np.all(sim.state[0, ST.loop_len:ST.loop_len + 2] > 0.0)
    sim.place(0, x=50.0, speed=0.0)
    assert np.all(sim.state[0, ST.loop_len:ST.loop_len + 2] == 0.0)
    assert np.all(sim.state[0, ST.span_dT:ST.span_dT + 8] == 0.0)


def test_shear_routing_vertex_and_wrap_to_the_wheel_span_interior_to_the_hull():
    """The steady shear on a flat bottom run (nodes 5..27 loaded): a wheel vertex's (and the rear wrap's) shear
    goes to that wheel, a span interior's to the hull; the thrust is their sum (replaces the old
    wk[Fh] == thrust of test_steady_shear_displacement_grows_with_the_distance_from_the_first_contact)."""
    from tests.sim.test_contact_forces import _call, _flat_block
    b, p, ds, vb, v = 0.3, 5e4, 0.2, 2.0, 1.5
    nodes = _flat_block(list(range(5, N_NODES)), p=p)
    j = np.zeros(N_NODES)
    j[5:] = (vb - v) / vb * ds * np.arange(1, N_NODES - 4)
    st = np.zeros(N_STATE)
    st[ST.j:ST.j + 2 * N_NODES:2] = j
    wk = np.zeros(N_WORK)
    wk[W.v_belt] = vb
    _, out = _call(nodes, st, wk, vel=np.array([v, 0.0, 0.0]), b=b)
    f = np.zeros(N_NODES)
    f[5:] = (1.7e3 + p * 0.55) * (1 - np.exp(-j[5:] / 0.025)) * b * (nodes[NR.hf, 5:] + nodes[NR.hr, 5:])
    want_w = [f[5 + 5 * w] for w in range(5)]
    want_w[4] += f[26] + f[27]
    want_h = sum(f[n] for n in range(6, 25) if n % 5)
    assert wk[W.Fw:W.Fw + 15:3] == pytest.approx(want_w, rel=1e-12)
    assert wk[W.Fh] == pytest.approx(want_h, rel=1e-12)
    assert out[OT.thrust] == pytest.approx(f.sum(), rel=1e-12)
    assert nodes[NR.fl] == pytest.approx(-f, rel=1e-12)     # fl + rearward on the belt: the ground pushes it forward
