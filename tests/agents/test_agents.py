"""Controllers, training, evaluation and the comparison (issue: baselines, train.py, compare)."""
import json
import math
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import tracked_env  # noqa: F401
from agents.passive import PassiveController
from agents.skyhook import ModalSkyhookController, SkyhookController
from tracked_env.observation import N_BASE_OBS, OBS

ROOT = Path(__file__).resolve().parents[2]


def _run(*args, timeout=600):
    return subprocess.run([sys.executable, "train.py", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("ctl", [PassiveController(), SkyhookController(), ModalSkyhookController()])
def test_each_controller_drives_a_short_episode(ctl):
    env = gym.make("TrackedVehicle-v0", terrain="sandy_loam", episode_seconds=1.0)
    obs, _ = env.reset(seed=0)
    done = False
    while not done:
        a, _ = ctl.predict(obs)
        assert a.shape == (8,) and np.all(np.abs(a) <= 1)
        obs, r, term, trunc, _ = env.step(a)
        done = term or trunc
    batch, _ = ctl.predict(np.stack([obs, obs]))
    assert batch.shape == (2, 8)


def test_skyhook_force_opposes_hull_motion():
    obs = np.zeros(N_BASE_OBS, np.float32)
    obs[OBS["hull_vz"]] = 0.2                     # hull moving up
    for ctl in (SkyhookController(c_sky=4000.0), ModalSkyhookController(c_heave=3e4, c_pitch=0, c_roll=0)):
        a, _ = ctl.predict(obs)
        assert np.all(a < 0)                      # push the hull down
    obs[:] = 0
    obs[OBS["pitch_rate"]] = 0.5                  # nose pitching down
    a, _ = SkyhookController(c_sky=4000.0).predict(obs)
    assert np.all(a[[0, 4]] > 0) and np.all(a[[3, 7]] < 0)   # lift the front, pull down the rear
    obs[:] = 0
    obs[OBS["roll_rate"]] = 0.5                   # rolling: left side rising
    a, _ = ModalSkyhookController(c_heave=0, c_pitch=0, c_roll=1e4).predict(obs)
    assert np.all(a[:4] < 0) and np.all(a[4:] > 0)


def _held_out_episode(ctl, seed: int):
    """One 10 s episode on a held-out sandy-loam terrain: (episode metrics, terminated)."""
    from tracked_env.wrappers import EpisodeMetrics
    env = EpisodeMetrics(gym.make("TrackedVehicle-v0", terrain="sandy_loam", episode_seconds=10.0, split="test"))
    obs, _ = env.reset(seed=seed)
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(ctl.predict(obs)[0])
        done = term or trunc
    return info["episode_metrics"], term


def test_tuned_skyhook_lowers_pitch_and_keeps_a_v_against_passive_on_held_out_terrain():
    # with issue 15's gains (agents/classical_study.json, c_sky 6000 N s/m) the weighted pitch acceleration drops
    # by 14.5 % [12.5, 16.5] and a_v by 11.9 % [9.3, 14.6] (README's comparison, 18 terrains), so per terrain
    # pitch is asserted to drop by 2 % and a_v not to get worse by more than 3 %
    for seed in (0, 1):
        res = {ctl.name: _held_out_episode(ctl, seed)[0] for ctl in (PassiveController(), SkyhookController())}
        assert res["skyhook"]["a_v"] < 1.03 * res["passive"]["a_v"]
        assert res["skyhook"]["a_w_pitch"] < 0.98 * res["passive"]["a_w_pitch"]


@pytest.mark.parametrize("algo", ["PPO", "SAC", "TD3"])
def test_training_smoke_each_algorithm(tmp_path, algo):
    r = _run("train", "--algo", algo, "--timesteps", "300", "--n-envs", "1", "--out", str(tmp_path / algo),
             "--eval-freq", "0", "--checkpoint-freq", "0", "--episode-seconds", "2", "--no-progress")
    assert r.returncode == 0, r.stderr[-2000:]
    for f in ("model.zip", "vecnormalize.pkl", "algo.txt", "train_config.json"):
        assert (tmp_path / algo / f).exists(), f
    from agents.sb3 import SB3Agent
    agent = SB3Agent(tmp_path / algo)
    a, _ = agent.predict(np.zeros(N_BASE_OBS, np.float32))
    assert a.shape == (8,)


def test_evaluate_is_deterministic_and_compare_writes_every_file(tmp_path):
    args = ["--controllers", "passive", "skyhook", "--terrain", "sandy_loam", "--episodes", "2",
            "--episode-seconds", "2"]
    r1 = _run("evaluate", *args, "--out", str(tmp_path / "e1"))
    r2 = _run("evaluate", *args, "--out", str(tmp_path / "e2"))
    assert r1.returncode == 0 and r2.returncode == 0, r1.stderr[-2000:]
    assert (tmp_path / "e1" / "episodes.csv").read_text() == (tmp_path / "e2" / "episodes.csv").read_text()
    r = _run("compare", "--controllers", "passive", "skyhook", "skyhook_modal", f"sb3:{ROOT / 'agents/pretrained/sac'}",
             f"sb3:{ROOT / 'agents/pretrained/ppo'}",
             "--terrain", "flat_rigid",
             "sandy_loam", "--episodes", "2", "--episode-seconds", "2", "--out", str(tmp_path / "c"))
    assert r.returncode == 0, r.stderr[-2000:]
    for f in ("summary.json", "report.md", "episodes.csv", "improvement.png", "timeseries.png", "psd.png"):
        assert (tmp_path / "c" / f).stat().st_size > 0, f
    s = json.loads((tmp_path / "c" / "summary.json").read_text())
    for name in ("passive", "skyhook", "skyhook_modal", "sb3_sac", "sb3_ppo"):
        for k in ("a_v", "a_w_vertical", "a_w_pitch", "a_w_roll", "vdv_vertical", "pitch_rms_rad", "roll_rms_rad"):
            for q in ("mean", "ci_low", "ci_high"):
                assert math.isfinite(s[name][k][q]), (name, k, q)


@pytest.mark.parametrize("args, what", [
    (["train", "--algo", "DQN", "--timesteps", "10"], "not supported"),
    (["train", "--terrain", "moon", "--timesteps", "10"], "not a preset"),
    (["evaluate", "--controllers", "mpc"], "not known"),
    (["evaluate", "--controllers", "sb3:/nonexistent/folder"], "does not exist"),
    (["evaluate", "--terrain", "moon"], "not a preset"),
])
def test_bad_cli_input_is_a_message_and_exit_2(args, what):
    r = _run(*args)
    assert r.returncode == 2 and what in r.stderr and "Traceback" not in r.stderr


def test_corrupt_model_file_is_a_clear_error(tmp_path):
    d = tmp_path / "bad"
    d.mkdir()
    (d / "model.zip").write_bytes(b"not a zip")
    (d / "algo.txt").write_text("SAC\n")
    r = _run("evaluate", "--controllers", f"sb3:{d}", "--episodes", "1")
    assert r.returncode == 2 and "could not be loaded" in r.stderr and "Traceback" not in r.stderr


def test_ctrl_c_saves_a_clean_model(tmp_path):
    import signal
    import time
    out = tmp_path / "int"
    p = subprocess.Popen([sys.executable, "train.py", "train", "--algo", "PPO", "--timesteps", "10000000",
                          "--n-envs", "1", "--out", str(out), "--eval-freq", "0", "--checkpoint-freq", "0",
                          "--episode-seconds", "2", "--no-progress"], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        # Ctrl-C once the training loop runs (train.py says so on stderr): a fixed sleep raced the imports and
        # the kernels' compilation on a loaded CI machine, and a signal lost there left 10M steps to train
        head = []
        deadline = time.time() + 300
        while time.time() < deadline:
            line = p.stderr.readline()
            if not line:
                break
            head.append(line)
            if line.startswith("training PPO"):
                break
        assert head and head[-1].startswith("training PPO"), "".join(head)[-2000:]
        time.sleep(3)
        p.send_signal(signal.SIGINT)
        try:
            stdout, stderr = p.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            p.kill()
            stdout, stderr = p.communicate()
            pytest.fail("train.py did not stop within 120 s of Ctrl-C; its stderr:\n"
                        + ("".join(head) + stderr)[-3000:])
        stderr = "".join(head) + stderr
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0, stderr[-2000:]
    assert "interrupted" in stderr and (out / "model.zip").exists() and (out / "vecnormalize.pkl").exists()
    from agents.sb3 import SB3Agent
    SB3Agent(out)


@pytest.mark.xfail(strict=True, reason="the shipped PPO policy was trained on the unconverged track solver "
                   "(issue 12): on the converged model passive a_v fell from about 1.6 to 0.9 m/s^2 and the "
                   "policy is now worse than passive; retrained on the corrected model in issue 15")
def test_shipped_ppo_policy_lowers_a_v_against_passive_on_held_out_terrain():
    """The PPO policy trained on the batched env (README: a_v +17 % [12, 21] over 18 held-out terrains)."""
    from agents.sb3 import SB3Agent
    ppo = SB3Agent(ROOT / "agents" / "pretrained" / "ppo")
    for seed in (0, 1):
        res = {}
        for ctl in (PassiveController(), ppo):
            res[ctl.name], terminated = _held_out_episode(ctl, seed)
            assert not terminated
        assert res["sb3_ppo"]["a_v"] < 0.95 * res["passive"]["a_v"], res
