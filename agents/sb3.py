"""SB3 models behind the shared ``predict`` interface, with their observation normaliser; safe loading and
atomic checkpoints.

Untrusted files.  An SB3 ``model.zip`` holds the network weights (``*.pth``, which SB3 reads with
``torch.load(weights_only=True)``: no code runs) and a JSON ``data`` file in which some entries (the policy
class, spaces, schedules, buffers of the last rollout) are cloudpickled: unpickling them can run code.
``SB3Agent`` (and ``safe_load``) never unpickles them: it reads the JSON, rebuilds every pickled entry it
knows from plain values (a Box from its shape and bounds, the algorithm's own MlpPolicy class, constant
schedules) and passes them to SB3 as ``custom_objects``, which SB3 then does not deserialize; an entry it
does not know is refused.  The observation normaliser is written as ``vecnormalize.npz`` (plain arrays,
``allow_pickle=False``).  Where pickle is still used: SB3's ``VecNormalize.save/load`` (``vecnormalize.pkl``)
and ``save_replay_buffer`` (``replay_buffer.pkl``), which ``train.py --resume`` reads (``load_checkpoint``):
resume only from checkpoints you wrote yourself; ``SB3Agent(folder, trust=True)`` uses SB3's plain loading.

Training: ``save_run`` writes a finished run, ``write_checkpoint`` / ``find_checkpoint`` / ``load_checkpoint``
the checkpoints, and ``MetricsToTB``, ``Checkpoints``, ``EvalCurve`` are the callbacks ``train.py`` uses.
"""
from __future__ import annotations

import json
import os
import pickle
import shutil
import time
import zipfile
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agents.base import as_batch

ALGOS = ("PPO", "SAC", "TD3")
NORM_FORMAT = "tracked-env-vecnormalize"
NORM_VERSION = 1


def algo_class(name: str):
    import stable_baselines3 as sb3
    if not isinstance(name, str) or name.upper() not in ALGOS:
        raise ValueError(f"algorithm = {name!r} is not supported; valid: {list(ALGOS)}")
    return getattr(sb3, name.upper())


# ---- observation normaliser without pickle ----------------------------------------------------------------
def save_normalizer(venv, path: "str | os.PathLike") -> None:
    """The statistics of a ``VecNormalize`` as plain arrays in ``path`` (.npz), written atomically."""
    path = Path(path)
    arrays = {"format": np.array(NORM_FORMAT), "version": np.array(NORM_VERSION),
              "obs_mean": venv.obs_rms.mean, "obs_var": venv.obs_rms.var, "obs_count": np.array(venv.obs_rms.count),
              "ret_mean": np.array(venv.ret_rms.mean), "ret_var": np.array(venv.ret_rms.var),
              "ret_count": np.array(venv.ret_rms.count), "clip_obs": np.array(venv.clip_obs),
              "clip_reward": np.array(venv.clip_reward), "epsilon": np.array(venv.epsilon),
              "gamma": np.array(venv.gamma), "norm_obs": np.array(venv.norm_obs),
              "norm_reward": np.array(venv.norm_reward)}
    from tracked_env.io_util import atomic_savez
    atomic_savez(path, **arrays)


def load_normalizer(path: "str | os.PathLike") -> dict:
    """The statistics written by ``save_normalizer``; a missing, truncated or foreign file raises ValueError."""
    from tracked_env.io_util import read_npz
    path = Path(path)
    d = read_npz(path, "normaliser")
    if str(d.get("format", "")) != NORM_FORMAT:
        raise ValueError(f"normaliser file {str(path)!r} is not a {NORM_FORMAT} file")
    if int(d.get("version", -1)) != NORM_VERSION:
        raise ValueError(f"normaliser file {str(path)!r} has version {int(d.get('version', -1))}; this tracked-env "
                         f"reads version {NORM_VERSION}")
    mean, var = np.asarray(d["obs_mean"], float), np.asarray(d["obs_var"], float)
    if mean.shape != var.shape or not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0)):
        raise ValueError(f"normaliser file {str(path)!r}: obs_mean / obs_var must be finite, of one shape, var >= 0")
    return {"mean": mean, "var": var, "clip_obs": float(d["clip_obs"]), "epsilon": float(d["epsilon"])}


# ---- SB3 model.zip without unpickling ---------------------------------------------------------------------
def _floats(text: str) -> np.ndarray:
    if not isinstance(text, str) or "..." in text:
        raise ValueError("not a complete array text")
    return np.array([float(t) for t in text.replace("[", " ").replace("]", " ").split()], dtype=np.float64)


