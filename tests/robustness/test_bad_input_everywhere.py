"""Bad input everywhere a user can reach it: a ValueError (or exit 2 from the CLI) that names the field and
the valid range or the valid choices; never a traceback from inside numba, never a silent NaN."""
import importlib.util
import math
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import terrains
import tracked_env  # noqa: F401
from terrains import Terrain, TerrainConfig, TerrainSampler, make
from tracked_env.env import TrackedVehicleEnv
from tracked_env.params import SoilParams, VehicleParams
from tracked_env.sim.simulator import Simulator

ROOT = Path(__file__).resolve().parents[2]
FLAT = dict(terrain="flat_rigid", episode_seconds=1.0)

PARAMS = [
    (lambda: VehicleParams(mass_total="4200"), ["mass_total", "range"]),
    (lambda: VehicleParams(mass_total=None), ["mass_total", "range"]),
    (lambda: VehicleParams(mass_total=True), ["mass_total"]),
    (lambda: VehicleParams(mass_total=-1.0), ["mass_total", "range"]),
    (lambda: VehicleParams(mass_total=math.inf), ["mass_total", "range"]),
    (lambda: VehicleParams(torsion_rate=(1e5, math.nan, 1e5, 1e5)), ["torsion_rate[1]", "range"]),
    (lambda: VehicleParams(torsion_rate=1e5), ["torsion_rate", "sequence of 4"]),
    (lambda: VehicleParams(torsion_rate=np.ones((2, 2))), ["torsion_rate", "shape"]),
    (lambda: VehicleParams(seat_position=(1.0, 2.0)), ["seat_position", "3 entries"]),
    (lambda: SoilParams(n="1"), ["SoilParams.n", "range"]),
    (lambda: SoilParams(phi=2.0), ["SoilParams.phi", "range"]),
    (lambda: SoilParams(k_phi=math.nan), ["SoilParams.k_phi", "range"]),
    (lambda: SoilParams(rigid="yes"), ["SoilParams.rigid", "bool"]),
    (lambda: Terrain([["a", "b"], ["c", "d"]], 0.1, ["rigid"]), ["Terrain.elevation", "real numbers"]),
    (lambda: Terrain(np.zeros(10), 0.1, ["rigid"]), ["Terrain.elevation", "2-D"]),
    (lambda: Terrain(np.full((4, 4), np.nan), 0.1, ["rigid"]), ["Terrain.elevation", "non-finite"]),
    (lambda: Terrain(np.zeros((4, 4)), 0.1, []), ["Terrain.soils"]),
    (lambda: Terrain(np.zeros((4, 4)), 0.1, ["quicksand"]), ["quicksand", "valid names"]),
    (lambda: Terrain(np.zeros((4, 4)), 0.1, ["rigid"], soil_scale=-np.ones((4, 4))), ["soil_scale", "> 0"]),
    (lambda: Terrain(np.zeros((4, 4)), 0.1, ["rigid"], soil_scale=np.ones((4, 4)) * 1j), ["soil_scale", "real"]),
    (lambda: Terrain(np.zeros((4, 4)), 0.1, ["rigid"], base_rut=-np.ones((4, 4))), ["base_rut", ">= 0"]),
    (lambda: Terrain(np.zeros((4, 4)), 0.1, ["rigid"], course=np.array([[0, 0], [np.nan, 1]])), ["course"]),
    (lambda: Terrain(np.zeros((4, 4)), 0.1, ["rigid"], origin=(np.nan, 0)), ["origin", "finite"]),
    (lambda: Terrain(np.zeros((4, 4)), -0.1, ["rigid"]), ["cell_m", "> 0"]),
    (lambda: TerrainConfig(length_m="100"), ["length_m", "> 0"]),
    (lambda: TerrainConfig(cell_m=2.0), ["cell_m"]),
    (lambda: TerrainConfig(road_classes=("Z",)), ["'Z'", "A..H"]),
    (lambda: TerrainConfig(n_hills=-1), ["n_hills", "[0, 1000]"]),
    (lambda: make("moon", np.random.default_rng()), ["moon", "valid presets"]),
    (lambda: make("sand", 3), ["rng", "Generator"]),
    (lambda: make("sand", np.random.default_rng(), lenght_m=3), ["lenght_m", "valid"]),
    (lambda: TerrainSampler("sand", seed=-1), ["seed", ">= 0"]),
    (lambda: TerrainSampler("sand", split="val"), ["split", "valid"]),
    (lambda: Simulator(Terrain.flat("rigid", length_m=20), n_envs=0), ["n_envs", ">= 1"]),
    (lambda: Simulator(Terrain.flat("rigid", length_m=20), dt=0.1), ["dt", "range"]),
]


@pytest.mark.parametrize("call, words", PARAMS, ids=[f"params{i}" for i in range(len(PARAMS))])
def test_parameters_vehicle_soil_terrain(call, words):
    with pytest.raises(ValueError) as e:
        call()
    for w in words:
        assert w in str(e.value), (w, str(e.value))


