"""tracked-env command line.

    python train.py validate [--json FILE]      the simulator against Bekker / Wong (README table)
    python train.py obstacle [--out DIR]        the rigid street with six obstacles: pitch plot + JSON

Training (PPO/SAC/TD3), evaluation and the passive-vs-active comparison join this script with the env
and training issues; until then these are the simulator's jobs.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python train.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    v = sub.add_parser("validate", help="print the validation table (simulated, analytic, error)")
    v.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    o = sub.add_parser("obstacle", help="drive the six-obstacle rigid street; write pitch.png and JSON")
    o.add_argument("--out", default="out/obstacle", help="output folder (default: out/obstacle)")
    o.add_argument("--speed", type=float, default=3.0, help="commanded speed [m/s], 0.5..20 (default 3)")
    a = ap.parse_args(argv)
    if a.cmd == "validate":
        from tracked_env.validate import main as vmain
        return vmain([] if a.json is None else ["--json", a.json])
    from tracked_env import scenarios
    from tracked_env.io_util import atomic_write_text
    from tracked_env.plots import pitch_plot
    try:
        r = scenarios.obstacle_course(speed_mps=a.speed)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = Path(a.out)
    png = pitch_plot(r, out / "pitch.png")
    atomic_write_text(str(out / "obstacle_course.json"), json.dumps(r))
    import numpy as np
    p = np.degrees(r["pitch_rad"])
    print(f"obstacle course at {a.speed} m/s: pitch {p.min():+.1f} .. {p.max():+.1f} deg, "
          f"diverged={r['diverged']}; wrote {png} and {out / 'obstacle_course.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
