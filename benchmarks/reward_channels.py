"""What each channel of a task's reward pays per agent step, for one policy on seeded episodes.

    MUJOCO_GL=egl python benchmarks/reward_channels.py --task trot_cot_gains \
        --task_kwargs '{"action_blend": 0.1, "w_torque_limit": 2}' --policy <trial>/best_policy.pt --seeds 100-102

Each channel is the task's `reward_<channel>` metric (docs/tasks.md: the reward's terms, each already weighted, so
they sum to the step reward). Printed per channel: its mean per agent step, its most negative step, the share of
steps on which it is non-zero, and its mean as a share of the mean step reward. It answers "is this cost big enough
to matter to the learner?" with numbers instead of an estimate (docs/results.md, the torque-limit pass).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Dict, List

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from laelaps_dmc import cli, suite  # noqa: E402
from laelaps_dmc.env import metrics as metrics_lib  # noqa: E402
from laelaps_dmc.learning.policy import make_policy  # noqa: E402


def parse_seeds(text: str) -> List[int]:
    """"100-102" or "100,105": the episode seeds; a clear error for anything else."""
    try:
        if "-" in text:
            lo, hi = (int(x) for x in text.split("-"))
            seeds = list(range(lo, hi + 1))
        else:
            seeds = [int(x) for x in text.split(",")]
    except ValueError:
        raise SystemExit(f"--seeds {text!r}: expected FIRST-LAST (e.g. 100-102) or a comma list of integers")
    if not seeds:
        raise SystemExit(f"--seeds {text!r}: names no seed")
    return seeds


def channel_steps(task: str, task_kwargs: Dict, policy: str, seeds: List[int]) -> Dict[str, np.ndarray]:
    """Per agent step of every episode: each reward channel and the step reward ("total")."""
    out: Dict[str, List[float]] = {"total": []}
    prefix = metrics_lib.REWARD_CHANNEL_PREFIX
    for seed in seeds:
        env = suite.load("laelaps", task, task_kwargs=dict(task_kwargs, random=seed))
        act = make_policy(policy, env, seed=seed)
        ts = env.reset()
        while not ts.last():
            ts = env.step(act(ts.observation))
            out["total"].append(float(ts.reward))
            for key, value in env.task.metrics.items():
                if key.startswith(prefix):
                    out.setdefault(key[len(prefix):], []).append(float(value))
    return {k: np.asarray(v) for k, v in out.items()}


def table(steps: Dict[str, np.ndarray]) -> str:
    total = steps["total"].mean()
    lines = ["| channel | mean per step | most negative step | steps non-zero | share of the mean step reward |",
             "|---|---|---|---|---|"]
    for name, v in steps.items():
        share = f"{v.mean() / total:+.1%}" if total != 0 else "-"
        lines.append(f"| {name} | {v.mean():+.4f} | {v.min():+.4f} | {np.mean(v != 0):.0%} | {share} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="trot_energy", help="a suite task (suite.TASKS_BY_DOMAIN['laelaps'])")
    parser.add_argument("--task_kwargs", default="{}", help="JSON object of task arguments")
    parser.add_argument("--policy", default="nominal", help="nominal, constant:PATH.json or a policy.pt / .onnx")
    parser.add_argument("--seeds", default="100-102", help="episode seeds: FIRST-LAST or a comma list")
    args = parser.parse_args(argv)
    try:
        task_kwargs = cli.json_dict("task_kwargs", args.task_kwargs)
    except cli.FlagError as e:
        raise SystemExit(str(e))
    seeds = parse_seeds(args.seeds)
    try:
        steps = channel_steps(args.task, task_kwargs, args.policy, seeds)
    except (ValueError, FileNotFoundError, KeyError) as e:
        raise SystemExit(str(e))
    print(f"{args.task} {json.dumps(task_kwargs)}, policy {args.policy}, seeds {args.seeds}: "
          f"{len(steps['total'])} agent steps\n")
    print(table(steps))


if __name__ == "__main__":
    main()
