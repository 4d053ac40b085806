"""tracked-env: train active-suspension policies, evaluate controllers, reproduce the passive-vs-active study.

    python train.py compare --out out/compare          the headless passive / skyhook / SB3 comparison
    python train.py train --algo SAC --timesteps 200000 --out runs/sac
    python train.py evaluate --controllers passive skyhook sb3:agents/pretrained/sac --out out/eval
    python train.py sweep --algo PPO --trials 8 --out runs/sweep   Ray Tune sweep (pip install -e ".[ray]")
    python train.py validate                            the simulator against Bekker / Wong
    python train.py obstacle --out out/obstacle         the six-obstacle rigid street, pitch plot

Every subcommand's arguments are one typed dataclass below; ``python train.py SUBCOMMAND --help`` lists them.
The evaluation (episodes, confidence intervals, output files) is ``agents/evaluate.py``; SB3 model loading,
checkpoints and the training callbacks are ``agents/sb3.py``; the report and figures ``agents/report.py``.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

TRAIN_PRESETS = ("sandy_loam", "mixed_offroad", "driving_area", "rigid_rough", "snow")
COMPARE_PRESETS = ("driving_area", "sandy_loam", "mixed_offroad")
PRETRAINED = Path(__file__).resolve().parent / "agents" / "pretrained" / "sac"
PRETRAINED_PPO = Path(__file__).resolve().parent / "agents" / "pretrained" / "ppo"


def h(text: str, **kw):
    """A dataclass field with its help text."""
    return field(metadata={"help": text}, **kw)


@dataclass
class TrainArgs:
    """Train PPO, SAC or TD3 on TrackedVehicle-v0 with VecNormalize, held-out evaluation, checkpoints,
    TensorBoard logs (with the ISO 2631 episode metrics), a clean save on Ctrl-C and resume."""
    algo: str = h("SB3 algorithm: PPO, SAC or TD3", default="SAC")
    timesteps: int = h("environment steps to train for", default=200_000)
    n_envs: int = h("parallel environments (0: the value in agents/hyperparams.yml)", default=0)
    vec_env: str = h("batched: all envs in one numba call (tracked_env.sb3_vec.TrackedVecEnv); dummy: SB3's "
                     "DummyVecEnv of single envs", default="batched")
    episodes_per_terrain: int = h("batched: episodes each terrain draw serves (a draw costs 0.2-0.6 s, as much "
                                  "as ~1500 env steps; fresh soil every episode)", default=4)
    seed: int = h("random seed (policy, environments, terrain train stream)", default=0)
    terrain: list = h("terrain presets to train on (one drawn per episode, train seed stream)",
                      default_factory=lambda: list(TRAIN_PRESETS))
    episode_seconds: float = h("episode length [s]", default=20.0)
    target_speed: float = h("driving speed [m/s]", default=5.0)
    out: str = h("output folder (model.zip, vecnormalize.pkl, checkpoints/, tb/, eval/)", default="runs/sac")
    eval_freq: int = h("evaluate on held-out (test stream) terrains every this many steps (0: never)", default=20_000)
    eval_episodes: int = h("episodes per evaluation", default=4)
    checkpoint_freq: int = h("save a checkpoint every this many steps (0: never)", default=20_000)
    resume: str = h("resume from a run folder or its checkpoints/ (the newest complete checkpoint), a step_* "
                    "checkpoint folder, or a legacy checkpoint .zip", default="")
    progress: bool = h("show a progress bar", default=True)
    max_minutes: float = h("stop (and save) after this much wall time [min] (0: no limit)", default=0.0)


@dataclass
class EvalArgs:
    """Controllers x held-out terrains x episodes -> episodes.csv, summary.json (mean, 95 % CI), table.md."""
    controllers: list = h("controllers: passive, skyhook, skyhook_modal, groundhook, hybrid, preview, lqr (the "
                          "classical ones NAME:STUDY.json: the gains of another tuning study), sb3:FOLDER (a "
                          "train.py output)",
                          default_factory=lambda: ["passive", "skyhook", f"sb3:{PRETRAINED_PPO}",
                                                   f"sb3:{PRETRAINED}"])
    terrain: list = h("terrain presets (test seed stream: never the training draws)",
                      default_factory=lambda: list(COMPARE_PRESETS))
    episodes: int = h("episodes per preset and controller (the same terrain draws for every controller)", default=4)
    episode_seconds: float = h("episode length [s]", default=20.0)
    target_speed: float = h("driving speed [m/s]", default=5.0)
    seed: int = h("seed of the test terrain draws", default=1000)
    out: str = h("output folder", default="out/eval")
    video: str = h("also write one MP4 per controller and terrain (episode 0, real time) to this folder "
                   "(agents/video.py; pip install -e \".[video]\"); empty: none", default="")


@dataclass
class CompareArgs(EvalArgs):
    """The headless passive-vs-active comparison: summary.json, report.md, improvement / time-series / PSD
    figures."""
    train: bool = h("train a fresh SAC policy first (with --timesteps) instead of the shipped one", default=False)
    timesteps: int = h("training steps when --train is given", default=100_000)
    out: str = h("output folder: summary.json, report.md, PNG figures", default="out/compare")
    backend: str = h("serial: episodes one after another here; ray: one Ray task per (controller, terrain, "
                     "episode), the same results (needs the extra: pip install -e '.[ray]')", default="serial")
    address: str = h("--backend ray: a Ray cluster HOST:PORT or auto (empty: a local Ray instance)", default="")


@dataclass
class SweepArgs:
    """A hyper-parameter sweep on Ray Tune (agents/sweep.py): Optuna search, ASHA early stopping on the
    validation set, DIR/trials.csv + trials.md, the best trial's model in DIR/best_model (needs the extra:
    pip install -e '.[ray]')."""
    algo: str = h("SB3 algorithm: PPO, SAC or TD3", default="PPO")
    trials: int = h("trials (samples of the search space; with grid entries: repeats of the grid)", default=8)
    timesteps: int = h("environment steps per trial (ASHA may stop a trial earlier)", default=50_000)
    out: str = h("output folder: trials.csv, trials.md, best_model/, best.json, sweep.json, tune/ (Ray Tune's "
                 "experiment)", default="runs/sweep")
    space: str = h("search-space YAML file (empty: agents/search_space.yml)", default="")
    address: str = h("Ray cluster to run on: HOST:PORT or auto (empty: start a local Ray instance)", default="")
    cpus_per_trial: int = h("CPUs each trial reserves (numba and torch threads of the trial)", default=1)
    num_cpus: int = h("CPUs of the local Ray instance (0: all cores)", default=0)
    max_concurrent: int = h("trials running at once (0: as many as the CPUs allow)", default=0)
    report_every: int = h("env steps between validations / checkpoints (0: timesteps / 4)", default=0)
    metric: str = h("what the searcher and ASHA optimise: val_reward (max) or a_v (min), on the validation set",
                    default="val_reward")
    searcher: str = h("optuna (random search if Optuna is not installed) or random", default="optuna")
    asha: bool = h("ASHA early stopping (grace period: one report, halving rate 2)", default=True)
    max_failures: int = h("restarts of a failed trial from its last checkpoint before it counts as failed",
                          default=2)
    resume: bool = h("continue the sweep in --out (the same arguments)", default=False)
    seed: int = h("random seed (searcher; every trial's policy, environments and training draws)", default=0)
    terrain: list = h("terrain presets to train on (train seed stream)", default_factory=lambda: list(TRAIN_PRESETS))
    val_terrain: list = h("validation presets (test seed stream at --val-seed)",
                          default_factory=lambda: list(COMPARE_PRESETS))
    val_episodes: int = h("validation episodes per preset", default=2)
    val_seed: int = h("seed of the validation draws (not compare's 1000, not train's evaluation 10000 + seed)",
                      default=5000)
    episode_seconds: float = h("episode length [s]", default=20.0)
    target_speed: float = h("driving speed [m/s]", default=5.0)
    episodes_per_terrain: int = h("episodes each training terrain draw serves (batched env)", default=4)


@dataclass
class ValidateArgs:
    """The simulator against Bekker's and Wong's analytic results, for every named soil."""
    json: str = h("also write the numbers to this JSON file", default="")


@dataclass
class ObstacleArgs:
    """The model's validation run: the rigid street with six obstacles at constant speed."""
    out: str = h("output folder", default="out/obstacle")
    speed: float = h("commanded speed [m/s], 0.5..20", default=3.0)