ENV_ARGS = [
    (dict(target_speed="5"), ["target_speed", "[0.0, 20.0]"]),
    (dict(target_speed=math.nan), ["target_speed"]),
    (dict(episode_seconds=0), ["episode_seconds", "range"]),
    (dict(sim_dt=0.01), ["sim_dt", "range"]),
    (dict(control_dt=0.0155), ["control_dt", "multiple"]),
    (dict(terrain=5), ["terrain", "preset name"]),
    (dict(terrain=[]), ["terrain"]),
    (dict(terrain=["sand", 3]), ["terrain list entries"]),
    (dict(terrain="moon"), ["moon", "valid"]),
    (dict(reward_weights={"effort": -1}), ["reward_weights['effort']", "range"]),
    (dict(reward_weights={"comfort": 1.0}), ["unknown term", "valid"]),
    (dict(reward_weights=[1.0]), ["reward_weights", "dict"]),
    (dict(vehicle={"mass_total": 1}), ["vehicle", "VehicleParams"]),
    (dict(split="val"), ["split", "valid"]),
    (dict(terrain_seed=-1), ["terrain_seed", "integer in"]),
    (dict(preview_points=0), ["preview_points", "[1, 100]"]),
    (dict(preview="yes"), ["preview", "bool"]),
    (dict(obs_noise=math.inf), ["obs_noise", "[0.0, 1.0]"]),
    (dict(tilt_limit=3), ["tilt_limit", "range"]),
    (dict(actuator_force_max=0.0), ["actuator_force_max", "range"]),
    (dict(actuator_bandwidth=-1.0), ["actuator_bandwidth", "range"]),
    (dict(render_mode="video"), ["render_mode", "rgb_array"]),
]


@pytest.mark.parametrize("kw, words", ENV_ARGS, ids=[f"env{i}" for i in range(len(ENV_ARGS))])
def test_env_arguments_single_and_vector(kw, words):
    with pytest.raises(ValueError) as e:
        TrackedVehicleEnv(**{**FLAT, **kw})
    for w in words:
        assert w in str(e.value)
    if "render_mode" not in kw:
        with pytest.raises(ValueError) as e:
            gym.make_vec("TrackedVehicle-v0", num_envs=2, vectorization_mode="vector_entry_point", **{**FLAT, **kw})
        assert words[0] in str(e.value)


def test_unknown_env_argument_is_a_type_error_naming_it():
    with pytest.raises(TypeError, match="spead"):
        TrackedVehicleEnv(spead=3.0)


ACTIONS = [("abc", "numeric"), (["a"] * 8, "real numbers"), (np.ones(8) * 1j, "real numbers"),
           (np.ones(8, bool), "real numbers"), (np.array([None] * 8), "real numbers"), (np.zeros((1, 8)), "shape"),
           (np.zeros(3), "shape"), ({"a": 1}, "numeric"), (None, "real numbers"), (np.full(8, np.nan), "non-finite"),
           (np.full(8, -np.inf), "non-finite")]


def test_actions_of_every_bad_kind_single_and_vector():
    env = TrackedVehicleEnv(**FLAT)
    env.reset(seed=0)
    venv = gym.make_vec("TrackedVehicle-v0", num_envs=2, vectorization_mode="vector_entry_point", **FLAT)
    venv.reset(seed=0)
    for a, what in ACTIONS:
        with pytest.raises(ValueError, match=what):
            env.step(a)
        batch = np.stack([a, a]) if isinstance(a, np.ndarray) and a.shape == (8,) else a
        with pytest.raises(ValueError):
            venv.step(batch)
    # valid but odd: integers and huge floats are clipped to the box, float16 works
    o1, *_ = env.step(np.full(8, 7, np.int64))
    o2, *_ = env.step(np.full(8, 1e30))
    o3, *_ = env.step(np.zeros(8, np.float16))
    assert all(np.all(np.isfinite(o)) for o in (o1, o2, o3))


def test_reset_options_and_seeds():
    env = TrackedVehicleEnv(**FLAT)
    for opts, what in (({"keep_rust": True}, "unknown key"), ({"keep_ruts": "yes"}, "keep_ruts"),
                       ({"preset": "moon"}, "not a preset"), ({"terrain": "sand"}, "Terrain"),
                       ([1, 2], "must be a dict")):
        with pytest.raises(ValueError, match=what):
            env.reset(seed=0, options=opts)
    for seed in ("a", -3, 1.5, True):
        with pytest.raises(ValueError, match="seed"):
            env.reset(seed=seed)
    with pytest.raises(RuntimeError, match="before reset"):
        TrackedVehicleEnv(**FLAT).step(np.zeros(8))


