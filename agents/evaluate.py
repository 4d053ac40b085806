"""Evaluation: controllers on held-out terrains, per-episode ISO 2631-1 metrics, means with 95 % CIs and the
paired improvement over passive, written as ``episodes.csv``, ``summary.json`` and ``table.md``.

Every controller drives the same terrain draws (the ``test`` seed stream, never the training draws), so the
improvement over passive is paired by (preset, episode).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from tracked_env.observation import OBS, OBS_SCALE

# the CSV / summary name of each metric -> its key in the EpisodeMetrics info
METRIC_KEYS = {"a_v": "a_v", "a_w_vertical": "a_w_z", "a_w_pitch": "a_w_pitch", "a_w_roll": "a_w_roll",
               "vdv_vertical": "vdv_z", "pitch_rms_rad": "pitch_rms_rad", "roll_rms_rad": "roll_rms_rad",
               "actuator_power_w": "actuator_power_w"}
CLASSICAL = ("skyhook", "skyhook_modal", "groundhook", "hybrid", "preview", "lqr")
CONTROLLERS = ("passive, " + ", ".join(CLASSICAL) + " (each optionally NAME:STUDY.json, the gains of another tuning "
               "study), sb3:FOLDER")
SEAT_AZ = OBS["seat_acc"].start + 2          # the seat's vertical acceleration column (x, y, z)


# ---- controllers ------------------------------------------------------------------------------------------
def load_controller(spec: str):
    """A controller from its command-line name: passive, a classical one (``CLASSICAL``; ``NAME:STUDY.json``
    with the gains of another tuning study) or sb3:FOLDER.  ValueError for an unknown name or a bad study."""
    from agents.groundhook import GroundhookController, HybridController
    from agents.lqr import LQRController
    from agents.passive import PassiveController
    from agents.preview import PreviewController
    from agents.skyhook import ModalSkyhookController, SkyhookController
    if spec == "passive":
        return PassiveController()
    name, _, study = spec.partition(":")
    if name in CLASSICAL:
        cls = {"skyhook": SkyhookController, "skyhook_modal": ModalSkyhookController,
               "groundhook": GroundhookController, "hybrid": HybridController, "preview": PreviewController,
               "lqr": LQRController}[name]
        return cls(study=study or None)
    if spec.startswith("sb3:"):
        from agents.sb3 import SB3Agent
        return SB3Agent(spec[4:])
    raise ValueError(f"controller {spec!r} is not known; valid: {CONTROLLERS}")


def load_controllers(specs) -> dict:
    """{controller name: controller} for the given specs, in order (a later spec of one name wins)."""
    controllers = {}
    for spec in specs:
        c = load_controller(spec)
        controllers[c.name] = c
    return controllers


# ---- episodes ---------------------------------------------------------------------------------------------
def run_episode(ctl, preset: str, ep: int, seed: int, episode_seconds: float, target_speed: float,
                record: bool = False) -> tuple[dict, bool, dict]:
    """One held-out episode of ``ctl``: (episode metrics, terminated, trace of t / pitch / roll / seat a_z)."""
    import gymnasium as gym
    import tracked_env  # noqa: F401
    from tracked_env.wrappers import EpisodeMetrics
    env = EpisodeMetrics(gym.make("TrackedVehicle-v0", terrain=preset, split="test", terrain_seed=seed,
                                  episode_seconds=episode_seconds, target_speed=target_speed,
                                  **getattr(ctl, "env_kwargs", {})))
    obs, _ = env.reset(seed=seed + ep)
    state, start = None, np.ones((1,), bool)
    tr = {"t": [], "pitch": [], "roll": [], "az": []}
    done = False
    info = {}
    ret = 0.0
    while not done:
        act, state = ctl.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros((1,), bool)
        obs, r, term, trunc, info = env.step(act)
        ret += float(r)
        done = term or trunc
        if record:
            tr["t"].append(len(tr["t"]) * info["dt"])
            tr["pitch"].append(info["pitch"])
            tr["roll"].append(info["roll"])
            tr["az"].append(float(obs[SEAT_AZ]) * OBS_SCALE["seat_acc"])
    m = dict(info["episode_metrics"], episode_return=ret)      # the summed reward too (the sweep's metric)
    m["actuator_power_w"] = actuator_power(m)
    env.close()
    return m, bool(term), tr


def actuator_power(m: dict) -> float:
    """Mean actuator power of an episode [W], all eight together: the simulator's sum of |F s'| (force times
    stroke rate, at the simulator step) over the episode, ``actuator_energy_j``, over its duration."""
    return float(m["actuator_energy_j"]) / float(m["seconds"])


def episode_row(name: str, preset: str, ep: int, m: dict, term: bool) -> dict:
    """The ``episodes.csv`` row of one episode's metrics ``m`` (from ``run_episode``)."""
    row = {"controller": name, "preset": preset, "episode": ep, "terminated": term}
    row.update({k: float(m[v]) for k, v in METRIC_KEYS.items()})
    return row


