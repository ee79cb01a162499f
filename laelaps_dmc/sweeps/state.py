"""The sweep directory's layout and a trial's state in it.

The trial directories are the sweep's state, not Ray's experiment files: a trial is complete when its
evaluation.json records the requested --total_steps and the requested final evaluation (episodes, first seed, actor
file), and `--resume` runs every trial that is not. A trial directory that holds no checkpoint.pt yet (killed before
its first checkpoint) holds nothing to resume and is cleared before the trial starts over.
"""

from __future__ import annotations

import json
import os
import shutil
from typing import Any, Dict, Optional

SWEEP_FILE, RESULTS_FILE, TRIALS_DIR, RAY_DIR = "sweep.json", "results.csv", "trials", "ray_results"
EVALUATION_FILE, TRAIN_LOG, LOCK_FILE = "evaluation.json", "train.log", ".sweep.lock"
#: --final_policy: the actor file the final evaluation scores.
FINAL_POLICIES = {"last": "policy.pt", "best": "best_policy.pt"}


def read_evaluation(logdir: str) -> Optional[Dict[str, Any]]:
    """The trial's evaluation.json, or None when there is none or it cannot be read."""
    path = os.path.join(logdir, EVALUATION_FILE)
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError):
        return None


def is_complete(spec: Dict[str, Any]) -> bool:
    """The trial trained for the requested total_steps and recorded the requested final evaluation."""
    data = read_evaluation(spec["logdir"])
    if not data or "evaluation" not in data:
        return False
    seeds = data["evaluation"].get("seeds", [])
    return (data.get("total_steps") == spec["total_steps"] and len(seeds) == spec["eval_episodes"]
            and bool(seeds) and seeds[0] == spec["eval_seed"]
            and data.get("final_policy", "last") == spec.get("final_policy", "last"))


def clear_unresumable(logdir: str) -> None:
    """A run killed before its first checkpoint: its files would block a fresh start and hold nothing to resume."""
    for entry in os.listdir(logdir):
        if entry in (TRAIN_LOG, LOCK_FILE):
            continue
        path = os.path.join(logdir, entry)
        if os.path.isdir(path):
            shutil.rmtree(path)
        else:
            os.remove(path)
