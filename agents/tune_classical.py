"""Tune the classical controllers on TRAINING terrains only and record the study: ``python -m agents.tune_classical``.

Grid search: every candidate drives the same training-stream terrain draws (presets ``TRAIN``, ``--episodes``
each, ``--seconds`` s at 5 m/s, terrain seed 7); the objective is the mean vibration total value a_v
(ISO 2631-1, at the floor).  Skyhook, modal skyhook, groundhook and hybrid are searched on their own grids; the
preview controller's skyhook feedback is the skyhook optimum, its feed-forward gain and lead on a grid; the LQR's
effort and travel weights and its Kalman filter's noise levels on a grid (``agents.lqr``).  Where
the best candidate's value of a parameter is the largest tried, that value doubled (the others the best's) is
tried too, up to ``EXTEND`` times per parameter, so the optimum is not at the grid's upper edge.  Every
trial (controller, parameters, objective, a_v per episode, mean actuator power, the commit it ran at), the
choice per controller, the commit of the last run, ``schema_version`` and ``vehicle_digest`` (``agents.study``)
go to ``--out`` (default ``agents/classical_study.json``).  Bad arguments: a message and exit 2.
"""
from __future__ import annotations

import argparse
import itertools
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from agents.study import SCHEMA_VERSION, STUDY_FILE, vehicle_digest

TRAIN = ("sandy_loam", "mixed_offroad", "driving_area")
TERRAIN_SEED = 7
EXTEND = 3
UPPER = {"alpha": 1.0}    # the valid upper bound of a parameter an extension stops at
GRIDS = {
    "skyhook": {"c_sky": (0.0, 1000.0, 2000.0, 4000.0, 6000.0, 8000.0)},
    "skyhook_modal": {"c_heave": (0.0, 20000.0, 40000.0), "c_pitch": (0.0, 10000.0, 30000.0),
                      "c_roll": (0.0, 5000.0, 15000.0)},
    "groundhook": {"c_gnd": (0.0, 500.0, 1000.0, 2000.0)},
    "hybrid": {"c_hyb": (2000.0, 4000.0, 8000.0), "alpha": (0.25, 0.5, 0.75)},
    "preview": {"k_ff": (0.0, 2000.0, 3000.0, 4500.0), "t_lead": (0.0, 0.04),                   # c_sky: skyhook's
                "t_mean": (0.5, 1.0)},
    # effort weight, travel weight [1/s^4], the Kalman filter's process / measurement noise (agents.lqr)
    "lqr": {"rho": (0.1, 0.3, 1.0), "q_travel": (0.0, 1e4, 1e5), "w": (1e-4, 1e-2), "v": (0.1, 1.0)},
}


def make(name: str, params: dict):
    from agents.groundhook import GroundhookController, HybridController
    from agents.lqr import LQRController
    from agents.preview import PreviewController
    from agents.skyhook import ModalSkyhookController, SkyhookController
    cls = {"skyhook": SkyhookController, "skyhook_modal": ModalSkyhookController, "groundhook": GroundhookController,
           "hybrid": HybridController, "preview": PreviewController, "lqr": LQRController}[name]
    return cls(**params)


def episodes(ctl, presets, n_episodes: int, seconds: float) -> list[dict]:
    """Episode metrics (with ``actuator_power_w``) of ``ctl`` on the training draws."""
    import gymnasium as gym
    import tracked_env  # noqa: F401
    from agents.evaluate import actuator_power
    from tracked_env.wrappers import EpisodeMetrics
    out = []
    for preset in presets:
        for ep in range(n_episodes):
            env = EpisodeMetrics(gym.make("TrackedVehicle-v0", terrain=preset, split="train",
                                          terrain_seed=TERRAIN_SEED, episode_seconds=seconds,
                                          **getattr(ctl, "env_kwargs", {})))
            obs, _ = env.reset(seed=ep)
            start, done = np.ones((1,), bool), False
            while not done:
                a, _ = ctl.predict(obs, episode_start=start)
                start = np.zeros((1,), bool)
                obs, r, term, trunc, info = env.step(a)
                done = term or trunc
            m = dict(info["episode_metrics"])
            m["actuator_power_w"] = actuator_power(m)
            out.append(m)
            env.close()
    return out


def _extension(grid: dict, scored: list) -> list[dict]:
    """The best candidate with each of its parameters that is the largest tried (and > 0) doubled."""
    best = min(scored, key=lambda x: x[0])[1]
    out = []
    for key in grid:
        top = max(p[key] for _, p in scored)
        new = min(2.0 * top, UPPER.get(key, np.inf))
        if best[key] == top and new > top:
            out.append(dict(best, **{key: new}))
    return out


def _setup(presets, n_episodes: int, seconds: float) -> dict:
    return {"presets": list(presets), "episodes": int(n_episodes), "seconds": float(seconds),
            "terrain_seed": TERRAIN_SEED, "split": "train"}


