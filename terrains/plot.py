"""Plot of a terrain: elevation, soil map and rut depth (matplotlib, headless)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from terrains.terrain import MultiPassState, Terrain


def plot_terrain(terrain: Terrain, path: "str | Path", state: MultiPassState | None = None,
                 path_xy: np.ndarray | None = None, max_nodes: int = 600) -> Path:
    """Three panels: elevation [m], soil map, rut depth [mm] of ``state`` (default the terrain's), with the
    course and an optional driven path; grids are decimated to ``max_nodes`` per axis.  Writes a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    path = Path(path)
    st = terrain.state if state is None else state
    x0, x1, y0, y1 = terrain.bounds
    sx = max(1, terrain.shape[0] // max_nodes)
    sy = max(1, terrain.shape[1] // max_nodes)
    ext = (x0, x1, y0, y1)
    rut = st.dense()
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    im = ax[0].imshow(terrain.elevation[::sx, ::sy].T, origin="lower", extent=ext, aspect="auto", cmap="terrain")
    fig.colorbar(im, ax=ax[0], label="elevation [m]")
    n = len(terrain.soils)
    cmap = ListedColormap(plt.get_cmap("tab10").colors[:max(n, 1)])
    im = ax[1].imshow(terrain.soil_index[::sx, ::sy].T, origin="lower", extent=ext, aspect="auto", cmap=cmap,
                      vmin=-0.5, vmax=n - 0.5, interpolation="nearest")
    cb = fig.colorbar(im, ax=ax[1], ticks=range(n))
    cb.ax.set_yticklabels([s.name for s in terrain.soils])
    # rut (on the memory grid, ``memory_refine`` nodes per cell): max over each decimation block so thin ruts
    # stay visible
    sx *= terrain.memory_refine
    sy *= terrain.memory_refine
    nxr, nyr = (rut.shape[0] // sx) * sx, (rut.shape[1] // sy) * sy
    rb = rut[:nxr, :nyr].reshape(nxr // sx, sx, nyr // sy, sy).max(axis=(1, 3))
    im = ax[2].imshow(1e3 * rb.T, origin="lower", extent=ext, aspect="auto", cmap="magma_r")
    fig.colorbar(im, ax=ax[2], label="rut depth [mm]")
    for a in ax:
        if terrain.course is not None:
            c = terrain.course
            if terrain.course_closed:
                c = np.vstack([c, c[:1]])
            a.plot(c[:, 0], c[:, 1], "w--", lw=0.8)
        if path_xy is not None:
            a.plot(path_xy[:, 0], path_xy[:, 1], "c-", lw=0.8)
        a.set_ylabel("y [m]")
    ax[2].set_xlabel("x [m]")
    ax[0].set_title(f"terrain {terrain.name}: {terrain.shape[0]} x {terrain.shape[1]} nodes at {terrain.cell_m} m")
    fig.tight_layout()
    from tracked_env.io_util import atomic_savefig
    atomic_savefig(fig, path)
    plt.close(fig)
    return path
