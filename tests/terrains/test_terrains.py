"""Terrain generators, sampler, I/O and the multi-pass state (issue: terrains/)."""
import math

import numpy as np
import pytest
from scipy.signal import welch

import terrains
from terrains import PRESETS, Terrain, TerrainSampler, make
from terrains import io as tio
from terrains.roughness import ISO8608_CLASSES, band, iso8608_field, rms_expected
from tracked_env.params import VehicleParams
from tracked_env.sim.simulator import Simulator

CELL, L, W = 0.05, 200.0, 20.0
NX, NY = int(L / CELL) + 1, int(W / CELL) + 1


@pytest.mark.parametrize("road_class", ["B", "D"])
def test_iso8608_psd_follows_the_class_within_20_percent(road_class):
    """Welch PSD of longitudinal profiles, averaged over seeds and lateral positions, in 1/6-decade bands
    from 0.05 cycles/m (below, 102 m Welch segments resolve too few bins) to 0.9 x the band's upper edge."""
    n1, n2 = band(L, CELL)
    ps = []
    for seed in range(8):
        f = iso8608_field(road_class, (NX, NY), CELL, np.random.default_rng(seed))
        for j in (40, 120, 200, 280, 360):
            fr, p = welch(f[:, j], fs=1 / CELL, nperseg=2048)
            ps.append(p)
    p = np.mean(ps, axis=0)[1:]
    fr = fr[1:]
    g = ISO8608_CLASSES[road_class] * (fr / 0.1) ** -2.0
    edges = np.geomspace(0.05, 0.9 * n2, 10)
    for a, b in zip(edges[:-1], edges[1:]):
        m = (fr >= a) & (fr < b)
        assert p[m].mean() / g[m].mean() == pytest.approx(1.0, abs=0.2), (a, b)


def test_iso8608_rms_matches_the_integral_of_the_class_psd():
    n1, n2 = band(L, CELL)
    for road_class in ("A", "C", "E"):
        rms = [iso8608_field(road_class, (NX, NY), CELL, np.random.default_rng(s)).std() for s in range(10)]
        assert np.mean(rms) == pytest.approx(rms_expected(ISO8608_CLASSES[road_class], n1, n2), rel=0.1)


def test_left_and_right_tracks_are_correlated_but_not_identical():
    f = iso8608_field("C", (NX, NY), CELL, np.random.default_rng(1))
    j = NY // 2
    off = int(round(0.5 * VehicleParams().track_gauge / CELL))
    r = np.corrcoef(f[:, j - off], f[:, j + off])[0, 1]
    assert 0.3 < r < 0.99


def test_same_seed_same_terrain_and_different_seeds_differ():
    a = make("mixed_offroad", np.random.default_rng(5))
    b = make("mixed_offroad", np.random.default_rng(5))
    c = make("mixed_offroad", np.random.default_rng(6))
    assert np.array_equal(a.elevation, b.elevation) and np.array_equal(a.soil_index, b.soil_index)
    assert np.array_equal(a.soil_scale, b.soil_scale)
    assert not np.array_equal(a.elevation, c.elevation)


def test_train_and_test_streams_never_coincide():
    tr = TerrainSampler("rigid_rough", seed=3, split="train")
    te = TerrainSampler("rigid_rough", seed=3, split="test")
    a = {tuple(tr.seed_sequence(i).generate_state(4)) for i in range(2000)}
    b = {tuple(te.seed_sequence(i).generate_state(4)) for i in range(2000)}
    assert len(a) == 2000 and len(b) == 2000 and not (a & b)
    t0, t1 = tr.sample(), te.sample()
    assert not np.array_equal(t0.elevation, t1.elevation)
    assert np.array_equal(TerrainSampler("rigid_rough", seed=3).sample(0).elevation, t0.elevation)


def test_every_preset_generates_and_a_vehicle_drives_on_it():
    for name in PRESETS:
        t = make(name, np.random.default_rng(0))
        assert t.name == name and np.all(np.isfinite(t.elevation))
        x, y, yaw = terrains.start_pose(t)
        sim = Simulator(t)
        sim.place(x=x, y=y, yaw=yaw, speed=3.0)
        sim.command(speed=3.0)
        sim.step(n_substeps=2000)
        assert np.all(np.isfinite(sim.state)), name
        assert not sim.status()["diverged"], name