def _commit() -> str:
    try:
        r = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True,
                           timeout=10)
        return r.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def run(out: Path, presets, n_episodes: int, seconds: float, max_per_controller: int, only=None) -> dict:
    """Tune every controller of ``GRIDS`` (``only``: just those, their trials and choices replacing theirs in
    the valid study at ``out``, which must have been tuned with the same presets, episodes and seconds)."""
    t0 = time.time()
    trials, best, old, commit = [], {}, None, _commit()
    if only:
        from agents.study import load_study
        old = load_study(out)
        if old["setup"] != _setup(presets, n_episodes, seconds):
            raise ValueError(f"tuning study {out}: setup = {old['setup']} differs from this run's "
                             f"{_setup(presets, n_episodes, seconds)}; tune every controller instead of --only")
        trials = [t for t in old["trials"] if t["controller"] not in only]
        best = {k: v for k, v in old["best"].items() if k not in only}
    for name, grid in GRIDS.items():
        if only and name not in only:
            continue
        cands = [dict(zip(grid, v)) for v in itertools.product(*grid.values())][:max_per_controller]
        scored, extended = [], 0
        while cands:
            params = cands.pop(0)
            if name == "preview":
                params = dict(params, c_sky=float(best["skyhook"]["c_sky"]))
            ms = episodes(make(name, params), presets, n_episodes, seconds)
            obj = float(np.mean([m["a_v"] for m in ms]))
            trials.append({"controller": name, "params": params, "objective_a_v": obj, "commit": commit,
                           "a_v": [m["a_v"] for m in ms],
                           "actuator_power_w": float(np.mean([m["actuator_power_w"] for m in ms]))})
            scored.append((obj, params))
            print(f"{name} {params}: a_v {obj:.4f}", flush=True)
            if not cands and extended < EXTEND * len(grid) and len(scored) > 1:
                cands = _extension(grid, scored)
                extended += len(cands)
        best[name] = min(scored, key=lambda x: x[0])[1]
    seconds_used = time.time() - t0 + (old["seconds_used"] if old else 0.0)
    rec = {
        "schema_version": SCHEMA_VERSION, "vehicle_digest": vehicle_digest(), "commit": commit,
        "setup": _setup(presets, n_episodes, seconds), "seconds_used": seconds_used,
        "how": (f"grid search on the training seed stream (split='train', terrain_seed={TERRAIN_SEED}; presets "
                f"{list(presets)}, {n_episodes} episodes each, {seconds:g} s at 5 m/s), objective: mean a_v "
                f"[m/s^2]; preview's c_sky = skyhook's optimum; {seconds_used:.0f} s"),
        "grids": {k: {kk: list(vv) for kk, vv in g.items()} for k, g in GRIDS.items()}, "extend": EXTEND,
        "best": best,
        "best_objective_a_v": {t["controller"]: t["objective_a_v"] for t in sorted(
            trials, key=lambda t: -t["objective_a_v"]) if t["params"] == best[t["controller"]]},
        "trials": trials,
    }
    from tracked_env.io_util import atomic_write_text
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(str(out), json.dumps(rec, indent=1) + "\n")
    return rec


def main(argv=None) -> int:
    from terrains import PRESETS
    ap = argparse.ArgumentParser(prog="python -m agents.tune_classical", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(STUDY_FILE), help="study JSON to write")
    ap.add_argument("--terrain", nargs="+", default=list(TRAIN), help="training presets")
    ap.add_argument("--episodes", type=int, default=2, help="training draws per preset")
    ap.add_argument("--seconds", type=float, default=10.0, help="episode length [s], 0.1..3600")
    ap.add_argument("--max-per-controller", type=int, default=10 ** 6, help="first N candidates of each grid")
    ap.add_argument("--only", nargs="+", default=None, help=f"tune just these ({', '.join(GRIDS)}), keeping the "
                    "others' trials of the study at --out")
    a = ap.parse_args(argv)
    for p in a.terrain:
        if p not in PRESETS:
            print(f"error: --terrain {p!r} is not a preset; valid: {sorted(PRESETS)}", file=sys.stderr)
            return 2
    if a.episodes < 1 or a.max_per_controller < 1 or not 0.1 <= a.seconds <= 3600:
        print(f"error: --episodes {a.episodes} and --max-per-controller {a.max_per_controller} must be >= 1, "
              f"--seconds {a.seconds} in [0.1, 3600]", file=sys.stderr)
        return 2
    bad = sorted(set(a.only or ()) - set(GRIDS))
    if bad:
        print(f"error: --only {bad} not known; valid: {list(GRIDS)}", file=sys.stderr)
        return 2
    try:
        rec = run(Path(a.out), a.terrain, a.episodes, a.seconds, a.max_per_controller, a.only)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(json.dumps({"best": rec["best"], "best_objective_a_v": rec["best_objective_a_v"], "how": rec["how"]},
                     indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
