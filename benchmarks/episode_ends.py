"""How each episode of a robustness condition ends: the goal, a fall, or off the track, and where off it.

The benchmark's `fell` column counts a fall (trunk low or tilted) and leaving the track alike, since both end the
episode (`Trot._judge_failure`). On the changing treadmill they mean different things: a 3 m x 1 m deck that a robot
leaves by its side has turned, and one it leaves by its front walks faster than the belt. This script reruns a
condition's benchmark episodes (the same seeds, the same task arguments, each policy with its own interface) and
names each episode's end from its trace: `goal` (the goal reached with the robot on the track), `goal, then <end>`
(reached, and the episode's last step ended as <end>), `fall`, `off the front` / `off the back` / `off the side`
(the trunk's last position beyond the deck's length or width), `off the track` (any other arena's bounds), or
`time out`.

    PATH=$HOME/venv/bin:$PATH MUJOCO_GL=egl python benchmarks/episode_ends.py \
        --policy nominal,agents/trot_energy/policy.pt --output_dir benchmarks/results/robustness/treadmill_ends

Writes ends.json (every episode: its end, last trunk x, y [m], agent steps, speed [m/s]) and ends.md (a count per
policy and end). Cost: ~45 s per policy for the treadmill's 10 episodes on one core.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Dict, List

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from laelaps_dmc import evaluate, robustness, suite  # noqa: E402

ENDS = ("goal", "fall", "off the front", "off the back", "off the side", "off the track", "time out")


def end_of(episode: Dict, arena) -> str:
    """The name of how `episode` (an evaluate record with its trace) ended on `arena` (see the module docstring)."""
    x, y = (float(v) for v in np.asarray(episode["trace"]["trunk_xy"])[-1])
    if not episode["fallen"]:
        return "goal" if episode["success"] else "time out"
    if arena.on_track(None, (x, y)):
        failure = "fall"
    elif hasattr(arena, "deck_size"):
        length, width = arena.deck_size
        failure = ("off the front" if x > length / 2 else "off the back" if x < -length / 2 else
                   "off the side" if abs(y) > width / 2 else "off the track")
    else:
        failure = "off the track"
    return f"goal, then {failure}" if episode["success"] else failure


def ends(policy: str, condition: str, episodes: int, seed: int) -> List[Dict]:
    """Each benchmark episode of `policy` under `condition`: seed, end, last trunk x and y [m], steps, speed."""
    c = robustness.CONDITIONS[condition]
    kwargs = {**c.task_kwargs, **robustness.policy_task_kwargs(policy)}
    arena = suite.load("laelaps", c.task, task_kwargs={**kwargs, "random": seed}).task.arena
    result = evaluate.evaluate(c.task, policy, episodes, seed, kwargs)
    rows = []
    for e in result["episodes"]:
        x, y = (float(v) for v in np.asarray(e["trace"]["trunk_xy"])[-1])
        rows.append({"seed": e["seed"], "end": end_of(e, arena), "x": round(x, 3), "y": round(y, 3),
                     "steps": e["steps"], "speed": round(float(e["speed"]), 4)})
    return rows


def markdown(report: Dict) -> str:
    lines = [f"# How the episodes end: {report['condition']}", "", f"`{report['command']}`", "",
             f"Episodes {report['seeds'][0]}-{report['seeds'][1]} (the benchmark's). `fell` in the benchmark counts "
             "every end here but `goal` and `time out`.", "", "| policy | " + " | ".join(
                 report["ends"]) + " | mean speed (m/s) |", "|---" * (len(report["ends"]) + 2) + "|"]
    for label, rows in report["policies"].items():
        counts = [sum(r["end"] == end for r in rows) for end in report["ends"]]
        speed = float(np.mean([r["speed"] for r in rows]))
        lines.append(f"| {label} | " + " | ".join(str(n) for n in counts) + f" | {speed:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", required=True, help="comma-separated policies, as evaluate --policy takes them")
    p.add_argument("--condition", default="treadmill_changing", help="a robustness condition")
    p.add_argument("--episodes", type=int, default=robustness.DEFAULTS["episodes"])
    p.add_argument("--seed", type=int, default=robustness.DEFAULTS["seed"])
    p.add_argument("--output_dir", required=True)
    args = p.parse_args(argv)
    if args.condition not in robustness.CONDITIONS:
        sys.exit(f"--condition={args.condition!r}: not a robustness condition; allowed: "
                 f"{', '.join(robustness.CONDITIONS)}")
    if args.episodes < 1:
        sys.exit(f"--episodes={args.episodes}: must be an integer >= 1")
    policies = [s for s in args.policy.split(",") if s]
    labels = evaluate.policy_labels(policies)
    report = {"command": "python benchmarks/episode_ends.py " + " ".join(sys.argv[1:] if argv is None else argv),
              "condition": args.condition, "seeds": [args.seed, args.seed + args.episodes - 1], "policies": {}}
    for spec, label in zip(policies, labels):
        try:
            report["policies"][label] = ends(spec, args.condition, args.episodes, args.seed)
        except (ValueError, OSError) as e:  # a bad policy file or one that does not fit the condition's task
            sys.exit(f"--policy entry {spec!r}: {e}")
        print(label, {k: sum(r["end"] == k for r in report["policies"][label])
                      for k in sorted({r["end"] for r in report["policies"][label]})}, flush=True)
    found = {r["end"] for rows in report["policies"].values() for r in rows}
    report["ends"] = [e for e in ENDS if e in found] + sorted(found - set(ENDS))
    os.makedirs(args.output_dir, exist_ok=True)
    with open(os.path.join(args.output_dir, "ends.json"), "w") as f:
        json.dump(report, f, indent=1, allow_nan=False)
    with open(os.path.join(args.output_dir, "ends.md"), "w") as f:
        f.write(markdown(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
