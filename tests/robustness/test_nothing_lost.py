"""Nothing lost: a run killed with SIGKILL leaves complete files; resuming continues the same run; loading a
model or a normaliser never unpickles."""
import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
TRAIN = ["--algo", "SAC", "--n-envs", "1", "--eval-freq", "0", "--episode-seconds", "1", "--no-progress",
         "--terrain", "flat_rigid"]


def _run(*args, timeout=600):
    return subprocess.run([sys.executable, "train.py", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def _kill_when(proc, cond, limit_s=240):
    t0 = time.time()
    while not cond():
        if proc.poll() is not None:
            raise AssertionError(f"process ended early: {proc.stderr.read()[-2000:]}")
        if time.time() - t0 > limit_s:
            proc.kill()
            raise AssertionError("condition never met")
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)


def test_sigkill_during_training_leaves_a_complete_checkpoint_and_resume_continues(tmp_path):
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.sb3 import find_checkpoint
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "train.py", "train", *TRAIN, "--timesteps", "100000000", "--out",
                          str(out), "--checkpoint-freq", "150"], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    # kill at once after the second checkpoint's manifest appears: the third may be half written then
    manifest = out / "checkpoints" / "latest.json"
    _kill_when(p, lambda: manifest.exists() and json.loads(manifest.read_text() or "{}").get("step", 0) >= 300)
    ck = find_checkpoint(out)
    assert (ck / "model.zip").exists() and (ck / "replay_buffer.pkl").exists()
    with zipfile.ZipFile(ck / "model.zip") as z:
        assert z.testzip() is None                                   # a complete zip
    step = json.loads(manifest.read_text())["step"]
    model = SAC.load(str(ck / "model.zip"), device="cpu")
    assert model.num_timesteps == step
    model.load_replay_buffer(str(ck / "replay_buffer.pkl"))
    assert model.replay_buffer.size() == step                       # every transition up to the checkpoint
    vn = VecNormalize.load(str(ck / "vecnormalize.pkl"), _dummy_venv())
    assert vn.obs_rms.count > step * 0.9
    # resume: the step counter, the replay buffer and the normaliser statistics carry on
    r = _run("train", *TRAIN, "--timesteps", "100", "--out", str(tmp_path / "resumed"), "--resume", str(out),
             "--checkpoint-freq", "0")
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"for {step + 100} steps" in r.stdout
    resumed = SAC.load(str(tmp_path / "resumed" / "model.zip"), device="cpu")
    assert resumed.num_timesteps == step + 100
    vn2 = VecNormalize.load(str(tmp_path / "resumed" / "vecnormalize.pkl"), _dummy_venv())
    assert vn2.obs_rms.count >= vn.obs_rms.count + 100
    assert np.allclose(vn2.obs_rms.mean, vn.obs_rms.mean, atol=0.5)   # continued, not restarted from zero


def _dummy_venv():
    from tracked_env.sb3_vec import TrackedVecEnv
    return TrackedVecEnv(1, terrain="flat_rigid", episode_seconds=1.0)


def test_resume_refuses_an_incomplete_or_missing_checkpoint(tmp_path):
    from agents.sb3 import find_checkpoint
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "latest.json").write_text(json.dumps({"step": 5, "dir": "step_0000000005"}))
    with pytest.raises(ValueError, match="incomplete"):
        find_checkpoint(tmp_path)
    (tmp_path / "checkpoints" / "latest.json").write_text("{not json")
    with pytest.raises(ValueError, match="unreadable"):
        find_checkpoint(tmp_path)
    r = _run("train", *TRAIN, "--timesteps", "10", "--out", str(tmp_path / "x"), "--resume", str(tmp_path / "none"))
    assert r.returncode == 2 and "no complete checkpoint" in r.stderr and "Traceback" not in r.stderr