def _box_from_json(key: str, entry: dict):
    """A Box from the readable fields SB3 writes beside the pickled space (shape, dtype, bounds as text)."""
    from gymnasium import spaces
    try:
        shape = entry["_shape"]
        shape = tuple(int(x) for x in (json.loads(shape) if isinstance(shape, str) else shape))
        lo, hi = _floats(entry["low"]), _floats(entry["high"])
        if lo.size != int(np.prod(shape)) or hi.size != lo.size or entry.get("dtype") != "float32":
            raise ValueError("bounds do not match the shape")
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"model.zip: {key} is not a float32 Box this loader can rebuild; load with trust=True "
                         "only if you trust the file") from None
    return spaces.Box(lo.reshape(shape).astype(np.float32), hi.reshape(shape).astype(np.float32), dtype=np.float32)


def safe_custom_objects(zip_path: "str | os.PathLike", algo: str) -> dict:
    """Plain replacements for every pickled entry of an SB3 ``model.zip`` (see the module docstring)."""
    from stable_baselines3.common.buffers import ReplayBuffer
    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit
    cls = algo_class(algo)
    try:
        with zipfile.ZipFile(zip_path) as z:
            data = json.loads(z.read("data"))
    except Exception as e:
        raise ValueError(f"model file {str(zip_path)!r} could not be loaded ({type(e).__name__}: {e})") from None
    out = {}
    for key, entry in data.items():
        if not (isinstance(entry, dict) and ":serialized:" in entry):
            continue
        if key in ("observation_space", "action_space"):
            out[key] = _box_from_json(key, entry)
        elif key == "policy_class":
            out[key] = cls.policy_aliases["MlpPolicy"]
        elif key in ("lr_schedule", "learning_rate", "clip_range", "clip_range_vf"):
            out[key] = _constant(0.0)
        elif key == "train_freq":
            out[key] = TrainFreq(1, TrainFrequencyUnit.STEP)
        elif key == "replay_buffer_class":
            out[key] = ReplayBuffer
        elif key in ("_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer",
                     "ep_success_buffer", "action_noise", "replay_buffer_kwargs", "rollout_buffer_class",
                     "rollout_buffer_kwargs"):
            out[key] = None
        else:
            raise ValueError(f"model file {str(zip_path)!r}: the pickled entry {key!r} has no safe replacement; "
                             "load it with trust=True only if you trust the file")
    return out


class _constant:
    """A picklable constant schedule."""

    def __init__(self, v: float):
        self.v = v

    def __call__(self, _progress: float) -> float:
        return self.v


def safe_load(zip_path: "str | os.PathLike", algo: str):
    """``algo.load`` without running code from the file (for prediction; not for resuming training)."""
    cls = algo_class(algo)
    custom = safe_custom_objects(zip_path, algo)
    try:
        return cls.load(str(zip_path), device="cpu", custom_objects=custom)
    except Exception as e:
        raise ValueError(f"model file {str(zip_path)!r} could not be loaded ({type(e).__name__}: {e})") from None


