"""Env-side kernels against the slow references of tests/naive.py, written from the env's docstrings.

Kernels are imported from their homes after issue 11 (``tracked_env.reward``, ``tracked_env.observation``,
``tracked_env.comfort``); a missing home fails the test that needs it, loudly.
"""
import importlib
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import naive
from tracked_env import comfort as C
from tracked_env.sim import layout as L
from tracked_env.sim import state as ST


def _kernel(module, name):
    return getattr(importlib.import_module(module), name)


# ---- reward terms --------------------------------------------------------------------------------------
def _weights(rng):
    return {k: float(rng.uniform(0.01, 3.0)) for k in naive.REWARD_TERMS}


def test_reward_terms_kernel_matches_the_docstring_definitions():
    reward_terms = _kernel("tracked_env.reward", "reward_terms")
    TERMS = _kernel("tracked_env.reward", "TERMS")
    assert tuple(TERMS) == naive.REWARD_TERMS
    rng = np.random.default_rng(1)
    n, max_steps, tilt = 64, 7, 0.6
    out = np.zeros((n, L.N_OUT))
    w = _weights(rng)
    steps = rng.integers(0, max_steps, n).astype(np.int64)
    for trial in range(5):
        out[:, L.OT.iso_ms:L.OT.iso_ms + 6] = rng.uniform(0, 4, (n, 6))
        out[:, L.OT.euler:L.OT.euler + 3] = rng.normal(0, 0.4, (n, 3))
        out[:, L.OT.stop_impulse] = rng.uniform(0, 300, n) * (rng.random(n) < 0.5)
        status = rng.choice([0, 0, 0, 1, 2, 3, 4], n)
        out[:, L.OT.status] = status
        out[0, L.OT.iso_ms + 4] = math.inf                  # a non-finite term counts as divergence
        act = rng.uniform(-1, 1, (n, 8))
        terms = np.zeros((n, 8))
        reward, term, trunc = np.zeros(n), np.zeros(n, np.bool_), np.zeros(n, np.bool_)
        flags = np.zeros((3, n), np.bool_)
        before = steps.copy()
        reward_terms(out, act, np.array([w[k] for k in naive.REWARD_TERMS]), tilt, max_steps, steps, terms,
                     reward, term, trunc, flags)
        for e in range(n):
            t, r, te, tr, fl = naive.reward_terms(out[e, L.OT.iso_ms:L.OT.iso_ms + 6], out[e, L.OT.euler],
                                                  out[e, L.OT.euler + 1], act[e], out[e, L.OT.stop_impulse], w,
                                                  int(status[e]), tilt, before[e] + 1, max_steps)
            for j, name in enumerate(naive.REWARD_TERMS):
                assert terms[e, j] == pytest.approx(t[name], rel=1e-12, abs=1e-300), name
            assert reward[e] == pytest.approx(r, rel=1e-12, abs=1e-12)
            assert (term[e], trunc[e]) == (te, tr)
            assert tuple(flags[:, e]) == fl
            assert steps[e] == before[e] + 1


def test_every_reward_term_is_nonzero_in_one_rollout_and_equals_its_definition():
    from tracked_env.env import TrackedVehicleEnv
    from tracked_env.params import VehicleParams
    # short stop travels, so the obstacles reach the bump stops within the rollout (the calibrated suspension
    # of issue 13 keeps clear of the default 0.12 / 0.10 m here)
    env = TrackedVehicleEnv(terrain="rigid_obstacles", target_speed=6.0, episode_seconds=4.0,
                            vehicle=VehicleParams(bump_travel=0.03, rebound_travel=0.03))
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    seen = {k: 0.0 for k in naive.REWARD_TERMS}
    w = env.reward_weights
    for _ in range(150):
        a = rng.uniform(-1, 1, 8)
        _, r, term, trunc, info = env.step(a)
        t, rr, te, tr, _ = naive.reward_terms(info["iso_ms"], info["roll"], info["pitch"], np.clip(a, -1, 1),
                                              info["stop_impulse"], w, 0, env.tilt_limit,
                                              env.batch.steps[0], env.max_steps)
        for k in naive.REWARD_TERMS:
            assert info["reward_terms"][k] == pytest.approx(t[k], rel=1e-12, abs=1e-300), k
            seen[k] = max(seen[k], abs(info["reward_terms"][k]))
        assert r == pytest.approx(rr, rel=1e-12)
        if term or trunc:
            break
    assert all(v > 0 for v in seen.values()), seen


