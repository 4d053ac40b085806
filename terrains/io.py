"""Terrain files: ``.npz`` (everything a Terrain holds, no pickle) and ESRI ASCII grids (``.asc``).

``save(terrain, path)`` / ``load(path)`` round-trip exactly.  ``read_asc`` / ``write_asc`` handle the common
DEM format (header ``ncols nrows xllcorner|xllcenter yllcorner|yllcenter cellsize [NODATA_value]``, rows
from north to south); ``from_asc(path, soils, soil_map)`` builds a Terrain from one.  Loading never runs
code from the file (``allow_pickle=False``).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import numpy as np

from tracked_env.params import SoilParams
from terrains.terrain import MEMORY_REFINE, Terrain

FORMAT = "tracked-env-terrain"
VERSION = 1


def _soil_to_dict(s: SoilParams) -> dict:
    return {f.name: getattr(s, f.name) for f in dataclasses.fields(s)}


def save(terrain: Terrain, path: "str | os.PathLike") -> Path:
    """Write ``terrain`` (grids, soil table, base ruts, course; not the multi-pass state) to ``path``
    atomically (a reader sees the old file or the new one)."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"terrain file {str(path)!r} must end in .npz")
    meta = {"format": FORMAT, "version": VERSION, "cell_m": terrain.cell_m, "origin": list(terrain.origin),
            "name": terrain.name, "course_closed": terrain.course_closed, "memory_refine": terrain.memory_refine,
            "soils": [_soil_to_dict(s) for s in terrain.soils]}
    arrays = {"elevation": terrain.elevation, "soil_index": terrain.soil_index, "soil_scale": terrain.soil_scale,
              "meta": np.array(json.dumps(meta))}
    if terrain.base_rut is not None:
        arrays["base_rut"] = terrain.base_rut
    if terrain.course is not None:
        arrays["course"] = terrain.course
    from tracked_env.io_util import atomic_savez
    atomic_savez(path, compressed=True, **arrays)
    return path


def load(path: "str | os.PathLike") -> Terrain:
    """Read a terrain written by ``save``; a missing, truncated or foreign file raises ValueError."""
    from tracked_env.io_util import read_npz
    path = Path(path)
    data = read_npz(path, "terrain")
    if "meta" not in data:
        raise ValueError(f"terrain file {str(path)!r} has no 'meta' entry: not a tracked-env terrain")
    try:
        meta = json.loads(str(data["meta"]))
    except json.JSONDecodeError as e:
        raise ValueError(f"terrain file {str(path)!r}: corrupt metadata ({e})") from None
    if meta.get("format") != FORMAT:
        raise ValueError(f"terrain file {str(path)!r} is not a tracked-env terrain (format {meta.get('format')!r})")
    if meta.get("version") != VERSION:
        raise ValueError(f"terrain file {str(path)!r} has format version {meta.get('version')!r}; this version "
                         f"reads {VERSION}")
    for k in ("elevation", "soil_index", "soil_scale"):
        if k not in data:
            raise ValueError(f"terrain file {str(path)!r} lacks the array {k!r}")
    soils = [SoilParams(**s) for s in meta["soils"]]
    return Terrain(data["elevation"], meta["cell_m"], soils, soil_index=data["soil_index"],
                   origin=tuple(meta["origin"]), soil_scale=data["soil_scale"], base_rut=data.get("base_rut"),
                   course=data.get("course"), course_closed=meta["course_closed"], name=meta["name"],
                   memory_refine=int(meta.get("memory_refine", MEMORY_REFINE)))