class SB3Agent:
    """A trained model (``model.zip``) and its observation normaliser (``vecnormalize.npz``, or with
    ``trust=True`` the pickled ``vecnormalize.pkl``) in a folder; ``predict`` as every controller."""

    def __init__(self, folder: "str | Path", algo: str | None = None, trust: bool = False):
        folder = Path(folder)
        zp = folder / "model.zip"
        if not zp.exists():
            raise ValueError(f"model file {str(zp)!r} does not exist")
        meta = folder / "algo.txt"
        algo = algo or (meta.read_text().strip() if meta.exists() else None)
        if algo is None:
            raise ValueError(f"{str(folder)!r}: no algo.txt; pass the algorithm name")
        cls = algo_class(algo)
        if trust:
            try:
                self.model = cls.load(str(zp), device="cpu")
            except Exception as e:
                raise ValueError(f"model file {str(zp)!r} could not be loaded ({type(e).__name__}: {e})") from None
        else:
            self.model = safe_load(zp, algo)
        self.obs_rms = None
        npz, pkl = folder / "vecnormalize.npz", folder / "vecnormalize.pkl"
        if npz.exists():
            n = load_normalizer(npz)
            self.mean, self.var, self.clip_obs, self.epsilon = n["mean"], n["var"], n["clip_obs"], n["epsilon"]
            self.obs_rms = True
        elif pkl.exists():
            if not trust:
                raise ValueError(f"{str(folder)!r} has only a pickled normaliser (vecnormalize.pkl); convert it with "
                                 "agents.sb3.save_normalizer or load with trust=True if you trust the file")
            try:
                with open(pkl, "rb") as f:
                    v = pickle.load(f)
            except Exception as e:
                raise ValueError(f"normaliser {str(pkl)!r} could not be loaded ({type(e).__name__}: {e})") from None
            self.mean, self.var, self.clip_obs, self.epsilon = v.obs_rms.mean, v.obs_rms.var, v.clip_obs, v.epsilon
            self.obs_rms = True
        n_obs = self.model.observation_space.shape[0]
        if self.obs_rms is not None and self.mean.shape != (n_obs,):
            raise ValueError(f"{str(folder)!r}: normaliser for {self.mean.shape} observations, model for ({n_obs},)")
        self.name = f"sb3_{algo.lower()}"

    def normalize(self, o: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return o
        return np.clip((o - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip_obs, self.clip_obs)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o, single = as_batch(obs)
        if o.shape[-1] != self.model.observation_space.shape[0]:
            raise ValueError(f"{self.name}.predict: observations of size {o.shape[-1]}, the model takes "
                             f"{self.model.observation_space.shape[0]}")
        a, state = self.model.predict(self.normalize(o).astype(np.float32), state=state,
                                      episode_start=episode_start, deterministic=deterministic)
        a = np.clip(a, -1, 1).astype(np.float32)
        return (a[0] if single else a), state


# ---- checkpoints that a kill cannot corrupt ----------------------------------------------------------------
MANIFEST = "latest.json"


def write_checkpoint(model, venv, folder: "str | Path", keep: int = 2) -> Path:
    """``folder/step_<n>/`` with model.zip, vecnormalize.pkl + .npz, replay_buffer.pkl (off-policy models),
    then ``folder/latest.json`` pointing at it.  The step folder is filled under a temporary name and
    renamed when complete, the manifest is replaced atomically after that: a process killed at any moment
    leaves the previous complete checkpoint as the manifest's target.  Keeps the newest ``keep``."""
    from tracked_env.io_util import atomic_write_text
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    step = int(model.num_timesteps)
    final = folder / f"step_{step:010d}"
    tmp = folder / f".tmp-step_{step:010d}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    model.save(str(tmp / "model.zip"))
    venv.save(str(tmp / "vecnormalize.pkl"))
    save_normalizer(venv, tmp / "vecnormalize.npz")
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        model.save_replay_buffer(str(tmp / "replay_buffer.pkl"))
    for p in tmp.iterdir():
        with open(p, "rb") as f:
            os.fsync(f.fileno())
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    atomic_write_text(str(folder / MANIFEST), json.dumps({"step": step, "dir": final.name}) + "\n")
    done = sorted(p for p in folder.glob("step_*") if p.is_dir())
    for old in done[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def find_checkpoint(path: "str | Path") -> Path:
    """A checkpoint folder from a checkpoint folder, a checkpoints/ folder or a run folder (its manifest),
    or a legacy ``*.zip``; ValueError when there is none complete."""
    p = Path(path)
    if p.is_file() and p.suffix == ".zip":
        return p
    for base in (p, p / "checkpoints"):
        m = base / MANIFEST
        if m.is_file():
            try:
                d = json.loads(m.read_text())
                target = base / d["dir"]
            except (ValueError, KeyError, TypeError):
                raise ValueError(f"checkpoint manifest {str(m)!r} is unreadable") from None
            if (target / "model.zip").is_file():
                return target
            raise ValueError(f"checkpoint manifest {str(m)!r} points at {str(target)!r}, which is incomplete")
    if (p / "model.zip").is_file():
        return p
    raise ValueError(f"--resume {str(path)!r}: no complete checkpoint there (no {MANIFEST}, no model.zip)")


def checkpoint_files(ckpt: Path) -> tuple[Path, Path, Path]:
    """(model.zip, vecnormalize.pkl, replay_buffer.pkl) of a ``write_checkpoint`` folder, or of a legacy SB3
    ``CheckpointCallback`` .zip with its files beside it."""
    if ckpt.is_dir():
        return ckpt / "model.zip", ckpt / "vecnormalize.pkl", ckpt / "replay_buffer.pkl"
    vn = ckpt.parent / ckpt.name.replace("rl_model_", "rl_model_vecnormalize_").replace(".zip", ".pkl")
    rb = ckpt.parent / ckpt.name.replace("rl_model_", "rl_model_replay_buffer_").replace(".zip", ".pkl")
    return ckpt, vn, rb


def load_checkpoint(ckpt: "str | Path", venv, algo: str):
    """(model, normalised venv) to resume training from ``ckpt`` (see ``find_checkpoint``): SB3's pickled
    loading, so only for checkpoints you wrote yourself.  Any error of the files propagates."""
    from stable_baselines3.common.vec_env import VecNormalize
    zp, vn_path, rb = checkpoint_files(Path(ckpt))
    venv = VecNormalize.load(str(vn_path), venv) if vn_path.exists() else VecNormalize(venv)
    model = algo_class(algo).load(str(zp), env=venv, device="cpu")
    if hasattr(model, "load_replay_buffer") and rb.exists():
        model.load_replay_buffer(str(rb))
    return model, venv


def save_run(model, venv, out: "str | Path", algo: str, config: dict) -> None:
    """model.zip, vecnormalize.pkl / .npz, algo.txt and train_config.json in ``out``, each written atomically."""
    from tracked_env.io_util import atomic_write_text
    out = Path(out)
    tmp = out / ".tmp-model.zip"
    model.save(str(tmp))
    os.replace(tmp, out / "model.zip")
    tmpv = out / ".tmp-vecnormalize.pkl"
    venv.save(str(tmpv))
    os.replace(tmpv, out / "vecnormalize.pkl")
    save_normalizer(venv, out / "vecnormalize.npz")
    atomic_write_text(str(out / "algo.txt"), algo + "\n")
    atomic_write_text(str(out / "train_config.json"), json.dumps(config, indent=1))


# ---- training callbacks -----------------------------------------------------------------------------------
ISO_KEYS = ("a_v", "a_w_z", "a_w_pitch", "a_w_roll", "pitch_rms_rad", "roll_rms_rad")


class MetricsToTB(BaseCallback):
    """ISO 2631 episode metrics into the logger (TensorBoard) and a wall-clock budget: training stops after
    ``t_end`` (``time.time()`` seconds; 0: no limit)."""

    def __init__(self, t_end: float):
        super().__init__()
        self.t_end = t_end

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            m = info.get("episode_metrics")
            if m:
                for k in ISO_KEYS:
                    self.logger.record_mean(f"iso/{k}", m[k])
        return not (self.t_end and time.time() > self.t_end)


class StopOnSignal(BaseCallback):
    """Ctrl-C (SIGINT) ends training at the next env step, cleanly: the handler only sets a flag that
    ``_on_step`` returns (SB3 stops the rollout and ``learn`` returns), so the signal cannot land in the
    middle of a kernel compilation, a torch op or a checkpoint write.  A second Ctrl-C raises
    ``KeyboardInterrupt`` as usual.  Use as a context manager around ``learn``: the previous handler is put
    back on exit; ``interrupted`` tells whether the signal came."""

    def __init__(self):
        super().__init__()
        self.interrupted = False
        self._old = None

    def _handler(self, signum, frame):
        if self.interrupted:
            raise KeyboardInterrupt
        self.interrupted = True

    def __enter__(self):
        import signal
        self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        import signal
        signal.signal(signal.SIGINT, self._old)
        return False

    def _on_step(self) -> bool:
        return not self.interrupted


class Checkpoints(BaseCallback):
    """``write_checkpoint`` into ``folder`` every ``freq`` env steps, at the end of a rollout (SAC / TD3: every
    step; PPO: every n_steps), complete or not there at all."""

    def __init__(self, freq: int, folder: "str | Path"):
        super().__init__()
        self.freq, self.folder, self.next = freq, Path(folder), None

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        # at the end of a rollout the replay buffer holds every transition counted in num_timesteps
        if self.next is None:
            self.next = (self.num_timesteps // self.freq + 1) * self.freq
        if self.num_timesteps >= self.next:
            write_checkpoint(self.model, self.model.get_env(), self.folder)
            self.next = (self.num_timesteps // self.freq + 1) * self.freq


class EvalCurve(BaseCallback):
    """``callback_after_eval`` of SB3's ``EvalCallback``: after each evaluation one line (step, mean held-out
    reward, episodes) appended to ``folder/curve.jsonl`` (a run killed mid-line leaves a partial last line,
    which readers skip), and the best model saved atomically as ``folder/best_model.zip`` + ``best.json``."""

    def __init__(self, folder: "str | Path"):
        super().__init__()
        self.folder = Path(folder)

    def _on_step(self) -> bool:
        from tracked_env.io_util import atomic_write_text
        p = self.parent
        ev = self.folder
        ev.mkdir(exist_ok=True)
        rec = {"step": int(self.num_timesteps), "mean_reward": float(p.last_mean_reward),
               "episodes": int(p.n_eval_episodes)}
        line = json.dumps(rec)
        with open(ev / "curve.jsonl", "a") as f:
            f.write(line + "\n")
            f.flush()
            os.fsync(f.fileno())
        if p.last_mean_reward >= p.best_mean_reward:
            tmp = ev / ".tmp-best_model.zip"
            self.model.save(str(tmp))
            os.replace(tmp, ev / "best_model.zip")
            atomic_write_text(str(ev / "best.json"), line + "\n")
        return True