# ---- observation ---------------------------------------------------------------------------------------
def _obs_reference(st, out, fmax, roll, pitch):
    return naive.base_observation(st[L.ST.vel + 2], roll, pitch, st[L.ST.omega], st[L.ST.omega + 1],
                                  out[L.OT.seat_acc:L.OT.seat_acc + 3], out[L.OT.forward_speed], out[L.OT.stroke:L.OT.stroke + 10],
                                  out[L.OT.stroke_rate:L.OT.stroke_rate + 10], st[L.ST.act_force:L.ST.act_force + 8], fmax)


def test_base_observation_kernel_matches_the_env_table_with_per_vehicle_force_limits():
    base_observation = _kernel("tracked_env.observation", "base_observation")
    rng = np.random.default_rng(2)
    n = 40
    st = rng.normal(size=(n, L.N_STATE))
    out = rng.normal(size=(n, L.N_OUT))
    fmax = rng.uniform(1e3, 9e3, n)                       # per-vehicle actuator limits
    o = np.zeros((n, 37))
    base_observation(st, out, fmax, o)
    for e in range(n):
        ref = _obs_reference(st[e], out[e], fmax[e], out[e, L.OT.euler], out[e, L.OT.euler + 1])
        np.testing.assert_allclose(o[e], ref, rtol=1e-14, atol=0)


def test_observed_roll_and_pitch_are_the_hulls_angles_from_scipy():
    """The env's observation of a rolling, pitching vehicle: the angles from the state's quaternion by scipy's
    ZYX Euler angles (not by the kernel's own formula); float32 observation: relative 1e-6."""
    from tracked_env.env import TrackedVehicleEnv
    env = TrackedVehicleEnv(terrain="rigid_obstacles", target_speed=5.0, episode_seconds=3.0)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(1)
    fmax = env.vehicle.actuator_force_max
    big = 0.0
    for _ in range(100):
        obs, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 8))
        st, out = env.sim.state[0], env.sim.out[0]
        qw, qx, qy, qz = st[L.ST.quat:L.ST.quat + 4]
        yaw, pitch, roll = Rotation.from_quat([qx, qy, qz, qw]).as_euler("ZYX")
        ref = np.clip(_obs_reference(st, out, fmax, roll, pitch), -10, 10)
        np.testing.assert_allclose(obs[:37], ref, rtol=1e-6, atol=1e-6)
        big = max(big, abs(roll), abs(pitch))
        if term or trunc:
            break
    assert big > 0.01          # the angles were not trivially zero


# ---- preview -------------------------------------------------------------------------------------------
def test_preview_batch_matches_the_surface_ahead_of_each_track():
    preview_batch = _kernel("tracked_env.observation", "preview_batch")
    import terrains
    from tracked_env.sim.simulator import TerrainBank
    rng = np.random.default_rng(4)
    tr = [terrains.make("rigid_rough", np.random.default_rng(0), length_m=30.0),
          terrains.make("mixed_offroad", np.random.default_rng(1), length_m=40.0)]
    shape = (max(t.shape[0] for t in tr), max(t.shape[1] for t in tr))
    bank = TerrainBank(2, shape)
    for k, t in enumerate(tr):
        bank.load(k, t)
    n, n_pts, step_m = 12, 7, 0.45
    slot = rng.integers(0, 2, n).astype(np.int64)
    ntx, nty = ST.tile_grid_shape(*bank.memory_shape)       # the ruts live on the finer memory grid
    tmap = np.full((n, ntx, nty), -1, np.int32)
    trut = np.zeros((n, 30, 32, 32), np.float32)
    tpmax = np.zeros((n, 30, 32, 32), np.float32)
    pools = []
    for e in range(n):
        ref = naive.TilePool(30)
        t = tr[slot[e]]
        cnt = np.zeros(1, np.int64)
        for _ in range(3000):
            i, j = int(rng.integers(t.memory_shape[0])), int(rng.integers(t.memory_shape[1]))
            z = rng.uniform(0, 0.05)
            ST.tile_write_max(tmap[e], trut[e], tpmax[e], cnt, i, j, z, 1.0)
            ref.write_max(i, j, z, 1.0)
        pools.append(ref)
    state = np.zeros((n, L.N_STATE))
    out = np.zeros((n, L.N_OUT))
    for e in range(n):
        t = tr[slot[e]]
        x0, x1, y0, y1 = t.bounds
        state[e, L.ST.pos:L.ST.pos + 3] = [rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-1, 2)]
        out[e, L.OT.euler + 2] = rng.uniform(-np.pi, np.pi)
    ground_z = rng.uniform(-1.0, -0.5, n)
    x_first = rng.uniform(0.3, 1.0, n)
    gauge = rng.uniform(1.2, 2.0, n)
    res = np.zeros((n, 2 * n_pts))
    # each vehicle's own ruts over its terrain's old ones (mixed_offroad comes with ruts: the bank shares them)
    assert bank.btmap[1].max() >= 0 and tr[1].base_state.dense().max() > 0.01
    preview_batch(state, out, ground_z, x_first, gauge, n_pts, step_m, slot, bank.elev, bank.gv, tmap, trut,
                  bank.btmap, bank.btrut, res)
    for e in range(n):
        t = tr[slot[e]]
        ref = naive.preview(state[e, L.ST.pos], state[e, L.ST.pos + 1], state[e, L.ST.pos + 2], out[e, L.OT.euler + 2],
                            ground_z[e], x_first[e], gauge[e], n_pts, step_m, t.elevation.astype(np.float64),
                            np.maximum(pools[e].dense(t.memory_shape), t.base_state.dense("rut")), t.origin[0],
                            t.origin[1], t.cell_m, rut_cell=t.memory_cell_m)
        np.testing.assert_allclose(res[e], ref, rtol=1e-12, atol=1e-12)
    assert np.any(res == 0.0) and np.any(res != 0.0)      # some points fell off the map, most did not