def test_save_load_round_trip_exactly(tmp_path):
    t = make("mixed_offroad", np.random.default_rng(2))
    p = tio.save(t, tmp_path / "t.npz")
    u = tio.load(p)
    for k in ("elevation", "soil_index", "soil_scale", "base_rut", "course"):
        assert np.array_equal(getattr(t, k), getattr(u, k)), k
    assert u.soils == t.soils and u.cell_m == t.cell_m and u.origin == t.origin and u.name == t.name
    assert np.array_equal(u.base_state.dense(), t.base_state.dense())


def test_asc_round_trip_exactly(tmp_path):
    rng = np.random.default_rng(0)
    elev = rng.normal(size=(37, 23))
    p = tio.write_asc(tmp_path / "dem.asc", elev, 0.25, (100.5, -3.25))
    e2, cell, origin = tio.read_asc(p)
    assert np.array_equal(e2, elev) and cell == 0.25 and origin == (100.5, -3.25)
    soil_map = (rng.random(elev.shape) > 0.5).astype(np.int8)
    t = tio.from_asc(p, ["sandy_loam", "rigid"], soil_map)
    assert np.array_equal(t.elevation, elev.astype(np.float32)) and np.array_equal(t.soil_index, soil_map)
    assert t.height(100.5, -3.25) == pytest.approx(elev[0, 0], abs=1e-6)


def test_asc_corner_header_and_north_up_rows(tmp_path):
    p = tmp_path / "c.asc"
    p.write_text("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\nNODATA_value -9999\n1 2 3\n4 5 6\n")
    e, cell, origin = tio.read_asc(p)
    assert origin == (0.5, 0.5) and e.shape == (3, 2)
    assert e[0, 0] == 4 and e[0, 1] == 1          # south row first along y


@pytest.mark.parametrize("text, what", [
    ("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\nNODATA_value -9999\n1 2 3\n4 -9999 6\n", "NODATA"),
    ("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n4 5\n", "values"),
    ("nrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n4 5 6\n", "ncols"),
    ("ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize -1\n1 2 3\n4 5 6\n", "cellsize"),
])
def test_bad_asc_files_raise(tmp_path, text, what):
    p = tmp_path / "bad.asc"
    p.write_text(text)
    with pytest.raises(ValueError, match=what):
        tio.read_asc(p)


