"""The tuning study of the classical controllers: ``agents/classical_study.json``, written by
``python -m agents.tune_classical`` on the training seed stream only.

The file records every trial (controller, parameters, objective), the chosen parameters per controller, the
commit it was tuned at, a ``schema_version`` and the digest of the vehicle it was tuned on
(``vehicle_digest``).  ``load_study`` refuses a file of another schema or another vehicle (gains tuned on an
older model are not this model's gains) with a ValueError naming the field, its value and the valid one.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

from tracked_env.params import VehicleParams

STUDY_FILE = Path(__file__).with_name("classical_study.json")
SCHEMA_VERSION = 1
# the controllers of the study and the parameters each one's entry in "best" must hold
PARAMS = {"skyhook": ("c_sky",), "skyhook_modal": ("c_heave", "c_pitch", "c_roll"), "groundhook": ("c_gnd",),
          "hybrid": ("c_hyb", "alpha"), "preview": ("k_ff", "t_lead", "c_sky", "t_mean"),
          "lqr": ("rho", "q_travel", "w", "v")}


def vehicle_digest(vp: VehicleParams | None = None) -> str:
    """sha256 (16 hex digits) of the vehicle's parameters: the model a study was tuned on."""
    d = dataclasses.asdict(vp or VehicleParams())
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=repr).encode()).hexdigest()[:16]


def load_study(path: str | Path | None = None, vehicle: VehicleParams | None = None) -> dict:
    """The study at ``path`` (default ``STUDY_FILE``), checked: ValueError for a missing or unreadable file, another
    ``schema_version``, another ``vehicle_digest``, an unknown controller or a missing parameter in ``best``."""
    p = Path(path) if path is not None else STUDY_FILE
    try:
        rec = json.loads(p.read_text())
    except FileNotFoundError:
        raise ValueError(f"tuning study {p} does not exist; write it with python -m agents.tune_classical") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"tuning study {p} could not be read as JSON: {e}") from None
    if not isinstance(rec, dict):
        raise ValueError(f"tuning study {p}: top level is {type(rec).__name__}, must be an object")
    if rec.get("schema_version") != SCHEMA_VERSION:
        raise ValueError(f"tuning study {p}: schema_version = {rec.get('schema_version')!r}, this version reads "
                         f"{SCHEMA_VERSION}; re-run python -m agents.tune_classical")
    want = vehicle_digest(vehicle)
    if rec.get("vehicle_digest") != want:
        raise ValueError(f"tuning study {p}: vehicle_digest = {rec.get('vehicle_digest')!r} is another vehicle "
                         f"model than this one ({want}); re-run python -m agents.tune_classical")
    best = rec.get("best")
    if not isinstance(best, dict):
        raise ValueError(f"tuning study {p}: 'best' = {best!r} must be an object of controller -> parameters")
    for name, entry in best.items():
        if name not in PARAMS:
            raise ValueError(f"tuning study {p}: best[{name!r}] is not a tuned controller; valid: {sorted(PARAMS)}")
        for k in PARAMS[name]:
            v = entry.get(k) if isinstance(entry, dict) else None
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"tuning study {p}: best[{name!r}][{k!r}] = {v!r} must be a number")
    return rec


def tuned(name: str, path: str | Path | None = None) -> dict:
    """The chosen parameters of controller ``name`` in the study at ``path``."""
    if name not in PARAMS:
        raise ValueError(f"tuned: controller {name!r} is not in the study; valid: {sorted(PARAMS)}")
    rec = load_study(path)
    if name not in rec["best"]:
        raise ValueError(f"tuning study {path or STUDY_FILE}: no tuned {name!r} (tuned: {sorted(rec['best'])}); "
                         f"python -m agents.tune_classical --only {name}")
    return {k: float(v) for k, v in rec["best"][name].items()}
