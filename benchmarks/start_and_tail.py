"""What a learned trot's feedback does: the policy itself, the constant at its steady-state mean action, and its own
first steps followed by that constant, each on the same seeded episodes.

    MUJOCO_GL=egl python benchmarks/start_and_tail.py --policy agents/trot_energy_from_scratch/policy.pt \
        --task_kwargs '{"leg_groups": "same"}' --episodes 10 --start_steps 6

* "policy": the policy acting every step (deterministic).
* "constant at the tail mean": the mean of the policy's actions after its first `--start_steps` agent steps, averaged
  over the episodes, acted from the first step on, as a constant gait would be.
* "policy's start, then the constant": the policy acting the first `--start_steps` steps, then that same constant.
If the third matches the first and the second does not, what the policy learned beyond a constant gait is how to
start it (a transient into a limit cycle the constant alone does not reach), not step-by-step feedback.
Each row: mean CoT [95 % bootstrap interval], the share of episodes that reached the goal, mean max |yaw|.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Callable, Dict, List

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from laelaps_dmc import statistics, suite  # noqa: E402
from laelaps_dmc.learning.policy import make_policy  # noqa: E402


def episode(task: str, task_kwargs: Dict, seed: int, act: Callable[[int, dict], np.ndarray]) -> Dict:
    """One episode in which `act(step, observation)` gives each action; its metrics and actions."""
    env = suite.load("laelaps", task, task_kwargs=dict(task_kwargs, random=seed))
    ts, actions = env.reset(), []
    while not ts.last():
        a = np.asarray(act(len(actions), ts.observation), dtype=np.float64)
        actions.append(a)
        ts = env.step(a)
    m = env.task.metrics
    cot = float(m["cost_of_transport"])
    return {"cost_of_transport": cot if np.isfinite(cot) else None, "success": float(m["success"]),
            "max_abs_yaw": float(m["max_abs_yaw"]), "actions": np.array(actions)}


def summary(rows: List[Dict]) -> Dict:
    cots = [r["cost_of_transport"] for r in rows if r["cost_of_transport"] is not None]
    return {"cost_of_transport": statistics.mean_interval(cots) if cots else None,
            "success": float(np.mean([r["success"] for r in rows])),
            "max_abs_yaw": float(np.mean([r["max_abs_yaw"] for r in rows]))}


def run(args) -> Dict:
    task_kwargs = json.loads(args.task_kwargs)
    seeds = list(range(args.seed, args.seed + args.episodes))
    probe = suite.load("laelaps", args.task, task_kwargs=dict(task_kwargs, random=seeds[0]))
    policy = make_policy(args.policy, probe)
    learned = [episode(args.task, task_kwargs, s, lambda k, obs: policy(obs)) for s in seeds]
    tails = [r["actions"][args.start_steps:] for r in learned if len(r["actions"]) > args.start_steps]
    if not tails:
        raise SystemExit(f"--start_steps={args.start_steps}: no episode lasted longer than that")
    tail_mean = np.concatenate(tails).mean(axis=0)
    constant = [episode(args.task, task_kwargs, s, lambda k, obs: tail_mean) for s in seeds]
    starts = {s: r["actions"] for s, r in zip(seeds, learned)}
    spliced = [episode(args.task, task_kwargs, s, lambda k, obs, s=s: starts[s][k] if k < args.start_steps
                       else tail_mean) for s in seeds]
    out = {"policy": args.policy, "task": args.task, "task_kwargs": task_kwargs, "seeds": seeds,
           "start_steps": args.start_steps, "tail_mean_action": tail_mean.tolist(),
           "tail_action_std": np.concatenate(tails).std(axis=0).tolist(),
           "rows": {"policy": summary(learned), "constant at the tail mean": summary(constant),
                    "policy's start, then the constant": summary(spliced)}}
    return out


def table(out: Dict) -> str:
    lines = ["| acting | CoT [95 %] | reached the goal | max abs yaw (rad) |", "|---|---|---|---|"]
    for name, s in out["rows"].items():
        cot = statistics.format_interval(s["cost_of_transport"], 3) if s["cost_of_transport"] else "n/a"
        lines.append(f"| {name} | {cot} | {100 * s['success']:.0f} % | {s['max_abs_yaw']:.3f} |")
    return "\n".join(lines)


def parse(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", required=True, help="a policy.pt (or constant:PATH.json)")
    parser.add_argument("--task", default="trot_energy")
    parser.add_argument("--task_kwargs", default="{}", help="JSON object of task arguments (the policy's)")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=100, help="first episode seed")
    parser.add_argument("--start_steps", type=int, default=6, help="agent steps (0.5 s each) the policy acts first")
    parser.add_argument("--output", default=None, help="write the result as JSON here")
    args = parser.parse_args(argv)
    if args.episodes < 2:
        parser.error(f"--episodes={args.episodes} must be >= 2 (an interval needs several episodes)")
    if args.start_steps < 0:
        parser.error(f"--start_steps={args.start_steps} must be >= 0")
    if args.task not in suite.TASKS_BY_DOMAIN["laelaps"]:
        parser.error(f"--task={args.task!r}; valid tasks: {sorted(suite.TASKS_BY_DOMAIN['laelaps'])}")
    try:
        if not isinstance(json.loads(args.task_kwargs), dict):
            raise ValueError
    except ValueError:
        parser.error(f"--task_kwargs={args.task_kwargs!r} must be a JSON object")
    return args


if __name__ == "__main__":
    a = parse()
    result = run(a)
    print(table(result))
    print("tail mean action:", np.round(result["tail_mean_action"], 4), "std", np.round(result["tail_action_std"], 4))
    if a.output:
        with open(a.output, "w") as f:
            json.dump(result, f, indent=1)