def test_bad_terrain_files_raise(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        tio.load(tmp_path / "none.npz")
    p = tio.save(make("flat_rigid", np.random.default_rng(0)), tmp_path / "t.npz")
    (tmp_path / "trunc.npz").write_bytes(p.read_bytes()[:200])
    with pytest.raises(ValueError, match="could not be read as .npz"):
        tio.load(tmp_path / "trunc.npz")
    np.savez(tmp_path / "foreign.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="meta"):
        tio.load(tmp_path / "foreign.npz")


@pytest.mark.parametrize("call, what", [
    (lambda: make("moon", np.random.default_rng(0)), "not known"),
    (lambda: make("sand", np.random.default_rng(0), soils=("quicksand",)), "quicksand"),
    (lambda: make("sand", np.random.default_rng(0), bumpiness=3), "unknown terrain option"),
    (lambda: make("sand", np.random.default_rng(0), cell_m=0.0), "cell_m"),
    (lambda: make("sand", np.random.default_rng(0), road_classes=("Z",)), "ISO 8608"),
    (lambda: make("sand", 42), "Generator"),
    (lambda: Terrain(np.zeros((4, 4)), 0.1, ["rigid"], soil_scale=np.ones((4, 5))), "soil_scale"),
    (lambda: Terrain(np.zeros((4, 4)), 0.1, ["rigid"], soil_scale=np.zeros((4, 4))), "soil_scale"),
    (lambda: Terrain(np.full((4, 4), np.nan), 0.1, ["rigid"]), "non-finite"),
    (lambda: Terrain(np.zeros((4, 4)), 0.1, ["mud"]), "not a known soil"),
    (lambda: TerrainSampler("sand", split="validation"), "split"),
])
def test_bad_terrain_input_raises_naming_the_problem(call, what):
    with pytest.raises(ValueError, match=what):
        call()


def _drive_straight(t, seconds=4.0, speed=3.0):
    sim = Simulator(t)
    x, y, yaw = terrains.start_pose(t)
    sim.place(x=x, y=y, yaw=yaw, speed=speed)
    sim.command(speed=speed)
    sim.step(n_substeps=int(seconds * 1000))
    return sim


def test_state_kept_across_runs_is_seen_by_the_next_vehicle():
    t = Terrain.flat("sandy_loam", length_m=40)
    y = 0.5 * VehicleParams().track_gauge
    _drive_straight(t)
    first = t.state.copy()
    d1 = np.mean([t.rut_at(x, y) for x in np.arange(6, 9, 0.25)])
    sim2 = _drive_straight(t)                 # a second vehicle starts from the kept state
    d2 = np.mean([t.rut_at(x, y) for x in np.arange(6, 9, 0.25)])
    assert d1 > 0.005 and d1 <= d2 < 1.5 * d1
    assert np.all(t.state.dense() >= first.dense())
    assert sim2.state_of(0).tiles_used >= first.tiles_used
    # reset goes back to virgin soil; a copy is independent
    t.reset_state()
    assert t.state.dense().max() == 0 and first.dense().max() > 0


def test_pool_growth_keeps_the_state():
    t = Terrain.flat("sandy_loam", length_m=120)
    sim = Simulator(t, dt=1e-3)              # the substep counts below are for 1 ms
    cap0 = sim.trut.shape[1]
    sim.place(x=5.0, speed=4.0)
    sim.command(speed=4.0)
    sim.step(n_substeps=2000)
    early = t.rut_at(6.0, 0.8)
    assert early > 0
    sim.step(n_substeps=20000)              # 80 m more: far more tiles than the first pool holds
    assert sim.trut.shape[1] > cap0 and t.state.tiles_used > cap0
    assert t.rut_at(6.0, 0.8) == early      # the state survived the reallocation, and terrain.state follows
    assert not sim.status()["diverged"] and not sim.status()["state_full"]


def test_old_ruts_come_compacted_with_the_terrain():
    t = make("sandy_loam", np.random.default_rng(4))
    assert t.base_rut is not None and t.base_rut.max() > 0.02
    i, j = np.unravel_index(np.argmax(t.base_rut), t.base_rut.shape)
    k = t.memory_refine                                 # the memory node on the elevation node (i, j)
    assert t.state.value(k * i, k * j) == pytest.approx(float(t.base_rut[i, j]), rel=1e-6)
    # compacted: the simulator reloads it along Wong's line of its depth, stiffer than virgin soil's k_0
    from tracked_env.sim.soil import reload_stiffness
    s = t.soils[t.soil_index[i, j]]
    ku = reload_stiffness(float(t.base_rut[i, j]), s.n, s.k_eq(0.3), s.k_unload, s.A_u)
    assert ku > 1.2 * s.k_unload


def test_state_memory_for_a_200_m_run_is_small():
    t = Terrain.flat("sandy_loam", length_m=230, width_m=20)
    sim = _drive_straight(t, seconds=40.0, speed=5.0)     # 200 m
    assert not sim.status()["state_full"]
    # both tracks, the whole way: each 0.3 m track (and the write's reach of half a memory cell) straddles at
    # most two rows of 32-node tiles (0.4 m at the 1.25 cm memory grid) along its 200 m
    tile_m = 32 * t.memory_cell_m
    assert 2 * 200.0 / tile_m < sim.state_of(0).tiles_used <= 2 * 2 * (230.0 / tile_m + 1)
    assert sim.state_of(0).nbytes < 2 * 2 * (230.0 / tile_m + 1) * 8192 + 1e6
    assert t.nbytes < 20e6


def test_plot_writes_png(tmp_path):
    from terrains.plot import plot_terrain
    t = make("driving_area", np.random.default_rng(0))
    p = plot_terrain(t, tmp_path / "t.png")
    assert p.stat().st_size > 10000


def test_flat_ground_takes_a_memory_grid():
    t = Terrain.flat("sandy_loam", length_m=20.0, width_m=6.0, memory_refine=4)
    assert t.memory_refine == 4 and t.memory_shape == (4 * (t.shape[0] - 1) + 1, 4 * (t.shape[1] - 1) + 1)
    with pytest.raises(ValueError, match="memory_refine"):
        Terrain.flat("sandy_loam", memory_refine=0)