def _add(parser: argparse.ArgumentParser, cls) -> None:
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        helptext = f"{f.metadata.get('help', '')} (default: {default})"
        name = "--" + f.name.replace("_", "-")
        if isinstance(default, bool):
            parser.add_argument(name, dest=f.name, action=argparse.BooleanOptionalAction, default=default,
                                help=helptext)
        elif isinstance(default, list):
            parser.add_argument(name, dest=f.name, nargs="+", default=default, help=helptext)
        else:
            parser.add_argument(name, dest=f.name, type=type(default), default=default, help=helptext)


def _fail(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


# ---- argument checks: the first invalid argument as a message, None when all are valid -----------------
def _check_common(a) -> str | None:
    """The arguments every command with episodes shares: ranges as the env's."""
    if not (math.isfinite(a.episode_seconds) and 0.1 <= a.episode_seconds <= 3600):
        return f"--episode-seconds {a.episode_seconds} must be in [0.1, 3600] s"
    if not (math.isfinite(a.target_speed) and 0 <= a.target_speed <= 20):
        return f"--target-speed {a.target_speed} must be in [0, 20] m/s"
    if not 0 <= a.seed < 2 ** 62:
        return f"--seed {a.seed} must be in [0, 2**62)"
    return None


def _check_eval_args(a: EvalArgs) -> str | None:
    from terrains import PRESETS
    for p in a.terrain:
        if p not in PRESETS:
            return f"--terrain {p!r} is not a preset; valid: {sorted(PRESETS)}"
    if a.episodes < 1:
        return f"--episodes {a.episodes} must be >= 1"
    if a.video:
        from agents.video import check_video_dir, check_video_support
        try:
            check_video_support()
            check_video_dir(a.video)
        except ValueError as e:
            return str(e)
    return _check_common(a)


def _check_train_args(a: TrainArgs) -> str | None:
    """The first invalid training argument as a message (``a.algo`` upper-cased in place), else None."""
    from agents.sb3 import ALGOS
    a.algo = a.algo.upper()
    if a.algo not in ALGOS:
        return f"--algo {a.algo!r} is not supported; valid: {list(ALGOS)}"
    from terrains import PRESETS
    for p in a.terrain:
        if p not in PRESETS:
            return f"--terrain {p!r} is not a preset; valid: {sorted(PRESETS)}"
    if a.timesteps < 1:
        return f"--timesteps {a.timesteps} must be >= 1"
    err = _check_common(a)
    if err:
        return err
    for name in ("eval_freq", "checkpoint_freq"):
        if getattr(a, name) < 0:
            return f"--{name.replace('_', '-')} {getattr(a, name)} must be >= 0 (0: never)"
    if a.eval_episodes < 1:
        return f"--eval-episodes {a.eval_episodes} must be >= 1"
    if not (math.isfinite(a.max_minutes) and a.max_minutes >= 0):
        return f"--max-minutes {a.max_minutes} must be >= 0 (0: no limit)"
    if not 1 <= a.episodes_per_terrain <= 10 ** 6:
        return f"--episodes-per-terrain {a.episodes_per_terrain} must be in [1, 1000000]"
    if a.vec_env not in ("batched", "dummy"):
        return f"--vec-env {a.vec_env!r}; valid: batched, dummy"
    if a.n_envs < 0 or a.n_envs > 4096:
        return f"--n-envs {a.n_envs} must be in [0, 4096] (0: the value in agents/hyperparams.yml)"
    return None


# ---- environments -----------------------------------------------------------------------------------------
def make_vec_env(kind: str, n_envs: int, terrain, split: str, seed: int, episode_seconds: float,
                 target_speed: float, episodes_per_terrain: int | None = None):
    """A monitored SB3 VecEnv of ``n_envs`` TrackedVehicle-v0 sub-envs with episode metrics in the infos."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor
    if kind == "batched":
        from tracked_env.sb3_vec import TrackedVecEnv
        venv = VecMonitor(TrackedVecEnv(n_envs, terrain=list(terrain), split=split, terrain_seed=seed,
                                        episode_seconds=episode_seconds, target_speed=target_speed,
                                        episodes_per_terrain=episodes_per_terrain))
    else:
        venv = DummyVecEnv([make_env(terrain, split, seed + i, episode_seconds, target_speed)
                            for i in range(n_envs)])
    venv.seed(seed)
    return venv


def make_env(terrain, split: str, seed: int, episode_seconds: float, target_speed: float):
    """A thunk building one monitored TrackedVehicle-v0 with episode metrics."""
    def thunk():
        import gymnasium as gym
        from stable_baselines3.common.monitor import Monitor
        import tracked_env  # noqa: F401
        from tracked_env.wrappers import EpisodeMetrics
        env = gym.make("TrackedVehicle-v0", terrain=list(terrain), split=split, terrain_seed=seed,
                       episode_seconds=episode_seconds, target_speed=target_speed)
        return Monitor(EpisodeMetrics(env))
    return thunk


# ---- training ------------------------------------------------------------------------------------------------
def _hyperparams(algo: str) -> dict:
    import yaml
    with open(Path(__file__).resolve().parent / "agents" / "hyperparams.yml") as f:
        hp = yaml.safe_load(f)
    return dict(hp[algo])


def _new_model(a: TrainArgs, hp: dict, venv, out: Path):
    """A fresh model of ``a.algo`` with the hyper-parameters ``hp`` on a new VecNormalize of ``venv``."""
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import VecNormalize
    from agents.sb3 import algo_class
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=hp.get("gamma", 0.99))
    policy = hp.pop("policy")
    sigma = hp.pop("action_noise_sigma", None)
    if sigma is not None:
        hp["action_noise"] = NormalActionNoise(np.zeros(8), sigma * np.ones(8))
    tb = str(out / "tb")
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        tb = None
    model = algo_class(a.algo)(policy, venv, seed=a.seed, verbose=0, device="cpu", tensorboard_log=tb, **hp)
    return model, venv


def _callbacks(a: TrainArgs, n_envs: int, out: Path) -> list:
    """The wall-clock budget and TensorBoard metrics, checkpoints, held-out evaluation (as ``a`` asks)."""
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.vec_env import VecNormalize
    from agents.sb3 import Checkpoints, EvalCurve, MetricsToTB
    cbs = [MetricsToTB(time.time() + 60 * a.max_minutes if a.max_minutes > 0 else 0)]
    if a.checkpoint_freq > 0:
        cbs.append(Checkpoints(a.checkpoint_freq, out / "checkpoints"))
    if a.eval_freq > 0:
        eval_env = VecNormalize(make_vec_env(a.vec_env, 1, a.terrain, "test", 10_000 + a.seed, a.episode_seconds,
                                             a.target_speed), training=False, norm_reward=False)
        cbs.append(EvalCallback(eval_env, n_eval_episodes=a.eval_episodes, eval_freq=max(1, a.eval_freq // n_envs),
                                callback_after_eval=EvalCurve(out / "eval"), deterministic=True, verbose=0))
    return cbs


def train(a: TrainArgs) -> int:
    err = _check_train_args(a)
    if err:
        return _fail(err)
    from agents.sb3 import StopOnSignal, find_checkpoint, load_checkpoint, save_run
    ckpt = None
    if a.resume:
        try:
            ckpt = find_checkpoint(a.resume)
        except ValueError as e:
            return _fail(str(e))
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    torch.set_num_threads(max(1, (os.cpu_count() or 2) // 2))
    hp = _hyperparams(a.algo)
    n_envs = a.n_envs or int(hp.pop("n_envs", 1))
    hp.pop("n_envs", None)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    venv = make_vec_env(a.vec_env, n_envs, a.terrain, "train", a.seed, a.episode_seconds, a.target_speed,
                        a.episodes_per_terrain)
    if ckpt is not None:
        try:
            model, venv = load_checkpoint(ckpt, venv, a.algo)
        except Exception as e:
            return _fail(f"--resume {a.resume!r}: the checkpoint could not be loaded ({type(e).__name__}: {e})")
    else:
        model, venv = _new_model(a, hp, venv, out)
    stop = StopOnSignal()
    callbacks = CallbackList([stop] + _callbacks(a, n_envs, out))
    t0 = time.time()
    interrupted = False
    with stop:
        # the line a supervisor (tests/agents/test_agents.py) waits for: from here Ctrl-C saves the model
        print(f"training {a.algo} for {a.timesteps} steps (Ctrl-C saves the model)", file=sys.stderr, flush=True)
        try:
            model.learn(total_timesteps=a.timesteps, callback=callbacks, reset_num_timesteps=ckpt is None,
                        progress_bar=a.progress, tb_log_name=a.algo)
        except KeyboardInterrupt:
            interrupted = True                                   # a second Ctrl-C: out of wherever it was
    if interrupted or stop.interrupted:
        print("interrupted: saving the model as it is", file=sys.stderr)
    save_run(model, venv, out, a.algo, dataclasses.asdict(a))
    print(f"trained {a.algo} for {model.num_timesteps} steps in {time.time() - t0:.0f} s; saved {out / 'model.zip'}")
    return 0


# ---- evaluation -------------------------------------------------------------------------------------------
def evaluate(a: EvalArgs) -> int:
    from agents.evaluate import load_controllers, run_episodes, summarize, write_outputs
    err = _check_eval_args(a)
    if err:
        return _fail(err)
    try:
        controllers = load_controllers(a.controllers)
    except ValueError as e:
        return _fail(str(e))
    rows, _ = run_episodes(controllers, a.terrain, a.episodes, a.seed, a.episode_seconds, a.target_speed)
    summary = summarize(rows, list(controllers))
    write_outputs(Path(a.out), rows, summary)
    print(Path(a.out, "table.md").read_text())
    if a.video:
        from agents.video import record_videos
        for p in record_videos(controllers, a.terrain, a.seed, a.episode_seconds, a.target_speed, a.video):
            print(f"wrote {p}")
    return 0


def compare(a: CompareArgs) -> int:
    from agents.evaluate import load_controllers, run_episodes, summarize, write_outputs
    err = _check_eval_args(a)
    if err:
        return _fail(err)
    if a.backend not in ("serial", "ray"):
        return _fail(f"--backend {a.backend!r}; valid: serial, ray")
    if a.address and a.backend != "ray":
        return _fail("--address is for --backend ray")
    specs = list(a.controllers)
    if a.train:
        folder = Path(a.out) / "sac"
        rc = train(TrainArgs(algo="SAC", timesteps=a.timesteps, out=str(folder), progress=False, eval_freq=0,
                             checkpoint_freq=0, episode_seconds=a.episode_seconds, target_speed=a.target_speed))
        if rc:
            return rc
        specs = [s if not s.startswith("sb3:") else f"sb3:{folder}" for s in specs]
    try:
        controllers = load_controllers(specs)
    except ValueError as e:
        return _fail(str(e))
    t0 = time.time()
    rows, traces = run_episodes(controllers, a.terrain, a.episodes, a.seed, a.episode_seconds, a.target_speed,
                                record=True, backend=a.backend, address=a.address)
    summary = summarize(rows, list(controllers))
    out = Path(a.out)
    write_outputs(out, rows, summary)
    from agents.report import write_report
    write_report(out, summary, traces, a, time.time() - t0)
    print((out / "report.md").read_text())
    if a.video:
        from agents.video import record_videos
        for p in record_videos(controllers, a.terrain, a.seed, a.episode_seconds, a.target_speed, a.video):
            print(f"wrote {p}")
    return 0


def sweep(a: SweepArgs) -> int:
    from agents.sweep import run
    return run(a)


def validate(a: ValidateArgs) -> int:
    from tracked_env.validate import main as vmain
    return vmain(["--json", a.json] if a.json else [])


def obstacle(a: ObstacleArgs) -> int:
    from tracked_env import scenarios
    from tracked_env.io_util import atomic_write_text
    from tracked_env.plots import pitch_plot
    try:
        r = scenarios.obstacle_course(speed_mps=a.speed)
    except ValueError as e:
        return _fail(str(e))
    out = Path(a.out)
    png = pitch_plot(r, out / "pitch.png")
    atomic_write_text(str(out / "obstacle_course.json"), json.dumps(r))
    p = np.degrees(r["pitch_rad"])
    print(f"obstacle course at {a.speed} m/s: pitch {p.min():+.1f} .. {p.max():+.1f} deg, "
          f"diverged={r['diverged']}; wrote {png} and {out / 'obstacle_course.json'}")
    return 0


COMMANDS = {"train": (TrainArgs, train, "train an SB3 policy"),
            "evaluate": (EvalArgs, evaluate, "controllers x held-out terrains -> CSV, JSON, Markdown"),
            "compare": (CompareArgs, compare, "the passive-vs-active comparison with report and figures"),
            "sweep": (SweepArgs, sweep, "a hyper-parameter sweep on Ray Tune (local or a cluster)"),
            "validate": (ValidateArgs, validate, "the simulator against Bekker / Wong"),
            "obstacle": (ObstacleArgs, obstacle, "the six-obstacle rigid street")}


def _dispatch(ns) -> int:
    cls, run, _ = COMMANDS[ns.cmd]
    return run(cls(**{k: v for k, v in vars(ns).items() if k != "cmd"}))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python train.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name, (cls, _, text) in COMMANDS.items():
        _add(sub.add_parser(name, help=text, description=(cls.__doc__ or text)), cls)
    ns = ap.parse_args(argv)
    if getattr(ns, "out", None):
        try:
            Path(ns.out).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            return _fail(f"--out {ns.out!r} cannot be created ({e.strerror})")
    try:
        return _dispatch(ns)
    except ValueError as e:           # invalid input found below the CLI checks: the message, not a traceback
        return _fail(str(e))


if __name__ == "__main__":
    raise SystemExit(main())