def _train_main():
    import sys
    if "train_cli" not in sys.modules:
        spec = importlib.util.spec_from_file_location("train_cli", ROOT / "train.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules["train_cli"] = mod            # dataclasses look their module up while being defined
        spec.loader.exec_module(mod)
    return sys.modules["train_cli"].main


CLI = [
    (["train", "--timesteps", "abc"], "invalid int"),
    (["train", "--algo", "DQN"], "not supported"),
    (["train", "--timesteps", "0"], ">= 1"),
    (["train", "--n-envs", "-1"], "--n-envs"),
    (["train", "--episode-seconds", "-1"], "--episode-seconds"),
    (["train", "--target-speed", "100"], "--target-speed"),
    (["train", "--seed", "-1"], "--seed"),
    (["train", "--max-minutes", "-1"], "--max-minutes"),
    (["train", "--eval-freq", "-5"], "--eval-freq"),
    (["train", "--vec-env", "async"], "--vec-env"),
    (["train", "--resume", "/nonexistent/run"], "no complete checkpoint"),
    (["train", "--terrain", "moon"], "not a preset"),
    (["train", "--out", "/proc/forbidden/x"], "cannot be created"),
    (["evaluate", "--episodes", "0"], "--episodes"),
    (["evaluate", "--controllers", "mpc"], "not known"),
    (["evaluate", "--target-speed", "-1"], "--target-speed"),
    (["compare", "--train", "--timesteps", "-1"], "--timesteps"),
    (["obstacle", "--speed", "nan"], "speed_mps"),
    (["fly"], "invalid choice"),
]


@pytest.mark.parametrize("argv, what", CLI, ids=[" ".join(a) for a, _ in CLI])
def test_cli_arguments(argv, what, capsys, tmp_path):
    main = _train_main()
    if "--out" not in argv and argv[0] in ("train", "evaluate", "compare"):
        argv = argv + ["--out", str(tmp_path / "o")]
    try:
        rc = main(argv)
    except SystemExit as e:            # argparse's own errors
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2 and what in err and "Traceback" not in err, err


def test_model_files_missing_truncated_foreign_and_other_version(tmp_path):
    from agents.sb3 import SB3Agent, load_normalizer
    src = ROOT / "agents" / "pretrained" / "sac"
    with pytest.raises(ValueError, match="does not exist"):
        SB3Agent(tmp_path / "none")
    d = tmp_path / "trunc"
    d.mkdir()
    blob = (src / "model.zip").read_bytes()
    (d / "model.zip").write_bytes(blob[: len(blob) // 2])
    (d / "algo.txt").write_text("SAC\n")
    with pytest.raises(ValueError, match="could not be loaded"):
        SB3Agent(d)
    (d / "model.zip").write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(ValueError, match="could not be loaded"):
        SB3Agent(d)
    with zipfile.ZipFile(d / "model.zip", "w") as z:              # a zip, but not an SB3 model
        z.writestr("hello.txt", "hi")
    with pytest.raises(ValueError, match="could not be loaded"):
        SB3Agent(d)
    (d / "model.zip").write_bytes(blob)
    (d / "algo.txt").write_text("PPO\n")                          # a SAC model announced as PPO
    with pytest.raises(ValueError):
        SB3Agent(d)
    (d / "algo.txt").write_text("SAC\n")
    np.savez(d / "vecnormalize.npz", format=np.array("tracked-env-vecnormalize"), version=np.array(99))
    with pytest.raises(ValueError, match="version 99"):
        SB3Agent(d)
    np.savez(d / "vecnormalize.npz", something=np.zeros(3))
    with pytest.raises(ValueError, match="not a tracked-env-vecnormalize"):
        load_normalizer(d / "vecnormalize.npz")
    (d / "vecnormalize.npz").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="could not be read"):
        load_normalizer(d / "vecnormalize.npz")


def test_terrain_files_missing_truncated_foreign_and_other_version(tmp_path):
    from terrains import io
    t = terrains.Terrain.flat("sandy_loam", length_m=30)
    p = io.save(t, tmp_path / "t.npz")
    with pytest.raises(ValueError, match="does not exist"):
        io.load(tmp_path / "none.npz")
    blob = p.read_bytes()
    (tmp_path / "cut.npz").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(ValueError):
        io.load(tmp_path / "cut.npz")
    np.savez(tmp_path / "foreign.npz", elevation=np.zeros((3, 3)))
    with pytest.raises(ValueError):
        io.load(tmp_path / "foreign.npz")
    import json
    with np.load(p, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    meta["version"] = 99
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "v99.npz", **arrays)
    with pytest.raises(ValueError, match="version"):
        io.load(tmp_path / "v99.npz")
    # an npz holding a pickled object array is refused, not unpickled
    np.savez(tmp_path / "pickled.npz", elevation=np.array([object()], dtype=object))
    with pytest.raises(ValueError):
        io.load(tmp_path / "pickled.npz")