def read_asc(path: "str | os.PathLike") -> tuple[np.ndarray, float, tuple[float, float]]:
    """An ESRI ASCII grid as (elevation (nx, ny) with the first axis along x = east, cell [m], origin of the
    first node (x, y) [m]).  NODATA cells raise ValueError (the simulator needs every elevation)."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"ESRI ASCII grid {str(path)!r} does not exist")
    header: dict[str, float] = {}
    with open(path) as f:
        lines = f.read().split("\n")
    k = 0
    keys = {"ncols", "nrows", "xllcorner", "xllcenter", "yllcorner", "yllcenter", "cellsize", "nodata_value"}
    while k < len(lines):
        parts = lines[k].split()
        if len(parts) == 2 and parts[0].lower() in keys:
            try:
                header[parts[0].lower()] = float(parts[1])
            except ValueError:
                raise ValueError(f"{str(path)!r}: header line {k + 1} {lines[k]!r} has no number") from None
            k += 1
        else:
            break
    for need in ("ncols", "nrows", "cellsize"):
        if need not in header:
            raise ValueError(f"{str(path)!r}: ESRI ASCII header lacks {need!r}")
    ncols, nrows, cell = int(header["ncols"]), int(header["nrows"]), header["cellsize"]
    if ncols < 2 or nrows < 2 or not (cell > 0 and math.isfinite(cell)):
        raise ValueError(f"{str(path)!r}: ncols = {ncols}, nrows = {nrows}, cellsize = {cell} must be >= 2, >= 2, > 0")
    try:
        vals = np.array(" ".join(lines[k:]).split(), dtype=np.float64)
    except ValueError:
        raise ValueError(f"{str(path)!r}: the grid holds a value that is not a number") from None
    if vals.size != ncols * nrows:
        raise ValueError(f"{str(path)!r}: {vals.size} values for ncols x nrows = {ncols * nrows}")
    grid = vals.reshape(nrows, ncols)
    if "nodata_value" in header and np.any(grid == header["nodata_value"]):
        r, c = np.argwhere(grid == header["nodata_value"])[0]
        raise ValueError(f"{str(path)!r}: NODATA at row {r}, column {c}; fill the DEM first")
    def first_node(axis: str) -> float:
        """Coordinate of the first node: the ``..llcenter`` value, or ``..llcorner`` plus half a cell."""
        if f"{axis}llcenter" in header:
            return header[f"{axis}llcenter"]
        if f"{axis}llcorner" in header:
            return header[f"{axis}llcorner"] + 0.5 * cell
        raise ValueError(f"{str(path)!r}: ESRI ASCII header lacks {axis}llcorner/{axis}llcenter")

    x0, y0 = first_node("x"), first_node("y")
    elev = np.ascontiguousarray(grid[::-1, :].T)      # rows north->south -> [x, y] with y increasing
    return elev, float(cell), (float(x0), float(y0))


def write_asc(path: "str | os.PathLike", elevation: np.ndarray, cell_m: float, origin: tuple[float, float]) -> Path:
    """Write an elevation grid (first axis x) as an ESRI ASCII grid with node-centred coordinates."""
    path = Path(path)
    elevation = np.asarray(elevation, dtype=np.float64)
    nx, ny = elevation.shape
    rows = elevation.T[::-1, :]
    head = (f"ncols {nx}\nnrows {ny}\nxllcenter {origin[0]!r}\nyllcenter {origin[1]!r}\ncellsize {cell_m!r}\n"
            "NODATA_value -9999\n")
    body = "\n".join(" ".join(repr(float(v)) for v in r) for r in rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(".tmp-" + path.name)
    tmp.write_text(head + body + "\n")
    os.replace(tmp, path)
    return path


def from_asc(path: "str | os.PathLike", soils: "list | None" = None, soil_map: np.ndarray | None = None,
             name: str | None = None) -> Terrain:
    """A Terrain from an ESRI ASCII DEM and a soil map (soil index per node, same grid; default soil 0)."""
    elev, cell, origin = read_asc(path)
    return Terrain(elev, cell, soils or ["rigid"], soil_index=soil_map, origin=origin,
                   name=name or Path(path).stem)


def from_array(elevation: np.ndarray, cell_m: float, soils: "list | None" = None, soil_map: np.ndarray | None = None,
               origin: tuple[float, float] = (0.0, 0.0), name: str = "imported") -> Terrain:
    """A Terrain from an elevation array (first axis x) and a soil map."""
    return Terrain(elevation, cell_m, soils or ["rigid"], soil_index=soil_map, origin=origin, name=name)
