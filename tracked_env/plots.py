"""Figures of the validation runs (matplotlib, headless)."""
from __future__ import annotations

from pathlib import Path


def pitch_plot(result: dict, path: "str | Path") -> Path:
    """Pitch, speed and heave of ``scenarios.obstacle_course`` over time, obstacles marked; writes a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    path = Path(path)
    t = np.asarray(result["time_s"])
    x = np.asarray(result["x_m"])
    fig, ax = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    ax[0].plot(t, np.degrees(result["pitch_rad"]), lw=1)
    ax[0].set_ylabel("pitch [deg]")
    ax[1].plot(t, result["speed_mps"], lw=1)
    ax[1].set_ylabel("speed [m/s]")
    ax[2].plot(t, 1e3 * np.asarray(result["heave_m"]), lw=1)
    ax[2].set_ylabel("heave [mm]")
    ax[2].set_xlabel("time [s]")
    for xo in result.get("obstacle_x_m", []):
        if x.size and x.min() <= xo <= x.max():
            to = t[np.argmin(np.abs(x - xo))]
            for a in ax:
                a.axvline(to, color="0.7", lw=0.8, ls="--")
    ax[0].set_title("Rigid street with obstacles (front of the hull CG reaches the dashed lines)")
    fig.tight_layout()
    from tracked_env.io_util import atomic_savefig
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return path