def test_sigkill_during_evaluation_leaves_the_previous_complete_results(tmp_path):
    out = tmp_path / "ev"
    args = ["evaluate", "--controllers", "passive", "--terrain", "flat_rigid", "--episode-seconds", "1",
            "--out", str(out)]
    r = _run(*args, "--episodes", "1")
    assert r.returncode == 0, r.stderr[-2000:]
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert {"episodes.csv", "summary.json", "table.md"} <= set(before)
    p = subprocess.Popen([sys.executable, "train.py", *args, "--episodes", "5000"], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(8)                                         # well inside the 5000 episodes
    assert p.poll() is None
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=60)
    after = {q.name: q.read_bytes() for q in out.iterdir() if not q.name.startswith(".")}
    assert after == before
    json.loads((out / "summary.json").read_text())


def test_atomic_writers_never_expose_a_partial_file(tmp_path):
    """A writer killed between its temporary file and the rename leaves the old file intact."""
    code = ("import os, sys, time\n"
            "from tracked_env.io_util import atomic_write_text\n"
            "p = sys.argv[1]\n"
            "while True:\n"
            "    atomic_write_text(p, 'x' * 2_000_000 + str(time.time()))\n")
    target = tmp_path / "f.txt"
    target.write_text("x" * 2_000_000 + "0")
    for _ in range(3):
        proc = subprocess.Popen([sys.executable, "-c", code, str(target)], cwd=ROOT)
        time.sleep(1.0)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        text = target.read_text()
        assert len(text) > 2_000_000 and text.startswith("x" * 2_000_000)
        float(text[2_000_000:])


def test_models_and_normalisers_load_without_unpickling(monkeypatch):
    import cloudpickle

    from agents.sb3 import SB3Agent

    def refuse(*_a, **_k):
        raise AssertionError("unpickling attempted")
    monkeypatch.setattr(cloudpickle, "loads", refuse)
    monkeypatch.setattr("pickle.load", refuse)
    monkeypatch.setattr("pickle.loads", refuse)
    agent = SB3Agent(ROOT / "agents" / "pretrained" / "sac")
    a, _ = agent.predict(np.zeros(37, np.float32))
    assert a.shape == (8,) and np.all(np.abs(a) <= 1)


def test_a_pickled_model_entry_without_safe_replacement_is_refused(tmp_path):
    from agents.sb3 import SB3Agent
    src = ROOT / "agents" / "pretrained" / "sac"
    d = tmp_path / "m"
    d.mkdir()
    with zipfile.ZipFile(src / "model.zip") as zin, zipfile.ZipFile(d / "model.zip", "w") as zout:
        for item in zin.namelist():
            data = zin.read(item)
            if item == "data":
                meta = json.loads(data)
                meta["evil"] = {":type:": "<class 'function'>", ":serialized:": "gARLAS4="}
                data = json.dumps(meta).encode()
            zout.writestr(item, data)
    (d / "algo.txt").write_text("SAC\n")
    (d / "vecnormalize.npz").write_bytes((src / "vecnormalize.npz").read_bytes())
    with pytest.raises(ValueError, match="no safe replacement"):
        SB3Agent(d)
    os.remove(d / "vecnormalize.npz")
    with pytest.raises(ValueError):
        SB3Agent(d)


def test_evaluation_curve_and_best_model_are_written_during_training(tmp_path):
    out = tmp_path / "ev"
    r = _run("train", "--algo", "SAC", "--n-envs", "1", "--episode-seconds", "1", "--no-progress", "--terrain",
             "flat_rigid", "--timesteps", "300", "--eval-freq", "150", "--eval-episodes", "1", "--checkpoint-freq",
             "0", "--out", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    lines = [json.loads(x) for x in (out / "eval" / "curve.jsonl").read_text().splitlines()]
    assert [x["step"] for x in lines] == [150, 300] and all(np.isfinite(x["mean_reward"]) for x in lines)
    best = json.loads((out / "eval" / "best.json").read_text())
    assert best["mean_reward"] == max(x["mean_reward"] for x in lines)
    from stable_baselines3 import SAC
    SAC.load(str(out / "eval" / "best_model.zip"), device="cpu")