# ---- episode accumulator (a_w, VDV, MTVV ring) ---------------------------------------------------------
@pytest.mark.parametrize("k_steps", [7, 50, 173])
def test_episode_accumulator_matches_the_metric_definitions(k_steps):
    EpisodeAccumulator = _kernel("tracked_env.comfort", "EpisodeAccumulator")
    rng = np.random.default_rng(k_steps)
    n, dt = 5, 0.02                                    # 1 s = 50 control steps
    acc = EpisodeAccumulator(n, dt)
    hist = {k: [] for k in ("ms", "q4", "roll", "pitch", "energy", "skip")}
    for step in range(k_steps):
        ms = rng.uniform(0, 2, (n, 6)) * (1 + 20 * (rng.random((n, 6)) < 0.03))    # bursts
        q4 = rng.uniform(0, 0.1, (n, 6))
        roll, pitch, energy = rng.normal(0, 0.1, n), rng.normal(0, 0.1, n), rng.uniform(0, 50, n)
        skip = rng.random(n) < 0.05
        acc.add(ms, q4, roll, pitch, energy, skip)
        for k, v in zip(hist, (ms, q4, roll, pitch, energy, skip)):
            hist[k].append(v)
    H = {k: np.array(v) for k, v in hist.items()}
    for e in range(n):
        ref = naive.episode_metrics(H["ms"][:, e], H["q4"][:, e], H["roll"][:, e], H["pitch"][:, e],
                                    H["energy"][:, e], H["skip"][:, e], int(round(1 / dt)), dt)
        got = acc.metrics(e)
        for key, v in ref.items():
            assert got[key] == pytest.approx(v, rel=1e-12, abs=1e-15), key
        a_v = math.sqrt(sum((C.K_COMFORT[ax] * ref[f"a_w_{ax}"]) ** 2 for ax in C.AXES[:5]))
        assert got["a_v"] == pytest.approx(a_v, rel=1e-12)
        assert got["comfort"] == C.comfort_category(a_v)
    acc.clear(np.array([1, 3]))
    assert acc.metrics(1) == {} and acc.metrics(0)["steps"] == k_steps


def test_accumulator_mtvv_is_the_iso_mtvv_of_the_substep_signal():
    """Per-step mean squares of a signal at the simulator rate -> the ring's MTVV equals ISO's running r.m.s.
    maximum (comfort.mtvv, 1 s linear integration) when that maximum lies after the first second."""
    EpisodeAccumulator = _kernel("tracked_env.comfort", "EpisodeAccumulator")
    rng = np.random.default_rng(9)
    fs, n_sub, dt = 1000.0, 20, 0.02
    aw = rng.normal(0, 0.3, 6000)
    aw[3100:3400] += 3.0 * np.sin(np.arange(300) / 9.0)     # the worst second is well after t = 1 s
    acc = EpisodeAccumulator(1, dt)
    for s in range(len(aw) // n_sub):
        blk = aw[s * n_sub:(s + 1) * n_sub]
        ms = np.full((1, 6), np.mean(blk ** 2))
        acc.add(ms, np.full((1, 6), np.sum(blk ** 4) / fs), np.zeros(1), np.zeros(1), np.zeros(1))
    m = acc.metrics(0)
    # the ring moves in whole control steps (20 substeps): its windows are a subset of ISO's 1 kHz windows
    assert m["mtvv_z"] <= C.mtvv(aw, fs) + 1e-12
    assert m["mtvv_z"] == pytest.approx(C.mtvv(aw, fs), rel=0.01)
    assert m["vdv_z"] == pytest.approx(C.vdv(aw, fs), rel=1e-12)
    assert m["a_w_z"] == pytest.approx(C.a_w(aw), rel=1e-12)