def run_episodes(controllers: dict, presets, episodes: int, seed: int, episode_seconds: float,
                 target_speed: float, record: bool = False, backend: str = "serial", address: str = ""):
    """Every controller on the same held-out terrain draws; rows of per-episode metrics (and traces).
    ``backend="ray"``: the same episodes as Ray tasks (``agents.distributed``; ``address`` of a cluster or
    empty for a local Ray instance), the same rows in the same order."""
    if backend == "ray":
        from agents.distributed import run_episodes_ray
        return run_episodes_ray(controllers, presets, episodes, seed, episode_seconds, target_speed, record,
                                address=address)
    if backend != "serial":
        raise ValueError(f"backend = {backend!r}; valid: 'serial', 'ray'")
    rows, traces = [], {}
    for preset in presets:
        for ep in range(episodes):
            for name, ctl in controllers.items():
                m, term, tr = run_episode(ctl, preset, ep, seed, episode_seconds, target_speed, record)
                rows.append(episode_row(name, preset, ep, m, term))
                if record and ep == 0:
                    traces[(name, preset)] = tr
    return rows, traces


# ---- statistics -------------------------------------------------------------------------------------------
def ci95(x: np.ndarray) -> tuple[float, float, float]:
    """(mean, low, high): the mean and its two-sided 95 % Student-t confidence interval."""
    from scipy.stats import t
    x = np.asarray(x, float)
    m = float(x.mean())
    if x.size < 2:
        return m, m, m
    half = float(t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return m, m - half, m + half


def improvement_vs_passive(rows: list, name: str) -> dict:
    """Per metric: 100 (1 - active / passive), paired by (preset, episode), mean and 95 % CI."""
    base = {(r["preset"], r["episode"]): r for r in rows if r["controller"] == "passive"}
    imp = {}
    for k in METRIC_KEYS:
        d = [100.0 * (1.0 - r[k] / base[(r["preset"], r["episode"])][k])
             for r in rows if r["controller"] == name and base[(r["preset"], r["episode"])][k] > 0]
        m, lo, hi = ci95(d) if d else (math.nan,) * 3
        imp[k] = {"mean": m, "ci_low": lo, "ci_high": hi}
    return imp


def summarize(rows: list, names: list) -> dict:
    """Per controller and metric: mean, 95 % CI and n; with passive among them, the paired improvement."""
    out = {}
    for name in names:
        rs = [r for r in rows if r["controller"] == name]
        out[name] = {}
        for k in METRIC_KEYS:
            m, lo, hi = ci95([r[k] for r in rs])
            out[name][k] = {"mean": m, "ci_low": lo, "ci_high": hi, "n": len(rs)}
    if "passive" in names:
        for name in names:
            if name != "passive":
                out[name]["improvement_vs_passive_percent"] = improvement_vs_passive(rows, name)
    return out


# ---- output -----------------------------------------------------------------------------------------------
def write_outputs(out: Path, rows: list, summary: dict) -> None:
    """``episodes.csv`` (one row per episode), ``summary.json`` and ``table.md``, each written atomically."""
    import csv
    import io
    from tracked_env.io_util import atomic_write_text
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(str(out / "episodes.csv"), buf.getvalue())
    atomic_write_text(str(out / "summary.json"), json.dumps(summary, indent=1))
    lines = ["| controller | " + " | ".join(METRIC_KEYS) + " |", "|---|" + "---:|" * len(METRIC_KEYS)]
    for name, s in summary.items():
        cells = [f"{s[k]['mean']:.3g} [{s[k]['ci_low']:.3g}, {s[k]['ci_high']:.3g}]" for k in METRIC_KEYS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    atomic_write_text(str(out / "table.md"), "\n".join(lines) + "\n")
