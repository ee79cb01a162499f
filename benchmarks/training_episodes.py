"""How long the training episodes of finished runs lasted and how many reached the goal, with the run's
torque-limit termination (CaT) probability beside them: what the exploring learner's data looked like.

    python benchmarks/training_episodes.py benchmarks/results/gains_learner benchmarks/results/campaign

Each argument is a run's metrics.csv or a folder searched for them (`metrics.csv` in a run directory, or
`<name>_metrics.csv` as benchmarks/results/gains_learner holds them, with `<name>_config.json` beside it). Only the
episodes that ended after --after agent steps count (default 2000: the sample_efficient preset's critic-only
start, whose actor is the untrained one). Length: agent steps per episode, the steps between the first and the
last counted episode's end over the episodes between them. One Markdown row per run, CaT runs first.
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import os
import sys
from typing import Dict, List, Optional


def config_of(metrics_path: str) -> Optional[dict]:
    """The run's config.json: beside metrics.csv, or `<name>_config.json` for `<name>_metrics.csv`."""
    folder, name = os.path.split(metrics_path)
    candidates = [os.path.join(folder, "config.json")] if name == "metrics.csv" else \
        [os.path.join(folder, name[:-len("metrics.csv")] + "config.json")]
    for path in candidates:
        if os.path.isfile(path):
            with open(path) as f:
                return json.load(f)
    return None


def episode_summary(metrics_path: str, after: int) -> Optional[Dict[str, float]]:
    """{"episodes", "length" [agent steps], "goal_share"} of the training episodes that ended after step `after`;
    None with fewer than two such episodes (no length to measure)."""
    with open(metrics_path, newline="") as f:
        ends = [(int(r["step"]), float(r["success"])) for r in csv.DictReader(f)
                if r["kind"] == "episode" and int(r["step"]) > after and r.get("success") not in (None, "")]
    if len(ends) < 2:
        return None
    return {"episodes": len(ends), "length": (ends[-1][0] - ends[0][0]) / (len(ends) - 1),
            "goal_share": sum(s for _, s in ends) / len(ends)}


def find_metrics(paths: List[str]) -> List[str]:
    found = []
    for path in paths:
        if os.path.isfile(path):
            found.append(path)
        elif os.path.isdir(path):
            found += sorted(set(glob.glob(os.path.join(path, "**", "metrics.csv"), recursive=True)
                                + glob.glob(os.path.join(path, "**", "*_metrics.csv"), recursive=True)))
        else:
            raise SystemExit(f"{path}: no such file or folder (give a metrics.csv or a folder holding them)")
    return found


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("paths", nargs="+", help="metrics.csv files or folders searched for them")
    parser.add_argument("--after", type=int, default=2000, help="count the episodes that ended after this step")
    args = parser.parse_args(argv)
    if args.after < 0:
        parser.error(f"--after={args.after}: must be an agent step >= 0")
    rows = []
    for path in find_metrics(args.paths):
        summary = episode_summary(path, args.after)
        if summary is None:
            continue
        config = config_of(path) or {}
        rows.append((float(config.get("torque_limit_termination", 0.0) or 0.0),
                     int(config.get("torque_limit_termination_start", 0) or 0), path, summary))
    if not rows:
        print(f"no run with two or more training episodes after step {args.after} in {args.paths}", file=sys.stderr)
        return 1
    rows.sort(key=lambda r: (-r[0], r[2]))
    print("| run | CaT p (from step) | training episodes | steps per episode | reached the goal |")
    print("|---|---|---|---|---|")
    for p, start, path, s in rows:
        cat = f"{p:g} ({start})" if p else "off"
        print(f"| {path} | {cat} | {s['episodes']} | {s['length']:.1f} | {s['goal_share']:.1%} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
