"""results.csv and the results table: a pure function of the trial directories.

A row per `DIR/trials/*/evaluation.json`, ordered by task, algo, w_en, seed, with the columns `RESULT_COLUMNS`;
rewritten atomically (at the sweep's start, whenever Tune reports a trial complete, and at its end). A blank cell is
an undefined value (a CoT when no episode moved forward; w_en of a reward without an energy term), never nan.
"""

from __future__ import annotations

import csv
import io
import math
import os
from typing import Any, Dict, List, Sequence

from laelaps_dmc.learning import checkpoints
from laelaps_dmc.sweeps import state

#: results.csv, one row per evaluated trial. total_steps: the budget; steps: the steps trained; train_seconds: the
#: training wall-clock over all resumes without train's own evaluations [s]; the metric columns are means over the
#: final evaluation's episodes (success / fallen: rates; policy: the actor file they score), the CoT with its 95 %
#: bootstrap interval and the number of episodes it covers (an episode that did not move forward has no CoT).
#: train_physics_timestep [s]: blank for a run trained at the task's own step; transfer_cot_gap: for a run trained
#: coarser, the relative CoT change of its final actor from the training step to the task's (train's
#: transfer_gap.json, on train's own evaluation episodes).
RESULT_COLUMNS = ("trial", "task", "algo", "preset", "seed", "w_en", "total_steps", "steps", "train_seconds",
                  "policy", "eval_episodes", "eval_seeds", "cost_of_transport", "cost_of_transport_low",
                  "cost_of_transport_high", "cost_of_transport_episodes", "success", "speed", "max_abs_yaw",
                  "distance", "fallen", "train_physics_timestep", "transfer_cot_gap")


def result_row(data: Dict[str, Any]) -> Dict[str, Any]:
    """A results.csv row (`RESULT_COLUMNS`) from a trial's evaluation.json; None for an undefined value."""
    ev = data["evaluation"]
    summary, ci, seeds = ev["summary"], ev["ci95"], ev["seeds"]
    row = {k: data.get(k) for k in ("trial", "task", "algo", "preset", "seed", "w_en", "total_steps", "steps",
                                    "train_seconds")}
    row["policy"] = data.get("policy", state.FINAL_POLICIES["last"])
    row["preset"] = row["preset"] or None
    row.update({"eval_episodes": len(ev["episodes"]), "eval_seeds": f"{seeds[0]}-{seeds[-1]}",
                "cost_of_transport": summary["cost_of_transport"]["mean"],
                "cost_of_transport_low": ci["cost_of_transport"]["low"],
                "cost_of_transport_high": ci["cost_of_transport"]["high"],
                "cost_of_transport_episodes": summary["cost_of_transport"]["episodes"]})
    for key in ("success", "speed", "max_abs_yaw", "distance", "fallen"):
        row[key] = summary[key]["mean"]
    row["train_physics_timestep"] = data.get("train_physics_timestep") or None
    row["transfer_cot_gap"] = (data.get("transfer_gap") or {}).get("cost_of_transport_relative_gap")
    return row


def cell(value) -> str:
    """A CSV cell: blank for an undefined (None or non-finite) value, floats to 6 significant digits."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def collect_rows(logdir: str) -> List[Dict[str, Any]]:
    """The rows of every trial directory under DIR/trials with an evaluation.json, by task, algo, w_en, seed."""
    trials = os.path.join(logdir, state.TRIALS_DIR)
    rows = []
    for name in sorted(os.listdir(trials)) if os.path.isdir(trials) else []:
        data = state.read_evaluation(os.path.join(trials, name))
        if data and "evaluation" in data:
            rows.append(result_row(data))
    key = lambda r: (str(r["task"]), str(r["algo"]), -1.0 if r["w_en"] is None else r["w_en"], r["seed"], r["trial"])
    return sorted(rows, key=key)


def write_results(logdir: str) -> List[Dict[str, Any]]:
    """Rewrites DIR/results.csv atomically from the trial directories; returns its rows."""
    rows = collect_rows(logdir)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(RESULT_COLUMNS)
    writer.writerows([[cell(row[c]) for c in RESULT_COLUMNS] for row in rows])
    checkpoints.atomic_write_bytes(os.path.join(logdir, state.RESULTS_FILE),
                                   lambda f: f.write(buffer.getvalue().encode()))
    return rows


def results_table(rows: Sequence[Dict[str, Any]]) -> str:
    """The results as a fixed-width text table: CoT [95 % interval] (episodes), success rate, speed [m/s]."""
    def interval(r):
        if r["cost_of_transport"] is None:
            return "n/a"
        return (f"{r['cost_of_transport']:.2f} [{r['cost_of_transport_low']:.2f}, "
                f"{r['cost_of_transport_high']:.2f}] ({r['cost_of_transport_episodes']}/{r['eval_episodes']})")
    width = max([len("trial")] + [len(r["trial"]) for r in rows])
    lines = [f"{'trial':<{width}}  {'steps':>6}  {'train s':>8}  {'CoT [95 % CI] (episodes)':<30}  success  speed"]
    for r in rows:
        gap = r.get("transfer_cot_gap")
        lines.append(f"{r['trial']:<{width}}  {r['steps']:>6}  {r['train_seconds']:>8.0f}  {interval(r):<30}  "
                     f"{100 * r['success']:>6.0f}%  {r['speed']:.3f}"
                     + ("" if gap is None else f"  (trained at {1e3 * r['train_physics_timestep']:g} ms: CoT "
                                               f"{gap:+.1%} at the task's step)"))
    return "\n".join(lines)
