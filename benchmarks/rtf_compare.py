"""Kernel speed and cold compile time of two commits, run alternately in one sitting.

    python benchmarks/rtf_compare.py --old e577b7a [--new HEAD] [--rounds 3] [--seconds 10]

Each commit is checked out into a temporary git worktree; ``benchmarks/rtf.py`` of that commit runs there
(its own code on ``sys.path``, its own empty numba cache for the cold start), old and new taking turns, so
drift of this shared VM hits both alike.  Prints every run, the median per commit and the new/old ratio.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_rtf(tree: Path, seconds: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, str(tree / "benchmarks" / "rtf.py"), "--seconds", str(seconds)],
                         cwd=tree, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old", required=True, help="the reference commit")
    ap.add_argument("--new", default="HEAD", help="the commit to compare")
    ap.add_argument("--rounds", type=int, default=3, help="alternations (old, new) per commit")
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per soil and run")
    a = ap.parse_args()
    if a.rounds < 1 or not 0 < a.seconds <= 600:
        raise SystemExit("rounds must be >= 1 and seconds in (0, 600]")
    rows: dict[str, list[dict]] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory() as tmp:
        trees = {}
        for tag in ("old", "new"):
            rev = getattr(a, tag)
            trees[tag] = Path(tmp) / tag
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(trees[tag]), rev],
                           check=True)
        try:
            for r in range(a.rounds):
                for tag in ("old", "new"):
                    res = run_rtf(trees[tag], a.seconds)
                    rows[tag].append(res)
                    us = "  ".join(f"{x['soil']} {x['us_per_substep']:6.2f}" for x in res["rows"])
                    print(f"round {r + 1} {tag} ({getattr(a, tag)}): cold {res['startup_cold_s']:5.1f} s, "
                          f"warm {res['startup_warm_s']:4.2f} s, us/substep: {us}", flush=True)
        finally:
            for t in trees.values():
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(t)], check=False)
    med = {tag: {"cold": statistics.median(x["startup_cold_s"] for x in rs),
                 **{row["soil"]: statistics.median(x["rows"][i]["us_per_substep"] for x in rs)
                    for i, row in enumerate(rs[0]["rows"])}} for tag, rs in rows.items()}
    print(f"\n{'median':12s} {'old':>9s} {'new':>9s} {'new/old':>8s}")
    for key in med["old"]:
        unit = "s" if key == "cold" else "us"
        print(f"{key + ' [' + unit + ']':12s} {med['old'][key]:9.2f} {med['new'][key]:9.2f} "
              f"{med['new'][key] / med['old'][key]:8.2f}")
    print(json.dumps({"old": a.old, "new": a.new, "median": med}))


if __name__ == "__main__":
    main()
